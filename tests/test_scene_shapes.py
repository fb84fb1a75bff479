"""Implicit gprims: bounds, enclosed volume (closure + outward winding), normals, smoothness."""

import math

import numpy as np
import pytest

from renderer.scene import open_scene


def write(tmp_path, body: str, name: str = "scene.usda") -> str:
    path = tmp_path / name
    path.write_text("#usda 1.0\n" + body)
    return str(path)


def shape(tmp_path, kind: str, attributes: str):
    frame = open_scene(write(tmp_path, f'def {kind} "S"\n{{\n{attributes}\n}}\n')).evaluate(0)
    return frame.geometries["/S"]


def enclosed_volume(geometry) -> float:
    """Divergence theorem: V = Σ p0 · (p1 × p2) / 6, positive for outward (CCW) winding."""
    p = geometry.positions[geometry.indices].astype(np.float64)
    return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6)


def assert_normals_agree_with_winding(geometry):
    p = geometry.positions[geometry.indices].astype(np.float64)
    face = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    assert np.allclose(np.linalg.norm(geometry.normals, axis=1), 1, atol=1e-5)
    for corner in range(3):
        assert (np.einsum("ij,ij->i", face, geometry.normals[geometry.indices[:, corner]]) > 0).all()


@pytest.mark.parametrize(
    "kind, attributes, bounds_max, volume",
    [
        ("Sphere", "double radius = 2", (2, 2, 2), 4 / 3 * math.pi * 8),
        ("Cube", "double size = 3", (1.5, 1.5, 1.5), 27),
        ("Cylinder", 'double radius = 1\ndouble height = 4\nuniform token axis = "X"', (2, 1, 1), math.pi * 4),
        ("Cone", 'double radius = 1\ndouble height = 2\nuniform token axis = "Y"', (1, 1, 1), math.pi * 2 / 3),
        ("Capsule", 'double radius = 0.5\ndouble height = 2\nuniform token axis = "Z"', (0.5, 0.5, 1.5), math.pi * 0.25 * 2 + 4 / 3 * math.pi * 0.125),
        ("Cylinder_1", "double radiusBottom = 1\ndouble radiusTop = 0.5\ndouble height = 2", (1, 1, 1), math.pi * 2 / 3 * (1 + 0.5 + 0.25)),
    ],
)
def test_closed_shapes_have_their_size_and_volume(tmp_path, kind, attributes, bounds_max, volume):
    geometry = shape(tmp_path, kind, attributes)
    assert np.allclose(geometry.bounds_max, bounds_max, atol=1e-6)
    assert np.allclose(geometry.bounds_min, -np.array(bounds_max), atol=1e-6)
    # 128 segments, 64 rings: the polygonal volume is within 0.2% of the smooth one (exact for the cube)
    assert enclosed_volume(geometry) == pytest.approx(volume, rel=2e-3)
    assert_normals_agree_with_winding(geometry)
    assert geometry.uvs.shape == (len(geometry.positions), 2)


def test_sphere_is_smooth_enough_for_a_mirror_at_1080p(tmp_path):
    geometry = shape(tmp_path, "Sphere", "double radius = 1")
    assert geometry.triangle_count == 128 * 64 * 2 - 2 * 128  # no triangles at the poles' zero-area slivers
    assert np.allclose(np.linalg.norm(geometry.positions, axis=1), 1, atol=1e-6)
    assert np.allclose(geometry.normals, geometry.positions, atol=1e-6)  # smooth normals
    # a sphere filling 1080 pixels: the outline deviates under half a pixel from the true circle
    p = geometry.positions[geometry.indices]
    edge_midpoints = 0.5 * (p[:, 0] + p[:, 1])
    sag = 1 - np.linalg.norm(edge_midpoints, axis=1).min()
    assert sag * 540 < 0.5


def test_cone_apex_is_at_plus_half_height(tmp_path):
    geometry = shape(tmp_path, "Cone", 'double radius = 1\ndouble height = 2\nuniform token axis = "Y"')
    apex = geometry.positions[geometry.positions[:, 1] > 0.999]
    assert np.allclose(apex[:, [0, 2]], 0, atol=1e-6)
    base = geometry.positions[geometry.positions[:, 1] < -0.999]
    assert np.linalg.norm(base[:, [0, 2]], axis=1).max() == pytest.approx(1, abs=1e-6)


@pytest.mark.parametrize(
    "axis, extent, normal",
    [("Z", (1, 2, 0), (0, 0, 1)), ("Y", (1, 0, 2), (0, 1, 0)), ("X", (0, 2, 1), (1, 0, 0))],
)
def test_plane_width_length_and_normal_follow_its_axis(tmp_path, axis, extent, normal):
    geometry = shape(tmp_path, "Plane", f'double width = 2\ndouble length = 4\nuniform token axis = "{axis}"')
    assert np.allclose(geometry.bounds_max, extent) and np.allclose(geometry.bounds_min, -np.array(extent))
    assert np.allclose(geometry.normals, normal)
    assert_normals_agree_with_winding(geometry)
    assert geometry.triangle_count == 2


def test_defaults_are_usd_schema_defaults(tmp_path):
    # Sphere radius 1, Cube size 2, Cylinder radius 1 height 2 axis Z
    assert np.allclose(shape(tmp_path, "Sphere", "").bounds_max, 1, atol=1e-6)
    assert np.allclose(shape(tmp_path, "Cube", "").bounds_max, 1)
    assert np.allclose(shape(tmp_path, "Cylinder", "").bounds_max, (1, 1, 1), atol=1e-6)


def test_zero_radius_sphere_is_skipped_with_a_problem(tmp_path):
    scene = open_scene(write(tmp_path, 'def Sphere "S"\n{\ndouble radius = 0\n}\n'))
    assert scene.evaluate(0).items == []
    assert "/S: geometry: has zero size; skipped" in [w.line for w in scene.warnings]


def test_animated_radius_rebuilds_the_geometry(tmp_path):
    scene = open_scene(write(tmp_path, 'def Sphere "S"\n{\ndouble radius.timeSamples = {0: 1, 10: 3}\n}\n'))
    first, later = scene.evaluate(0).geometries["/S"], scene.evaluate(5).geometries["/S"]
    assert first.bounds_max[0] == pytest.approx(1) and later.bounds_max[0] == pytest.approx(2)
    assert later.version != first.version
