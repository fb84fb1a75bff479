"""The package as a user installs it: a wheel built from this checkout and installed, not editable,
into a fresh virtualenv outside it (its dependencies exactly uv.lock's, through uv's cache), run from a
folder outside the checkout. Its console scripts render a frame and bake a probe with the shaders and
scenes shipped inside it, pixel for pixel what the checkout renders, and its service serves the
viewer, the bundled scenes, the API docs and frames."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import httpx
import numpy as np
import pytest

from .support import REPO_ROOT, SCENES_DIR, LocalServer, decode

pytestmark = pytest.mark.server_control

FRAME_OPTIONS = ["--width", "96", "--height", "54", "--reflections", "parallax", "--strategy", "multipass",
                 "--probe-size", "32"]
BAKE_OPTIONS = ["--probe", "/World/RoomProbe", "--size", "16", "--layout", "faces", "--strategy", "multipass"]


def find_uv() -> str:
    """`$UV` (the Makefile's), else the repository's tool venv, else PATH."""
    for candidate in (os.environ.get("UV"), str(REPO_ROOT / ".tools" / "bin" / "uv"), shutil.which("uv")):
        if candidate and Path(candidate).is_file():
            return candidate
    pytest.skip("uv is not installed (`make venv` installs it in .tools/)")


def run(command: list[str], cwd: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    done = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, f"{' '.join(command)} exited {done.returncode}:\n{done.stderr[-3000:]}"
    return done


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """The virtualenv's folder, with the wheel and only the runtime dependencies installed."""
    uv = find_uv()
    root = tmp_path_factory.mktemp("wheel")
    run([uv, "build", "--wheel", "--no-build-isolation", "--python", sys.executable, "--out-dir", str(root / "dist"),
         str(REPO_ROOT)], cwd=root)
    wheels = list((root / "dist").glob("probe_render-*-py3-none-any.whl"))
    assert len(wheels) == 1, f"expected one wheel, found {wheels}"
    requirements = root / "requirements.txt"
    run([uv, "export", "--project", str(REPO_ROOT), "--frozen", "--no-default-groups", "--no-emit-project",
         "--no-header", "--output-file", str(requirements)], cwd=root)
    assert "--hash=sha256:" in requirements.read_text(), "the exported lock has no hashes"
    venv = root / "venv"
    run([uv, "venv", "--python", sys.executable, str(venv)], cwd=root)
    python = str(venv / "bin" / "python")
    run([uv, "pip", "install", "--python", python, "--require-hashes", "-r", str(requirements)], cwd=root)
    run([uv, "pip", "install", "--python", python, "--no-deps", str(wheels[0])], cwd=root)
    return venv


def clean_env(**extra: str) -> dict:
    """This process's environment without anything that points Python at the checkout or its venv."""
    env = {name: value for name, value in os.environ.items() if name not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.setdefault("EGL_PLATFORM", "surfaceless")
    return {**env, **extra}


def bundled_scene(venv: Path, name: str) -> Path:
    """A scene shipped inside the installed package, as the installed service finds it."""
    code = "from service.settings import BUNDLED_SCENES_DIR; print(BUNDLED_SCENES_DIR)"
    folder = Path(run([str(venv / "bin" / "python"), "-c", code], cwd=venv.parent, env=clean_env()).stdout.strip())
    assert folder.is_relative_to(venv), f"the installed package reads its scenes from {folder}, outside its venv"
    return folder / f"{name}.usda"


def test_the_installed_packages_live_in_the_venv_not_the_checkout(installed):
    code = "import renderer, service, renderer.gl.shaders as s; print(renderer.__file__); print(service.__file__); print(s.SHADER_DIR)"
    paths = run([str(installed / "bin" / "python"), "-c", code], cwd=installed.parent, env=clean_env()).stdout.split()
    for path in paths:
        assert Path(path).is_relative_to(installed), f"{path} is not inside the installed venv"
    assert (Path(paths[2]) / "mesh_forward.frag").is_file()
    freeze = run([find_uv(), "pip", "freeze", "--python", str(installed / "bin" / "python")], cwd=installed.parent)
    names = {line.split("==")[0].lower() for line in freeze.stdout.splitlines()}
    assert {"usd-core", "moderngl", "fastapi"} <= names and not {"pytest", "ray", "setuptools"} & names


def test_the_console_script_renders_the_checkouts_frame(installed, tmp_path):
    scene = bundled_scene(installed, "mirror_room")
    run([str(installed / "bin" / "probe-render"), "render", str(scene), *FRAME_OPTIONS, "--out", str(tmp_path / "wheel.exr")],
        cwd=tmp_path, env=clean_env())
    run([sys.executable, "-m", "renderer", "render", str(SCENES_DIR / "mirror_room.usda"),
         *FRAME_OPTIONS, "--out", str(tmp_path / "checkout.exr")], cwd=REPO_ROOT)
    wheel = decode((tmp_path / "wheel.exr").read_bytes(), ".exr").pixels
    checkout = decode((tmp_path / "checkout.exr").read_bytes(), ".exr").pixels
    assert wheel.shape == (54, 96, 4)
    assert wheel[..., :3].mean() > 0.02 and wheel[..., :3].std() > 0.01, "the installed renderer drew an empty frame"
    np.testing.assert_array_equal(wheel, checkout)  # same code, shaders and scene: bit-equal


def test_the_console_script_bakes_the_checkouts_faces(installed, tmp_path):
    scene = bundled_scene(installed, "mirror_room")
    run([str(installed / "bin" / "probe-render"), "bake", str(scene), *BAKE_OPTIONS, "--out", str(tmp_path / "wheel")],
        cwd=tmp_path, env=clean_env())
    run([sys.executable, "-m", "renderer", "bake", str(SCENES_DIR / "mirror_room.usda"),
         *BAKE_OPTIONS, "--out", str(tmp_path / "checkout")], cwd=REPO_ROOT)
    for face in ("px", "nx", "py", "ny", "pz", "nz"):
        wheel = decode((tmp_path / "wheel" / f"{face}.exr").read_bytes(), ".exr").pixels
        checkout = decode((tmp_path / "checkout" / f"{face}.exr").read_bytes(), ".exr").pixels
        assert wheel.shape == (16, 16, 4) and wheel[..., 3].min() > 0, f"{face}: the room does not cover the face"
        np.testing.assert_array_equal(wheel, checkout, err_msg=face)


def test_the_installed_service_serves_viewer_docs_scenes_and_frames(installed, tmp_path):
    server = LocalServer({"workers": 1}, tmp_path, command=(str(installed / "bin" / "probe-render-service"),),
                         cwd=tmp_path)
    server.start()
    try:
        with httpx.Client(base_url=server.url, timeout=120) as client:
            page = client.get("/")
            assert page.status_code == 200 and "<html" in page.text.lower()
            assert client.get("/static/viewer.js").status_code == 200
            assert client.get("/docs").status_code == 200
            assert client.get("/docs/static/swagger-ui-bundle.js").status_code == 200
            scenes = {scene["id"] for scene in client.get("/v1/scenes").json()["scenes"]}
            assert {"mirror_room", "reflections_showcase", "stress", "cubemap_markers"} <= scenes
            frame = client.get("/v1/scenes/mirror_room/frame.png", params={"width": 64, "height": 36})
            assert frame.status_code == 200, frame.text
            assert decode(frame.content, ".png").pixels[..., :3].mean() > 0.02
    finally:
        # uvicorn re-raises the SIGTERM it drained on.
        assert server.stop() in (0, -signal.SIGTERM), server.log_tail()
