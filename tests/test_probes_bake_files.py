"""Bake outputs (SPEC §4, §5) read back with OpenImageIO: file names, sizes, channels, pixel types,
the EXR envmap attribute, MIP files, PNG crosses, provenance headers and the manifest's fields."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import OpenImageIO as oiio
import pytest

from conftest import REPO, SCENES
from renderer.options import BakeOptions

FACES = ("px", "nx", "py", "ny", "pz", "nz")
ROOM = SCENES / "mirror_room.usda"
N = 32
# OpenImageIO's names for OpenEXR's envmap header attribute
ENVMAP = {"cube": "CubeFace Environment", "latlong": "LatLong Environment"}


def spec_of(path) -> oiio.ImageSpec:
    image = oiio.ImageInput.open(str(path))
    assert image is not None, oiio.geterror()
    try:
        return image.spec()
    finally:
        image.close()


def assert_rgba(path, width: int, height: int, pixel_type) -> oiio.ImageSpec:
    spec = spec_of(path)
    assert (spec.width, spec.height) == (width, height), f"{path.name}: {spec.width} x {spec.height}"
    assert tuple(spec.channelnames) == ("R", "G", "B", "A"), f"{path.name}: channels {spec.channelnames}"
    assert spec.format == pixel_type, f"{path.name}: pixel type {spec.format}"
    return spec


def bake_cli(out, *arguments: str) -> dict:
    command = [sys.executable, "-m", "renderer", "bake", str(ROOM), "--probe", "/World/RoomProbe", "--size", str(N),
               "--strategy", "gs", *arguments, "--out", str(out)]
    done = subprocess.run(command, cwd=REPO, capture_output=True, text=True, timeout=120,
                          env={"EGL_PLATFORM": "surfaceless", "PATH": "/usr/bin:/bin"})
    assert done.returncode == 0, done.stderr
    return json.loads((out / "manifest.json").read_text())


@pytest.mark.parametrize("layout, float32", [("faces", False), ("faces", True), ("cube", False), ("latlong", True)])
def test_bake_files_have_the_spec_sizes_channels_and_pixel_types(engine, tmp_path, layout, float32):
    manifest = engine.bake(str(ROOM), BakeOptions(probe="/World/RoomProbe", size=N, layout=layout, float32=float32,
                                                  strategy="gs"), tmp_path)
    pixel_type = oiio.FLOAT if float32 else oiio.HALF
    assert manifest["pixel_type"] == ("float" if float32 else "half")
    for face in FACES:  # a bake always writes the six faces
        spec = assert_rgba(tmp_path / f"{face}.exr", N, N, pixel_type)
        assert spec.getattribute("provenance:gl_renderer") == engine.gl_renderer
        assert spec.getattribute("probe:prim") == "/World/RoomProbe"
    extra = {"faces": [], "cube": ["cube.exr"], "latlong": ["latlong.exr"]}[layout]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([f"{f}.exr" for f in FACES] + extra + ["manifest.json"])
    assert manifest["files"] == [f"{f}.exr" for f in FACES] + extra + ["manifest.json"]
    if layout != "faces":
        width, height = {"cube": (N, 6 * N), "latlong": (4 * N, 2 * N)}[layout]
        spec = assert_rgba(tmp_path / f"{layout}.exr", width, height, pixel_type)
        assert spec.getattribute("textureformat") == ENVMAP[layout]
    face = oiio.ImageBuf(str(tmp_path / "px.exr")).get_pixels(oiio.FLOAT)
    assert np.isfinite(face).all() and face[..., 3].min() == 1.0, "the closed room covers every texel"


def test_manifest_has_the_spec_fields(engine, tmp_path):
    manifest = engine.bake(str(ROOM), BakeOptions(probe="/World/RoomProbe", size=N, layout="cross", strategy="gs"), tmp_path)
    on_disk = json.loads((tmp_path / "manifest.json").read_text())
    assert on_disk == manifest
    assert manifest["schema_version"] == 1 and len(manifest["id"]) >= 16
    assert manifest["scene"] == "mirror_room" and manifest["time_code"] == 0.0
    assert manifest["probe"] == "/World/RoomProbe"
    np.testing.assert_allclose(manifest["position"], [0.6, 1.4, -0.5], atol=1e-6)
    np.testing.assert_allclose(manifest["proxy_box"]["min"], [-4.6, -1.4, -3.5], atol=1e-6)
    np.testing.assert_allclose(manifest["proxy_box"]["max"], [3.4, 2.6, 4.5], atol=1e-6)
    influence = manifest["influence_box"]
    assert np.all(np.asarray(influence["min"]) <= manifest["proxy_box"]["min"])
    assert np.all(np.asarray(influence["max"]) >= manifest["proxy_box"]["max"])
    assert manifest["face_size"] == N and manifest["layout"] == "cross"
    assert manifest["face_order"] == list(FACES)
    assert manifest["conventions"] == {"faces": "gl-cubemap", "cube": "openexr-cube", "latlong": "openexr-latlong",
                                       "cross": "hcross"}
    assert manifest["up_axis"]["stage"] == "Y"
    assert manifest["mips"] == [{"level": 0, "size": N, "roughness": 0.0}]
    sh = np.asarray(manifest["sh9"]["rgb"])
    assert sh.shape == (9, 3) and np.all(sh[0] > 0)
    assert set(manifest["phases_ms"]) >= {"load", "capture", "readback", "encode"}
    assert manifest["options"]["render"] == {"reflections": "parallax", "lighting": "lights", "bounces": 1,
                                                "fallback_light": "auto", "purposes": ["default", "render"]}
    assert set(manifest["provenance"]) == {"renderer", "usd_core", "openimageio", "gl_renderer"}
    assert manifest["provenance"]["gl_renderer"] == engine.gl_renderer
    assert_rgba(tmp_path / "cross.exr", 4 * N, 3 * N, oiio.HALF)


def test_cli_bake_with_mips_writes_every_level(tmp_path):
    manifest = bake_cli(tmp_path, "--mips", "--layout", "cube")
    levels = manifest["mips"]
    count = N.bit_length()  # 32 -> 32, 16, 8, 4, 2, 1
    assert [m["level"] for m in levels] == list(range(count))
    assert [m["size"] for m in levels] == [N >> m for m in range(count)]
    np.testing.assert_allclose([m["roughness"] for m in levels], np.arange(count) / (count - 1))
    for m in range(1, count):
        for face in FACES:
            assert_rgba(tmp_path / f"{face}_mip{m}.exr", N >> m, N >> m, oiio.HALF)
    assert not (tmp_path / f"px_mip{count}.exr").exists()
    # the rough levels are blurred versions of level 0: same mean radiance, less contrast
    sharp = np.stack([oiio.ImageBuf(str(tmp_path / f"{f}.exr")).get_pixels(oiio.FLOAT) for f in FACES])
    blurred = np.stack([oiio.ImageBuf(str(tmp_path / f"{f}_mip2.exr")).get_pixels(oiio.FLOAT) for f in FACES])
    assert abs(blurred[..., :3].mean() / sharp[..., :3].mean() - 1.0) < 0.15
    assert blurred[..., :3].std() < sharp[..., :3].std()
    cube = spec_of(tmp_path / "cube.exr")
    assert cube.getattribute("textureformat") == ENVMAP["cube"]


def test_cli_png_cross(tmp_path):
    bake_cli(tmp_path, "--layout", "cross", "--format", "png")
    spec = assert_rgba(tmp_path / "cross.png", 4 * N, 3 * N, oiio.UINT8)
    assert spec.nchannels == 4
    pixels = oiio.ImageBuf(str(tmp_path / "cross.png")).get_pixels(oiio.FLOAT)
    assert pixels[:N, :N, 3].max() == 0.0, "unused cells are transparent"
    assert pixels[N:2 * N, :, 3].min() == 1.0, "the middle row is four faces"
