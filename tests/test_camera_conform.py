"""SPEC §2 camera conform: `fit` (the default, usdview's) shows the whole aperture, `crop` fills
the image with it (CameraUtil's policies; `horizontal` was the only framing before), and a request
with one side only takes the other from the camera's aspect."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, UsdGeom

from renderer.options import RenderOptions
from usd_builders import bind, new_stage, preview_material, quad

pytestmark = pytest.mark.gl

FOCAL, DEPTH = 50.0, 10.0
# (horizontal, vertical) aperture: a camera taller and one wider than the 16:9 image
CAMERAS = {"tall": (20.0, 40.0), "wide": (36.0, 9.0)}


def corner_scene(tmp_path, apertures) -> str:
    """Four emissive markers just inside the aperture's corners at distance DEPTH (the frustum's
    corners lie at ±A/2 · DEPTH / focal), seen by a camera at the origin looking down −Z."""
    h, v = apertures
    stage = new_stage(tmp_path / "corners.usda")
    glow = preview_material(stage, "/World/Glow", diffuseColor=(0.0, 0.0, 0.0), emissiveColor=(1.0, 1.0, 1.0), ior=1.0)
    half_x, half_y = 0.45 * h * DEPTH / FOCAL, 0.45 * v * DEPTH / FOCAL
    size = 0.03 * min(h, v) * DEPTH / FOCAL
    for name, sx, sy in (("TL", -1, 1), ("TR", 1, 1), ("BL", -1, -1), ("BR", 1, -1)):
        bind(quad(stage, f"/World/{name}", (sx * half_x, sy * half_y, -DEPTH), size, "z"), glow)
    cam = UsdGeom.Camera.Define(stage, "/World/Camera")
    cam.CreateFocalLengthAttr(FOCAL)
    cam.CreateHorizontalApertureAttr(h)
    cam.CreateVerticalApertureAttr(v)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.1, 100.0))
    stage.Save()
    return str(tmp_path / "corners.usda")


def corners_seen(image: np.ndarray) -> int:
    """How many image quadrants show a marker."""
    lit = image[..., 0] > 0.5
    rows, cols = lit.shape
    return sum(bool(q.any()) for q in (lit[:rows // 2, :cols // 2], lit[:rows // 2, cols // 2:],
                                       lit[rows // 2:, :cols // 2], lit[rows // 2:, cols // 2:]))


@pytest.mark.parametrize("shape", CAMERAS)
def test_fit_shows_the_whole_aperture_and_crop_cuts_its_corners(engine, tmp_path, shape):
    scene = corner_scene(tmp_path, CAMERAS[shape])
    frames = {conform: engine.render(scene, RenderOptions(width=160, height=90, conform=conform, reflections="none",
                                                          fallback_light="none")).image
              for conform in ("fit", "crop", "horizontal", "vertical")}
    assert corners_seen(frames["fit"]) == 4
    assert corners_seen(frames["crop"]) == 0
    # fit matches the image's long side against the camera's: vertically for the tall camera
    same_as_fit = "vertical" if shape == "tall" else "horizontal"
    np.testing.assert_array_equal(frames["fit"], frames[same_as_fit])
    np.testing.assert_array_equal(frames["crop"], frames["horizontal" if shape == "tall" else "vertical"])


@pytest.mark.parametrize("shape", CAMERAS)
def test_one_side_given_takes_the_camera_aspect(engine, tmp_path, shape):
    h, v = CAMERAS[shape]
    scene = corner_scene(tmp_path, (h, v))
    only_width = engine.render(scene, RenderOptions(width=160, reflections="none", fallback_light="none")).image
    assert only_width.shape[:2] == (round(160 * v / h), 160)
    assert corners_seen(only_width) == 4
    only_height = engine.render(scene, RenderOptions(height=90, reflections="none", fallback_light="none")).image
    assert only_height.shape[:2] == (90, round(90 * h / v))


def test_neither_side_given_is_1280_by_720(engine, tmp_path):
    scene = corner_scene(tmp_path, CAMERAS["tall"])
    image = engine.render(scene, RenderOptions(reflections="none", fallback_light="none", msaa=1)).image
    assert image.shape[:2] == (720, 1280)
