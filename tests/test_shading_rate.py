"""Capture shading rate (renderer/culling/shading_rate.py): which draws are shaded per vertex, and
that a capture so shaded agrees with one shaded per fragment."""

from __future__ import annotations

import numpy as np
import OpenImageIO as oiio
import pytest

from conftest import SCENES, capture_draws, save_failure_images
from probe_scenes import save, sphere
from renderer.capture.cube import vertex_shaded
from renderer.culling.shading_rate import (
    VERTEX_SHADING_MAX_TEXELS,
    VERTEX_SHADING_MIN_ROUGHNESS,
    mean_triangle_area,
    texels_per_triangle,
)
from renderer.options import BakeOptions
from usd_builders import new_stage, preview_material

FACES = ("px", "nx", "py", "ny", "pz", "nz")


def test_mean_triangle_area():
    positions = np.array([(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 5), (2, 0, 5), (0, 2, 5)], np.float64)
    indices = np.array([0, 1, 2, 3, 4, 5])
    assert mean_triangle_area(positions, indices) == pytest.approx((0.5 + 2.0) / 2)


def test_texels_per_triangle_follows_area_scale_and_distance():
    """n = a s^2 (S / 2)^2 / d^2, d from the position to the nearest point of the world sphere;
    inf from inside the sphere."""
    uniform = np.diag([2.0, 2.0, 2.0, 1.0])
    uniform[:3, 3] = (10.0, 0.0, 0.0)
    stretched = np.diag([1.0, 3.0, 1.0, 1.0])
    stretched[:3, 3] = (0.0, 0.0, -7.0)
    models = np.stack([uniform, stretched, np.eye(4)])
    areas = np.array([0.01, 0.02, 0.03])
    centres = np.zeros((3, 3))
    radii = np.ones(3)
    texels = texels_per_triangle(models, areas, centres, radii, (0.0, 0.0, 0.0), 256)
    assert texels[0] == pytest.approx(0.01 * 2 ** 2 * 128 ** 2 / (10.0 - 2.0) ** 2, rel=1e-12)
    assert texels[1] == pytest.approx(0.02 * 3 ** 2 * 128 ** 2 / (7.0 - 3.0) ** 2, rel=1e-12)
    assert texels[2] == np.inf


def rate_scene(tmp_path) -> str:
    """Spheres 6 units from the origin: rough, glossy, rough double-sided; and a rough one at 40."""
    stage = new_stage(tmp_path / "rates.usda")
    rough = preview_material(stage, "/World/Looks/Rough", diffuseColor=(0.8, 0.3, 0.2), roughness=VERTEX_SHADING_MIN_ROUGHNESS)
    glossy = preview_material(stage, "/World/Looks/Glossy", diffuseColor=(0.2, 0.3, 0.8), roughness=0.3)
    sphere(stage, "/World/Rough", (6.0, 0.0, 0.0), 1.0, rough)
    sphere(stage, "/World/Glossy", (-6.0, 0.0, 0.0), 1.0, glossy)
    sphere(stage, "/World/TwoSided", (0.0, 0.0, 6.0), 1.0, rough).CreateDoubleSidedAttr(True)
    sphere(stage, "/World/Far", (0.0, 0.0, -40.0), 1.0, rough)
    return save(stage)


@pytest.mark.gl
def test_vertex_shading_takes_rough_single_sided_draws_with_small_triangles(engine, tmp_path):
    loaded, draws = capture_draws(engine, rate_scene(tmp_path))
    names = [d.item.path.rsplit("/", 1)[-1] for d in draws]
    geometry = draws[names.index("Rough")].geometry
    # the face size at which the rough sphere's mean triangle covers exactly the limit, seen from
    # the nearest point of its bounding sphere
    distance = 6.0 - geometry.radius
    limit_size = 2.0 * distance * np.sqrt(VERTEX_SHADING_MAX_TEXELS / geometry.triangle_area)

    def shaded(size: int) -> set[str]:
        flags = vertex_shaded(draws, loaded.gpu.texture, (0.0, 0.0, 0.0), size, VERTEX_SHADING_MAX_TEXELS)
        return {name for name, flag in zip(names, flags) if flag}

    assert shaded(int(limit_size * 0.95)) == {"Rough", "Far"}
    assert shaded(int(limit_size * 1.05) + 1) == {"Far"}, "beyond the limit the near sphere is shaded per fragment"
    assert not vertex_shaded(draws, loaded.gpu.texture, (0.0, 0.0, 0.0), 16, 0.0).any(), "limit 0: none"


@pytest.mark.gl
def test_vertex_shaded_capture_agrees_with_per_fragment_shading(engine, tmp_path):
    """The stress probe at 128 (most objects shaded per vertex) against the same bake shaded per
    fragment: coverage bit-equal; radiance within 1 % on average and 0.1 at the 99th percentile
    (measured: 0.2 % and 0.023, the sky averaging 0.5)."""
    faces = {}
    for label, limit in (("vertex", VERTEX_SHADING_MAX_TEXELS), ("fragment", 0.0)):
        engine.capture.vertex_shading_max_texels = limit
        try:
            engine.bake(str(SCENES / "stress.usda"), BakeOptions(probe="/World/StressProbe", time=12.0, size=128),
                        tmp_path / label)
        finally:
            engine.capture.vertex_shading_max_texels = VERTEX_SHADING_MAX_TEXELS
        faces[label] = np.concatenate([oiio.ImageBuf(str(tmp_path / label / f"{name}.exr")).get_pixels(oiio.FLOAT)
                                       for name in FACES])
    vertex, fragment = faces["vertex"], faces["fragment"]
    assert np.array_equal(vertex[..., 3], fragment[..., 3]), "the same texels are covered"
    assert not np.array_equal(vertex, fragment), "per-vertex shading took no draw"
    covered = fragment[..., 3] > 0
    difference = np.abs(vertex[..., :3] - fragment[..., :3])[covered]
    mean_relative = difference.mean() / fragment[..., :3][covered].mean()
    if mean_relative > 0.01 or np.percentile(difference, 99) > 0.1:
        save_failure_images("shading_rate_stress", vertex, fragment)
    assert mean_relative < 0.01
    assert np.percentile(difference, 99) < 0.1
