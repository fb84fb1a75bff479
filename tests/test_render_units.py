"""Light units, emission and the camera model, checked against closed-form values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from renderer.camera import camera_view
from renderer.options import RenderOptions
from tests.conftest import save_failure_images
from tests.usd_builders import bind, camera, distant_light, new_stage, preview_material, quad

pytestmark = pytest.mark.gl


def test_white_lambert_plane_under_unit_distant_light_is_one_over_pi(engine, tmp_path):
    """diffuseColor 1 and ior 1 (F0 = 0: no specular), irradiance 1 -> radiance 1/pi (+-2 %)."""
    stage = new_stage(tmp_path / "lambert.usda")
    plane = quad(stage, "/World/Plane", (0.0, 0.0, 0.0), 2.0, "z")
    bind(plane, preview_material(stage, "/World/White", diffuseColor=(1.0, 1.0, 1.0), ior=1.0, roughness=0.6))
    distant_light(stage, "/World/Sun", (0.0, 0.0, 0.0), intensity=1.0)  # travels along -Z: faces the plane
    camera(stage, "/World/Camera", (1.5, 0.8, 4.0), rotate_xyz=(-10.0, 20.0, 0.0))  # off the mirror direction
    stage.Save()
    result = engine.render(str(tmp_path / "lambert.usda"), RenderOptions(width=160, height=90, reflections="sky", msaa=1))
    centre = result.image[40:50, 70:90, :3]
    expected = 1.0 / math.pi
    if not np.allclose(centre, expected, rtol=0.02):
        save_failure_images("lambert_plane", result.image)
    assert np.allclose(centre, expected, rtol=0.02), f"radiance {centre.mean(axis=(0, 1))} != 1/pi"


def test_emissive_quad_on_black_sky_renders_its_emission_exactly(engine, tmp_path):
    stage = new_stage(tmp_path / "emit.usda")
    plane = quad(stage, "/World/Glow", (0.0, 0.0, 0.0), 1.0, "z")
    bind(plane, preview_material(stage, "/World/Emit", diffuseColor=(0.0, 0.0, 0.0), emissiveColor=(2.0, 0.5, 0.25), ior=1.0))
    camera(stage, "/World/Camera", (0.0, 0.0, 3.0))
    stage.Save()
    result = engine.render(str(tmp_path / "emit.usda"), RenderOptions(width=160, height=90, reflections="sky", fallback_light="none"))
    interior = result.image[35:55, 70:90]
    assert np.array_equal(interior[..., :3], np.broadcast_to([2.0, 0.5, 0.25], interior[..., :3].shape))
    assert np.all(result.image[0:5, 0:5, :3] == 0.0), "the sky is black where nothing is authored"


@pytest.mark.parametrize("point", [(0.0, 0.0, -5.0), (1.2, 0.6, -4.0), (-2.0, -0.9, -6.5)])
def test_world_point_projects_to_the_pixel_the_usd_camera_model_predicts(engine, tmp_path, point):
    """Horizontal aperture fits the width: x_ndc = (x / -z) * 2 f / A_h, y_ndc = x_ndc-scale * W/H."""
    width, height, focal, aperture = 320, 180, 30.0, 36.0
    stage = new_stage(tmp_path / "project.usda")
    marker = quad(stage, "/World/Marker", point, 0.02, "z")
    bind(marker, preview_material(stage, "/World/Emit", diffuseColor=(0.0, 0.0, 0.0), emissiveColor=(1.0, 1.0, 1.0)))
    camera(stage, "/World/Camera", (0.0, 0.0, 0.0), focal=focal, aperture=aperture)
    stage.Save()
    result = engine.render(str(tmp_path / "project.usda"), RenderOptions(width=width, height=height, reflections="none",
                                                                              fallback_light="none"))
    x, y, z = point
    scale = 2.0 * focal / aperture
    x_ndc, y_ndc = x / -z * scale, y / -z * scale * width / height
    expected = ((x_ndc + 1.0) / 2.0 * width, (1.0 - y_ndc) / 2.0 * height)
    weights = result.image[..., 0]
    rows, cols = np.nonzero(weights > 0.0)
    assert rows.size > 0, "marker not visible"
    centroid = (float(np.average(cols + 0.5, weights=weights[rows, cols])), float(np.average(rows + 0.5, weights=weights[rows, cols])))
    assert abs(centroid[0] - expected[0]) <= 1.0 and abs(centroid[1] - expected[1]) <= 1.0, (centroid, expected)


def test_light_diffuse_multiplier_scales_lambert_response(engine, tmp_path):
    """UsdLux inputs:diffuse = 0.25 on the light quarters the 1/pi Lambert radiance."""
    stage = new_stage(tmp_path / "half.usda")
    plane = quad(stage, "/World/Plane", (0.0, 0.0, 0.0), 2.0, "z")
    bind(plane, preview_material(stage, "/World/White", diffuseColor=(1.0, 1.0, 1.0), ior=1.0))
    distant_light(stage, "/World/Sun", (0.0, 0.0, 0.0), intensity=1.0).CreateDiffuseAttr(0.25)
    camera(stage, "/World/Camera", (1.5, 0.8, 4.0), rotate_xyz=(-10.0, 20.0, 0.0))
    stage.Save()
    result = engine.render(str(tmp_path / "half.usda"), RenderOptions(width=160, height=90, reflections="sky", msaa=1))
    assert np.allclose(result.image[40:50, 70:90, :3], 0.25 / math.pi, rtol=0.02)


def test_sphere_light_lights_a_plane_as_pi_L_r2_over_d2_and_casts_a_shadow_cube(engine, tmp_path):
    """A SphereLight (radius r, radiance L) at height h over a white Lambert plane: directly below,
    E = pi L (r / h)^2 and radiance E / pi; a small occluder halfway hides that point (shadow cube)."""
    from pxr import Gf, UsdGeom, UsdLux

    radius, height, radiance = 0.1, 2.0, 50.0
    stage = new_stage(tmp_path / "sphere_light.usda")
    floor = quad(stage, "/World/Floor", (0.0, 0.0, 0.0), 3.0, "y")
    bind(floor, preview_material(stage, "/World/White", diffuseColor=(1.0, 1.0, 1.0), ior=1.0, roughness=0.8))
    light = UsdLux.SphereLight.Define(stage, "/World/Lamp")
    light.CreateRadiusAttr(radius)
    light.CreateIntensityAttr(radiance)
    UsdGeom.XformCommonAPI(light).SetTranslate(Gf.Vec3d(0.0, height, 0.0))
    blocker = UsdGeom.Cube.Define(stage, "/World/Blocker")
    blocker.CreateSizeAttr(0.2)
    UsdGeom.XformCommonAPI(blocker).SetTranslate(Gf.Vec3d(1.2, 1.0, 0.0))
    camera(stage, "/World/Camera", (0.0, 6.0, 0.01), rotate_xyz=(-90.0, 0.0, 0.0), focal=20.0)
    stage.Save()
    result = engine.render(str(tmp_path / "sphere_light.usda"), RenderOptions(width=160, height=90, reflections="none", msaa=1))
    frame = result.frame
    view = camera_view(frame.cameras["/World/Camera"], 160, 90)

    def pixel(point):
        clip = view.view_projection.astype(np.float64) @ np.append(point, 1.0)
        ndc = clip[:3] / clip[3]
        return int((1.0 - ndc[1]) / 2.0 * 90), int((ndc[0] + 1.0) / 2.0 * 160)

    below = result.image[pixel((0.0, 0.0, 0.0))][:3]
    assert np.allclose(below, radiance * (radius / height) ** 2, rtol=0.03), below
    shadowed = result.image[pixel((2.4, 0.0, 0.0))][:3]  # the blocker lies on the ray to the lamp
    lit_twin = result.image[pixel((0.0, 0.0, 2.4))][:3]  # same distance, nothing in the way
    assert np.all(shadowed < 0.05 * lit_twin), (shadowed, lit_twin)
