"""SPEC §2 DistantLight units (UsdLux, as Storm draws them): `intensity` is a radiance over the
light's cone of `inputs:angle`, so the irradiance on a surface facing it is
color · intensity · 2^exposure · 2π(1 − cos(angle/2)); with `inputs:normalize` on, or an angle of
0, it is color · intensity · 2^exposure."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pxr import Gf, UsdLux

from renderer.options import RenderOptions
from renderer.scene.stage import open_scene
from usd_builders import bind, camera, new_stage, preview_material, quad

# (angle in degrees or None for the schema's 0.53, normalize, intensity, exposure)
CASES = [
    (None, False, 50000.0, 0.0),  # the schema's fallback intensity at its default angle: E ≈ 3.4
    (10.0, False, 40.0, 0.0),
    (60.0, False, 1.0, 1.0),
    (0.0, False, 2.0, 0.0),  # a delta light
    (10.0, True, 2.0, 0.0),
    (60.0, True, 0.5, 1.0),
]


def expected_irradiance(angle: float | None, normalize: bool, intensity: float, exposure: float) -> float:
    angle = 0.53 if angle is None else angle
    value = intensity * 2.0**exposure
    return value if normalize or angle == 0 else value * 2.0 * math.pi * (1.0 - math.cos(math.radians(angle) / 2.0))


def sun_scene(tmp_path, angle, normalize, intensity, exposure) -> str:
    """A white Lambertian plane (ior 1: no specular) facing +Z, lit along −Z, seen off the mirror direction."""
    stage = new_stage(tmp_path / "sun.usda")
    plane = quad(stage, "/World/Plane", (0.0, 0.0, 0.0), 2.0, "z")
    bind(plane, preview_material(stage, "/World/White", diffuseColor=(1.0, 1.0, 1.0), ior=1.0, roughness=0.6))
    sun = UsdLux.DistantLight.Define(stage, "/World/Sun")
    sun.CreateIntensityAttr(intensity)
    sun.CreateExposureAttr(exposure)
    sun.CreateColorAttr(Gf.Vec3f(1.0, 0.5, 0.25))
    if angle is not None:
        sun.CreateAngleAttr(angle)
    if normalize:
        sun.CreateNormalizeAttr(True)
    camera(stage, "/World/Camera", (1.5, 0.8, 4.0), rotate_xyz=(-10.0, 20.0, 0.0))
    stage.Save()
    return str(tmp_path / "sun.usda")


@pytest.mark.parametrize("angle, normalize, intensity, exposure", CASES)
def test_distant_light_irradiance_follows_the_cone_formula(tmp_path, angle, normalize, intensity, exposure):
    light = open_scene(sun_scene(tmp_path, angle, normalize, intensity, exposure)).evaluate(0).lights[0]
    expected = expected_irradiance(angle, normalize, intensity, exposure) * np.array([1.0, 0.5, 0.25])
    np.testing.assert_allclose(light.radiance, expected, rtol=1e-5)


def test_the_schema_fallback_intensity_gives_about_3_4():
    assert expected_irradiance(None, False, 50000.0, 0.0) == pytest.approx(3.36, abs=0.01)


@pytest.mark.gl
@pytest.mark.parametrize("angle, normalize, intensity, exposure", CASES)
def test_a_white_plane_facing_a_distant_light_shows_irradiance_over_pi(engine, tmp_path, angle, normalize, intensity,
                                                                        exposure):
    """L = albedo · E / π, ±2 % (half-float frame, no specular)."""
    scene = sun_scene(tmp_path, angle, normalize, intensity, exposure)
    result = engine.render(scene, RenderOptions(width=160, height=90, reflections="none", msaa=1))
    expected = expected_irradiance(angle, normalize, intensity, exposure) / math.pi * np.array([1.0, 0.5, 0.25])
    np.testing.assert_allclose(result.image[40:50, 70:90, :3], np.broadcast_to(expected, (10, 20, 3)), rtol=0.02)
