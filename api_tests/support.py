"""Helpers for the black-box tests: a local server process, image decoding, scene facts read from the
bundled USD files (ground truth the images are checked against), the headless Chromium that page tests
drive."""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import numpy as np
import pytest

from service.settings import BUNDLED_SCENES_DIR

REPO_ROOT = Path(__file__).resolve().parents[1]
SCENES_DIR = BUNDLED_SCENES_DIR  # the installed package's (the container's own in the api-tests image)
READY_TIMEOUT_S = 120.0
FACE_NAMES = ("px", "nx", "py", "ny", "pz", "nz")

CHROMIUM = Path("/usr/bin/chromium")
needs_chromium = pytest.mark.skipif(not CHROMIUM.exists(), reason="headless Chromium is not installed "
                                    "(/usr/bin/chromium; `make system-deps` installs Debian's chromium)")
CHROMIUM_FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                  "--disable-sync", "--no-first-run"]
# WebGL2 on the CPU (SwiftShader through ANGLE), for pages that render with three.js.
WEBGL_CHROMIUM_FLAGS = [flag for flag in CHROMIUM_FLAGS if flag != "--disable-gpu"] + [
    "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist"]


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@dataclass
class LocalServer:
    """`python -m service` (or `command`, run in `cwd`) in a subprocess with PROBE_* settings; its log
    goes to a file."""

    settings: dict
    folder: Path
    port: int = field(default_factory=free_port)
    process: subprocess.Popen | None = None
    command: tuple[str, ...] = (sys.executable, "-m", "service")
    cwd: Path = REPO_ROOT

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    @property
    def log_path(self) -> Path:
        return self.folder / "server.log"

    def start(self) -> LocalServer:
        env = dict(os.environ, EGL_PLATFORM=os.environ.get("EGL_PLATFORM", "surfaceless"))
        env.update({"PROBE_DATA_DIR": str(self.folder / "data"), "PROBE_LOG_LEVEL": "info"})
        env.update({f"PROBE_{name.upper()}": str(value) for name, value in self.settings.items()})
        self.folder.mkdir(parents=True, exist_ok=True)
        with open(self.log_path, "wb") as log:
            self.process = subprocess.Popen([*self.command, "--port", str(self.port)], cwd=self.cwd,
                                            env=env, stdout=log, stderr=subprocess.STDOUT)
        self.wait_ready()
        return self

    def wait_ready(self, timeout: float = READY_TIMEOUT_S) -> dict:
        give_up = time.monotonic() + timeout
        while time.monotonic() < give_up:
            if self.process.poll() is not None:
                raise RuntimeError(f"the server exited ({self.process.returncode}):\n{self.log_tail()}")
            try:
                answer = httpx.get(self.url + "/readyz", timeout=2)
                if answer.status_code == 200:
                    return answer.json()
            except httpx.TransportError:
                pass
            time.sleep(0.2)
        raise RuntimeError(f"the server was not ready within {timeout:g} s:\n{self.log_tail()}")

    def log_tail(self, lines: int = 40) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return "(no log)"

    def worker_pids(self) -> list[int]:
        return [worker["pid"] for worker in httpx.get(self.url + "/readyz", timeout=5).json()["workers"]]

    def stop(self) -> int | None:
        if self.process is None or self.process.poll() is not None:
            return self.process.returncode if self.process else None
        self.process.send_signal(signal.SIGTERM)
        try:
            return self.process.wait(timeout=60)
        except subprocess.TimeoutExpired:
            self.process.kill()
            return self.process.wait(timeout=10)


def wait_until(condition, timeout: float, interval: float = 0.05, what: str = "condition"):
    give_up = time.monotonic() + timeout
    while time.monotonic() < give_up:
        value = condition()
        if value:
            return value
        time.sleep(interval)
    raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")


# ---- images --------------------------------------------------------------------------------------


@dataclass
class Image:
    pixels: np.ndarray  # (H, W, C) float32; PNG scaled to 0..1, EXR linear
    format: str  # OpenImageIO's base type name: "uint8", "half", "float"
    channels: list[str]
    attributes: dict

    @property
    def size(self) -> tuple[int, int]:
        return self.pixels.shape[1], self.pixels.shape[0]


def decode(data: bytes, suffix: str) -> Image:
    import OpenImageIO as oiio

    with tempfile.NamedTemporaryFile(suffix=suffix) as file:
        file.write(data)
        file.flush()
        source = oiio.ImageInput.open(file.name)
        assert source is not None, f"OpenImageIO cannot read the {suffix} answer: {oiio.geterror()}"
        try:
            spec = source.spec()
            pixels = source.read_image(0, 0, 0, spec.nchannels, "float")
            attributes = {attribute.name: attribute.value for attribute in spec.extra_attribs}
            return Image(np.asarray(pixels, np.float32).reshape(spec.height, spec.width, spec.nchannels),
                         str(spec.format), list(spec.channelnames), attributes)
        finally:
            source.close()


# ---- scene facts ---------------------------------------------------------------------------------


def open_stage(name: str):
    from pxr import Usd

    return Usd.Stage.Open(str(SCENES_DIR / f"{name}.usda"))


def project(stage, world_point, width: int, height: int, time_code: float = 0.0, camera="/World/Camera"):
    """Pixel (column, row) of a world point through a USD camera whose horizontal aperture fits the
    image width (SPEC §2): x_ndc = focal / (aperture / 2) · x / −z, y_ndc likewise with the aperture
    scaled by height / width."""
    from pxr import Gf, UsdGeom

    cam = UsdGeom.Camera(stage.GetPrimAtPath(camera))
    eye_from_world = cam.ComputeLocalToWorldTransform(time_code).GetInverse()
    x, y, z = eye_from_world.Transform(Gf.Vec3d(*world_point))
    focal = cam.GetFocalLengthAttr().Get(time_code)
    half_aperture = cam.GetHorizontalApertureAttr().Get(time_code) / 2
    x_ndc = focal / half_aperture * x / -z
    y_ndc = focal / (half_aperture * height / width) * y / -z
    return (x_ndc + 1) / 2 * width, (1 - y_ndc) / 2 * height


def world_position(stage, prim_path: str, time_code: float = 0.0):
    from pxr import UsdGeom

    return tuple(UsdGeom.Xformable(stage.GetPrimAtPath(prim_path)).ComputeLocalToWorldTransform(time_code).ExtractTranslation())


def face_texel(direction, size: int) -> tuple[str, int, int]:
    """Inverse of SPEC §4's `faces` table: the face and texel (column i, row j) seen along a direction.
    With sc = 2s − 1, tc = 2t − 1 the table reads px (1, −tc, −sc), nx (−1, −tc, sc), py (sc, 1, tc),
    ny (sc, −1, −tc), pz (sc, −tc, 1), nz (−sc, −tc, −1)."""
    x, y, z = direction
    ax, ay, az = abs(x), abs(y), abs(z)
    if ax >= ay and ax >= az:
        face, sc, tc = ("px", -z / ax, -y / ax) if x > 0 else ("nx", z / ax, -y / ax)
    elif ay >= az:
        face, sc, tc = ("py", x / ay, z / ay) if y > 0 else ("ny", x / ay, -z / ay)
    else:
        face, sc, tc = ("pz", x / az, -y / az) if z > 0 else ("nz", -x / az, -y / az)
    column = min(size - 1, int(math.floor((sc + 1) / 2 * size)))
    row = min(size - 1, int(math.floor((tc + 1) / 2 * size)))
    return face, column, row


def marker_table(stage) -> dict:
    """cubemap_markers' customLayerData `markers`: name → {direction, emissiveColor, face, prim}."""
    return dict(stage.GetRootLayer().customLayerData["markers"])
