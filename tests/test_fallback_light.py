"""SPEC §2 fallback lighting: a stage with no UsdLux light gets a camera light (irradiance 1 along the
view) and a neutral environment (uniform radiance 0.25); `fallback_light="none"` leaves it unlit."""

from __future__ import annotations

import math

import numpy as np
import OpenImageIO as oiio
import pytest

from probe_scenes import mirror_material, sphere
from renderer.options import BakeOptions, RenderOptions
from renderer.scene.stage import open_scene
from usd_builders import bind, camera, distant_light, new_stage, preview_material, quad

pytestmark = pytest.mark.gl

ENVIRONMENT = 0.25  # the neutral environment's radiance
# a white Lambertian surface facing the camera light (E = 1) in the uniform environment (E = pi 0.25):
# L = albedo / pi (1 + pi 0.25)
LAMBERT_LIT = 1.0 / math.pi + ENVIRONMENT
FACES = ("px", "nx", "py", "ny", "pz", "nz")


def white_plane_scene(tmp_path, lit: bool = False) -> str:
    """A white Lambertian plane (ior 1: F0 = 0, no specular) at z = 0 facing a camera at z = 4."""
    stage = new_stage(tmp_path / "plane.usda")
    plane = quad(stage, "/World/Plane", (0.0, 0.0, 0.0), 1.0, "z")
    bind(plane, preview_material(stage, "/World/White", diffuseColor=(1.0, 1.0, 1.0), ior=1.0, roughness=1.0))
    camera(stage, "/World/Camera", (0.0, 0.0, 4.0))
    if lit:
        distant_light(stage, "/World/Sun", (0.0, 0.0, 0.0), intensity=1.0)
    stage.Save()
    return str(tmp_path / "plane.usda")


def test_a_stage_without_light_gets_the_camera_light_and_the_neutral_environment(engine, tmp_path):
    scene = white_plane_scene(tmp_path)
    result = engine.render(scene, RenderOptions(width=160, height=90, reflections="sky", msaa=1))
    assert result.stats["fallback_light"] is True
    np.testing.assert_allclose(result.image[40:50, 75:85, :3], LAMBERT_LIT, rtol=0.02)  # SH9 of a constant: exact
    np.testing.assert_allclose(result.image[0:5, 0:5, :3], ENVIRONMENT, rtol=1e-3)  # the background
    assert open_scene(scene).info()["fallback_light"] is True


def test_fallback_light_none_leaves_the_stage_unlit_on_a_black_sky(engine, tmp_path):
    scene = white_plane_scene(tmp_path)
    result = engine.render(scene, RenderOptions(width=160, height=90, reflections="sky", msaa=1, fallback_light="none"))
    assert result.stats["fallback_light"] is False
    assert np.all(result.image[..., :3] == 0.0)
    assert open_scene(scene).info("none")["fallback_light"] is False


def test_a_stage_with_a_light_gets_no_fallback(engine, tmp_path):
    """The authored DistantLight alone: 1/pi, no environment term, a black sky."""
    scene = white_plane_scene(tmp_path, lit=True)
    result = engine.render(scene, RenderOptions(width=160, height=90, reflections="sky", msaa=1))
    assert result.stats["fallback_light"] is False and open_scene(scene).info()["fallback_light"] is False
    np.testing.assert_allclose(result.image[40:50, 75:85, :3], 1.0 / math.pi, rtol=0.02)
    assert np.all(result.image[0:5, 0:5, :3] == 0.0)


def test_a_mirror_sphere_reflects_the_neutral_environment(engine, tmp_path):
    """A white metal (F0 = 1) mirror at the origin seen from z = 4: the sphere's projected radius is
    about 40 px at 160 x 90; away from the camera light's highlight at its centre it shows 0.25."""
    stage = new_stage(tmp_path / "mirror.usda")
    sphere(stage, "/World/Mirror", (0.0, 0.0, 0.0), 1.0, mirror_material(stage, "/World/Chrome"))
    camera(stage, "/World/Camera", (0.0, 0.0, 4.0))
    stage.Save()
    scene = str(tmp_path / "mirror.usda")
    rows, cols = np.mgrid[0:90, 0:160]
    distance = np.hypot(rows + 0.5 - 45.0, cols + 0.5 - 80.0)
    ring = (distance > 12.0) & (distance < 32.0)
    lit = engine.render(scene, RenderOptions(width=160, height=90, reflections="sky", msaa=1))
    np.testing.assert_allclose(lit.image[ring][:, :3], ENVIRONMENT, rtol=0.03)
    unlit = engine.render(scene, RenderOptions(width=160, height=90, reflections="sky", msaa=1, fallback_light="none"))
    assert np.all(unlit.image[ring][:, :3] == 0.0)


@pytest.mark.parametrize("fallback", ["auto", "none"])
def test_a_bake_sees_the_environment_and_the_plane_lit_along_the_frame_camera(engine, tmp_path, fallback):
    """Baked at z = 2 between the plane and the camera: -Z sees the plane lit by the camera light of
    the stage's camera, +Z only the environment; with `none` both are black."""
    scene = white_plane_scene(tmp_path)
    out = tmp_path / "bake"
    manifest = engine.bake(scene, BakeOptions(position=(0.0, 0.0, 2.0), size=16,
                                              render=RenderOptions(reflections="sky", fallback_light=fallback)), out)
    faces = {name: oiio.ImageBuf(str(out / f"{name}.exr")).get_pixels(oiio.FLOAT) for name in FACES}
    on = fallback == "auto"
    assert manifest["options"]["fallback_light_used"] is on
    np.testing.assert_allclose(faces["pz"][..., :3], ENVIRONMENT if on else 0.0, rtol=1e-3)
    np.testing.assert_allclose(faces["nz"][6:10, 6:10, :3], LAMBERT_LIT if on else 0.0, rtol=0.03)
