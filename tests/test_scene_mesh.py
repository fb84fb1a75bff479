"""UsdGeom.Mesh loading: triangulation, winding, normals, st, displayColor, bad data."""

import math

import numpy as np
import pytest

from renderer.scene import open_scene
from renderer.scene.mesh import SkipGprim, triangulate

QUAD_POINTS = "point3f[] points = [(0,0,0), (1,0,0), (1,1,0), (0,1,0)]"


def write(tmp_path, body: str, name: str = "scene.usda") -> str:
    path = tmp_path / name
    path.write_text("#usda 1.0\n" + body)
    return str(path)


def only_geometry(path: str):
    frame = open_scene(path).evaluate(0)
    assert len(frame.items) == 1
    return frame.geometries[frame.items[0].geometry_key]


def mesh(body: str) -> str:
    return f'def Mesh "M"\n{{\n{body}\n}}\n'


def triangle_normals(geometry) -> np.ndarray:
    p = geometry.positions[geometry.indices]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def test_polygons_are_fan_triangulated():
    topo = triangulate([3, 4, 5], list(range(12)), 12)
    assert topo.triangles.tolist() == [[0, 1, 2], [3, 4, 5], [3, 5, 6], [7, 8, 9], [7, 9, 10], [7, 10, 11]]


def test_degenerate_faces_and_repeated_points_are_dropped():
    # a 2-gon, a triangle repeating point 1, a good triangle
    topo = triangulate([2, 3, 3], [0, 1, 1, 1, 2, 0, 1, 2], 3)
    assert topo.corner_point[topo.triangles].tolist() == [[0, 1, 2]]


def test_hole_faces_are_not_drawn():
    topo = triangulate([3, 3], [0, 1, 2, 0, 2, 3], 4, holes=[0])
    assert topo.corner_point[topo.triangles].tolist() == [[0, 2, 3]]


@pytest.mark.parametrize(
    "counts, indices, points, message",
    [
        ([4], [0, 1, 2], 4, "sum to 4 but there are 3"),
        ([3], [0, 1, 7], 4, "reach 7"),
        ([3], [0, -1, 2], 4, "below 0"),
        ([], [], 4, "no faces"),
        ([2, 1], [0, 1, 2], 4, "no non-degenerate faces"),
    ],
)
def test_inconsistent_topology_is_refused(counts, indices, points, message):
    with pytest.raises(SkipGprim, match=message):
        triangulate(counts, indices, points)


def test_quad_and_pentagon_triangle_counts(tmp_path):
    path = write(tmp_path, mesh(
        "int[] faceVertexCounts = [4, 5]\n"
        "int[] faceVertexIndices = [0,1,2,3, 1,4,5,6,2]\n"
        "point3f[] points = [(0,0,0),(1,0,0),(1,1,0),(0,1,0),(2,0,0),(2,1,0),(1.5,2,0)]"
    ))
    geometry = only_geometry(path)
    assert geometry.triangle_count == 2 + 3
    assert geometry.positions.shape == (7, 3)  # vertex layout: one vertex per point
    assert np.allclose(triangle_normals(geometry), [0, 0, 1])  # counter-clockwise seen from +Z


def test_left_handed_orientation_flips_winding(tmp_path):
    right = only_geometry(write(tmp_path, mesh(f"int[] faceVertexCounts = [4]\nint[] faceVertexIndices = [0,1,2,3]\n{QUAD_POINTS}"), "r.usda"))
    left = only_geometry(write(tmp_path, mesh(
        f'uniform token orientation = "leftHanded"\nint[] faceVertexCounts = [4]\nint[] faceVertexIndices = [0,1,2,3]\n{QUAD_POINTS}'
    ), "l.usda"))
    assert right.indices.tolist() == [[0, 1, 2], [0, 2, 3]]
    assert left.indices.tolist() == [[0, 2, 1], [0, 3, 2]]
    assert np.allclose(triangle_normals(left), [0, 0, -1])
    assert np.allclose(left.normals, [0, 0, -1])  # computed normals follow the flipped winding


def test_computed_normals_are_area_weighted(tmp_path):
    # two triangles sharing edge p0-p1: normal +Z with |cross| = 1, and +Y with |cross| = 3
    path = write(tmp_path, mesh(
        "int[] faceVertexCounts = [3, 3]\nint[] faceVertexIndices = [0,1,2, 0,3,1]\n"
        "point3f[] points = [(0,0,0),(1,0,0),(0,1,0),(0,0,3)]"
    ))
    normals = only_geometry(path).normals
    shared = np.array([0, 3, 1]) / math.sqrt(10)
    assert np.allclose(normals, [shared, shared, [0, 0, 1], [0, 1, 0]], atol=1e-6)


def test_face_varying_normals_expand_to_one_vertex_per_corner(tmp_path):
    # two quads sharing an edge (6 points, 8 corners), a hard crease: each face its own normal
    path = write(tmp_path, mesh(
        "int[] faceVertexCounts = [4, 4]\nint[] faceVertexIndices = [0,1,4,3, 1,2,5,4]\n"
        "point3f[] points = [(0,0,0),(1,0,0),(2,0,0),(0,1,0),(1,1,0),(2,1,0)]\n"
        'normal3f[] primvars:normals = [(0,0,1),(0,0,1),(0,0,1),(0,0,1),(1,0,0),(1,0,0),(1,0,0),(1,0,0)] (interpolation = "faceVarying")'
    ))
    geometry = only_geometry(path)
    assert geometry.positions.shape == (8, 3) and geometry.normals.shape == (8, 3)
    assert geometry.positions[:4].tolist() == [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]
    assert geometry.normals[:4].tolist() == [[0, 0, 1]] * 4
    assert geometry.normals[4:].tolist() == [[1, 0, 0]] * 4
    assert geometry.indices.tolist() == [[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]]


def test_uniform_normals_and_indexed_vertex_normals(tmp_path):
    uniform = only_geometry(write(tmp_path, mesh(
        f"int[] faceVertexCounts = [3, 3]\nint[] faceVertexIndices = [0,1,2, 0,2,3]\n{QUAD_POINTS}\n"
        'normal3f[] primvars:normals = [(0,1,0), (1,0,0)] (interpolation = "uniform")'
    ), "u.usda"))
    assert uniform.normals.tolist() == [[0, 1, 0]] * 3 + [[1, 0, 0]] * 3
    indexed = only_geometry(write(tmp_path, mesh(
        f"int[] faceVertexCounts = [4]\nint[] faceVertexIndices = [0,1,2,3]\n{QUAD_POINTS}\n"
        'normal3f[] primvars:normals = [(0,0,2), (0,1,0)] (interpolation = "vertex")\n'
        "int[] primvars:normals:indices = [0, 1, 1, 0]"
    ), "i.usda"))
    assert indexed.normals.tolist() == [[0, 0, 1], [0, 1, 0], [0, 1, 0], [0, 0, 1]]  # normalised


def test_normals_attribute_and_primvar_precedence(tmp_path):
    topology = f"int[] faceVertexCounts = [4]\nint[] faceVertexIndices = [0,1,2,3]\n{QUAD_POINTS}\n"
    plain = only_geometry(write(tmp_path, mesh(topology + "normal3f[] normals = [(1,0,0),(1,0,0),(1,0,0),(1,0,0)]"), "a.usda"))
    assert plain.normals.tolist() == [[1, 0, 0]] * 4
    both = only_geometry(write(tmp_path, mesh(
        topology + "normal3f[] normals = [(1,0,0),(1,0,0),(1,0,0),(1,0,0)]\n"
        'normal3f[] primvars:normals = [(0,1,0)] (interpolation = "constant")'
    ), "b.usda"))
    assert both.normals.tolist() == [[0, 1, 0]] * 4


def test_indexed_face_varying_st(tmp_path):
    path = write(tmp_path, mesh(
        f"int[] faceVertexCounts = [4]\nint[] faceVertexIndices = [0,1,2,3]\n{QUAD_POINTS}\n"
        'texCoord2f[] primvars:st = [(0,0),(1,0),(1,1),(0,1)] (interpolation = "faceVarying")\n'
        "int[] primvars:st:indices = [0, 1, 2, 3]"
    ))
    geometry = only_geometry(path)
    assert np.allclose(geometry.uvs, geometry.positions[:, :2])  # corner layout, st = (x, y)


def test_vertex_st_keeps_the_point_layout(tmp_path):
    path = write(tmp_path, mesh(
        f"int[] faceVertexCounts = [4]\nint[] faceVertexIndices = [0,1,2,3]\n{QUAD_POINTS}\n"
        'texCoord2f[] primvars:st = [(0,0),(2,0),(2,2),(0,2)] (interpolation = "vertex")'
    ))
    geometry = only_geometry(path)
    assert geometry.positions.shape == (4, 3)
    assert geometry.uvs.tolist() == [[0, 0], [2, 0], [2, 2], [0, 2]]


@pytest.mark.parametrize(
    "authored, expected_colors, expected_diffuse",
    [
        ('color3f[] primvars:displayColor = [(0.2, 0.4, 0.6)]', None, (0.2, 0.4, 0.6)),
        ('color3f[] primvars:displayColor = [(1,0,0),(0,1,0)] (interpolation = "uniform")',
         [[1, 0, 0]] * 3 + [[0, 1, 0]] * 3, (1.0, 1.0, 1.0)),
        ('color3f[] primvars:displayColor = [(1,0,0),(0,1,0),(0,0,1),(1,1,1)] (interpolation = "vertex")',
         [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], (1.0, 1.0, 1.0)),
        ('color3f[] primvars:displayColor = [(1,0,0),(0,1,0),(0,0,1),(1,0,0),(0,0,1),(1,1,1)] (interpolation = "faceVarying")',
         [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 0, 0], [0, 0, 1], [1, 1, 1]], (1.0, 1.0, 1.0)),
    ],
)
def test_display_color_is_the_diffuse_without_a_material(tmp_path, authored, expected_colors, expected_diffuse):
    path = write(tmp_path, mesh(f"int[] faceVertexCounts = [3, 3]\nint[] faceVertexIndices = [0,1,2, 0,2,3]\n{QUAD_POINTS}\n{authored}"))
    frame = open_scene(path).evaluate(0)
    geometry = frame.geometries["/M"]
    material = frame.items[0].material
    assert material.vertex_input == (None if expected_colors is None else "diffuseColor")
    assert material.diffuse == pytest.approx(expected_diffuse)
    if expected_colors is None:
        assert geometry.colors is None
    else:
        assert np.allclose(geometry.colors, expected_colors)


@pytest.mark.parametrize(
    "body, problem",
    [
        ("int[] faceVertexCounts = [4]\nint[] faceVertexIndices = [0,1,2]\n" + QUAD_POINTS, "faceVertexCounts sum to 4 but there are 3"),
        ("int[] faceVertexCounts = [3]\nint[] faceVertexIndices = [0,1,9]\n" + QUAD_POINTS, "faceVertexIndices reach 9"),
        ("int[] faceVertexCounts = [3]\nint[] faceVertexIndices = [0,1,2]\npoint3f[] points = [(0,0,0),(nan,0,0),(1,1,0)]", "NaN or infinite points"),
        ("int[] faceVertexCounts = [3]\nint[] faceVertexIndices = [0,1,2]\npoint3f[] points = [(0,0,0),(inf,0,0),(1,1,0)]", "NaN or infinite points"),
        ("int[] faceVertexCounts = []\nint[] faceVertexIndices = []\npoint3f[] points = []", "has no points"),
    ],
)
def test_broken_mesh_is_skipped_with_a_problem(tmp_path, body, problem):
    path = write(tmp_path, mesh(body) + 'def Sphere "Fine"\n{\n}\n')
    scene = open_scene(path)
    frame = scene.evaluate(0)
    assert [item.path for item in frame.items] == ["/Fine"]
    assert any(w.prim == "/M" and w.feature == "geometry" and problem in w.detail and w.detail.endswith("skipped")
               for w in scene.warnings), scene.warnings


def test_primvar_of_wrong_length_is_ignored_with_a_problem(tmp_path):
    path = write(tmp_path, mesh(
        f"int[] faceVertexCounts = [4]\nint[] faceVertexIndices = [0,1,2,3]\n{QUAD_POINTS}\n"
        'texCoord2f[] primvars:st = [(0,0),(1,0)] (interpolation = "faceVarying")\n'
        "int[] primvars:st:indices = [0, 1, 0, 5]"
    ))
    scene = open_scene(path)
    geometry = scene.evaluate(0).geometries["/M"]
    assert geometry.uvs is None and geometry.triangle_count == 2
    assert "/M: primvar: primvar st has indices outside its 2 values; ignored" in [w.line for w in scene.warnings]


MISTYPED_NORMALS = mesh(QUAD_POINTS + """
int[] faceVertexCounts = [4]
int[] faceVertexIndices = [0, 1, 2, 3]
float[] normals = [1, 1, 1, 1] (interpolation = "vertex")
uniform token subdivisionScheme = "none"
""")


@pytest.mark.gl
def test_mistyped_normals_fall_back_to_computed_normals_and_the_mesh_renders(engine, tmp_path):
    from renderer.options import RenderOptions

    path = write(tmp_path, MISTYPED_NORMALS)
    geometry = only_geometry(path)
    np.testing.assert_allclose(geometry.normals, [[0.0, 0.0, 1.0]] * 4)  # computed: the quad faces +Z
    result = engine.render(path, RenderOptions(width=32, height=18, reflections="none", msaa=1))
    assert result.stats["triangles"] == 2 and result.image[..., :3].max() > 0.0
    warnings = engine.info(path)["warnings"]
    assert [(w["prim"], w["feature"]) for w in warnings] == [("/M", "normals")]
    assert "computed normals used" in warnings[0]["detail"]
