"""Layouts against SPEC §4: markers in known directions must land where the SPEC's formulas put
them in every layout's file, faces and cube differ by the stated mirrorings, the cross is
seamless."""

import numpy as np
import pytest

from renderer.cubemap.faces import FACE_NAMES, face_directions
from renderer.cubemap.layouts import (
    faces_from_cube,
    faces_from_latlong,
    latlong_directions,
    sample_cubemap,
    to_cross,
    to_cube,
    to_latlong,
)
from renderer.encode import read_image, write_bake
from renderer.errors import BadOption
from tests.spec_tables import CROSS_CELL, CUBE_CAMERA, spec_direction, spec_texel


def photo_direction(name, i, j, n):
    forward, up = (np.array(v, float) for v in CUBE_CAMERA[name])
    right = np.cross(forward, up)
    x, y = 2 * (i + 0.5) / n - 1, 1 - 2 * (j + 0.5) / n
    d = forward + x * right + y * up
    return d / np.linalg.norm(d)


def photo_pixel(name, d, n):
    """(column, row) of direction d in the `cube` photograph of face `name`."""
    forward, up = (np.array(v, float) for v in CUBE_CAMERA[name])
    right = np.cross(forward, up)
    x, y = d @ right / (d @ forward), d @ up / (d @ forward)
    return round((x + 1) / 2 * n - 0.5), round((1 - y) / 2 * n - 0.5)


def latlong_pixel(d, height, width):
    """SPEC's lat-long formulas inverted: lambda = atan2(x, z), phi = asin(y)."""
    longitude, latitude = np.arctan2(d[0], d[2]), np.arcsin(d[1])
    return (0.5 - longitude / (2 * np.pi)) * (width - 1), (0.5 - latitude / np.pi) * (height - 1)


N = 16
# one marker per face, away from the edges and the poles, plus two near face edges
MARKER_DIRECTIONS = [(1, 0.3, -0.4), (-1, -0.2, 0.5), (0.3, 1, 0.45), (-0.4, -1, 0.2), (0.25, 0.35, 1), (-0.3, -0.4, -1), (1, 0.1, 0.93), (0.6, -0.93, -1)]


def marker_cubemap(d):
    """Black opaque faces with one white texel, the one SPEC's table gives for direction d;
    returns the faces and that texel's (face name, column, row)."""
    name, column, row = spec_texel(np.array(d, float) / np.linalg.norm(d), N)
    faces = np.zeros((6, N, N, 4), np.float32)
    faces[..., 3] = 1.0
    faces[FACE_NAMES.index(name), row, column, :3] = 1.0
    return faces, (name, column, row)


def brightest(image):
    row, column = np.unravel_index(np.argmax(image[..., 0]), image.shape[:2])
    return int(column), int(row)


@pytest.mark.parametrize("marker", MARKER_DIRECTIONS)
def test_marker_lands_where_spec_says_in_every_layout_file(tmp_path, marker):
    faces, (name, column, row) = marker_cubemap(marker)
    d = spec_direction(name, column, row, N)  # the marker texel's own direction

    write_bake(tmp_path / "faces", [faces], "faces")
    for face_name in FACE_NAMES:
        image, _ = read_image(tmp_path / "faces" / f"{face_name}.exr")
        if face_name == name:
            assert brightest(image) == (column, row)
        else:
            assert image[..., 0].max() == 0.0

    write_bake(tmp_path / "cube", [faces], "cube")
    cube, attributes = read_image(tmp_path / "cube" / "cube.exr")
    assert cube.shape == (6 * N, N, 4) and attributes["envmap"] == "cube"
    expected_column, expected_row = photo_pixel(name, d, N)
    assert brightest(cube) == (expected_column, FACE_NAMES.index(name) * N + expected_row)

    write_bake(tmp_path / "cross", [faces], "cross")
    cross, _ = read_image(tmp_path / "cross" / "cross.exr")
    cell_row, cell_column = CROSS_CELL[name]
    assert brightest(cross) == (cell_column * N + expected_column, cell_row * N + expected_row)

    write_bake(tmp_path / "latlong", [faces], "latlong")
    latlong, attributes = read_image(tmp_path / "latlong" / "latlong.exr")
    assert latlong.shape == (2 * N, 4 * N, 4) and attributes["envmap"] == "latlong"
    x, y = latlong_pixel(d, 2 * N, 4 * N)
    weight = latlong[..., 0]
    ys, xs = np.mgrid[0 : 2 * N, 0 : 4 * N]
    centroid = (np.sum(weight * xs) / weight.sum(), np.sum(weight * ys) / weight.sum())
    assert abs(centroid[0] - x) <= 1.0 and abs(centroid[1] - y) <= 1.0
    bx, by = brightest(latlong)
    assert abs(bx - x) <= 1.0 and abs(by - y) <= 1.0


def test_cube_faces_are_the_spec_photographs():
    n = 5
    cube = to_cube(face_directions(n))
    assert cube.shape == (6 * n, n, 3)
    for f, name in enumerate(FACE_NAMES):
        for j in range(n):
            for i in range(n):
                np.testing.assert_allclose(cube[f * n + j, i], photo_direction(name, i, j, n), atol=1e-12)


def test_cube_orientation_is_openexr_imfenvmap():
    """ImfEnvmap.cpp's CubeMap::pixelPosition and direction, with SPEC's pixel centres (i + 1/2)/N
    in place of OpenEXR's i/(N - 1)."""
    n = 4
    cube = to_cube(face_directions(n))

    def openexr_direction(f, x, y):
        top, bottom = f * n, f * n + n - 1
        position_in_face = {  # pixelPosition() solved for positionInFace
            0: (bottom - y, x), 1: (bottom - y, n - 1 - x), 2: (x, bottom - y),
            3: (x, y - top), 4: (n - 1 - x, bottom - y), 5: (x, bottom - y),
        }[f]
        px, py = (2 * (p + 0.5) / n - 1 for p in position_in_face)
        d = {0: (1, px, py), 1: (-1, px, py), 2: (px, 1, py), 3: (px, -1, py), 4: (px, py, 1), 5: (px, py, -1)}[f]
        return np.array(d) / np.linalg.norm(d)

    for f in range(6):
        for y in range(f * n, (f + 1) * n):
            for x in range(n):
                np.testing.assert_allclose(cube[y, x], openexr_direction(f, x, y), atol=1e-12)


def test_faces_and_cube_differ_by_exactly_the_spec_mirrorings():
    rng = np.random.default_rng(3)
    faces = rng.random((6, 6, 6, 4)).astype(np.float32)
    cube = to_cube(faces)
    for f, name in enumerate(FACE_NAMES):
        photo = cube[f * 6 : (f + 1) * 6]
        if name in ("py", "ny"):
            np.testing.assert_array_equal(photo, faces[f][::-1, :])  # top-bottom
        else:
            np.testing.assert_array_equal(photo, faces[f][:, ::-1])  # left-right
        assert not np.array_equal(photo, faces[f])
    np.testing.assert_array_equal(faces_from_cube(cube), faces)
    with pytest.raises(BadOption, match="N wide and 6N tall"):
        faces_from_cube(np.zeros((10, 2, 4)))


def reflect_across_edge(d, axis_a, axis_b):
    """Mirror a direction across the plane through the edge shared by faces a and b (d.a = d.b)."""
    normal = (np.asarray(axis_a, float) - axis_b) / np.sqrt(2)
    return d - 2 * (d @ normal) * normal


def test_cross_is_seamless_across_every_shared_edge():
    n = 8
    cross = to_cross(face_directions(n))
    assert cross.shape == (3 * n, 4 * n, 4)
    major = {name: np.array(CUBE_CAMERA[name][0], float) for name in FACE_NAMES}

    def cell(name):
        return np.array(CROSS_CELL[name]) * n

    # (face before the edge, face after it, "right": columns, "down": rows)
    edges = [("nx", "nz", "right"), ("nz", "px", "right"), ("px", "pz", "right"), ("py", "nz", "down"), ("nz", "ny", "down")]
    for a, b, way in edges:
        (ra, ca), (rb, cb) = cell(a), cell(b)
        for k in range(n):
            if way == "right":
                before, after = cross[ra + k, ca + n - 1, :3], cross[rb + k, cb, :3]
            else:
                before, after = cross[ra + n - 1, ca + k, :3], cross[rb, cb + k, :3]
            np.testing.assert_allclose(reflect_across_edge(before, major[a], major[b]), after, atol=1e-12, err_msg=f"{a}|{b}")
    # the horizontal strip also wraps around: pz's right column meets nx's left column
    for k in range(n):
        before, after = cross[n + k, 4 * n - 1, :3], cross[n + k, 0, :3]
        np.testing.assert_allclose(reflect_across_edge(before, major["pz"], major["nx"]), after, atol=1e-12)


def test_cross_cells_and_transparency():
    faces = np.zeros((6, 4, 4, 3), np.float32)
    for f in range(6):
        faces[f] = f + 1
    cross = to_cross(faces)
    for f, name in enumerate(FACE_NAMES):
        r, c = np.array(CROSS_CELL[name]) * 4
        np.testing.assert_array_equal(cross[r : r + 4, c : c + 4], np.concatenate([faces[f], np.ones((4, 4, 1))], -1))
    used = np.zeros((3, 4), bool)
    for r, c in CROSS_CELL.values():
        used[r, c] = True
    for r in range(3):
        for c in range(4):
            if not used[r, c]:
                assert not cross[r * 4 : r * 4 + 4, c * 4 : c * 4 + 4].any()  # colour and alpha 0


def test_latlong_directions_follow_spec():
    d = latlong_directions(8, 16)
    np.testing.assert_allclose(d[0, 5], [0, 1, 0], atol=1e-12)  # +Y on the top row
    np.testing.assert_allclose(d[-1, 5], [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(d[:, 0, 0], 0, atol=1e-12)  # x = 0: lambda = pi, the -Z meridian
    assert np.all(d[1:-1, 0, 2] < 0)
    # centre: lambda = 0 at x = (W-1)/2, between columns 7 and 8 of 16, phi = 0 between rows 3 and 4
    mid = 0.5 * (d[3, 7] + d[4, 8])
    np.testing.assert_allclose(mid / np.linalg.norm(mid), [0, 0, 1], atol=1e-12)
    # lambda = -pi/2 at x = 3(W-1)/4 looks along -X (sin(-pi/2) = -1)
    d = latlong_directions(5, 9)
    np.testing.assert_allclose(d[2, 6], [-1, 0, 0], atol=1e-12)


def smooth_function(dirs):
    """A smooth RGB function of direction, for resampling checks."""
    x, y, z = dirs[..., 0], dirs[..., 1], dirs[..., 2]
    return np.stack([0.5 + 0.5 * x, 1.0 + y * z, 0.3 + 0.2 * x * y + 0.4 * z], axis=-1)


def test_latlong_and_sampling_reproduce_a_smooth_function_across_edges():
    n = 32
    faces = smooth_function(face_directions(n)).astype(np.float32)
    latlong = to_latlong(faces)
    expected = smooth_function(latlong_directions(2 * n, 4 * n))
    assert np.max(np.abs(latlong - expected)) < 0.01
    # directions exactly on face edges and corners sample both neighbours
    edge_dirs = np.array([[1, 0.3, 1], [1, 1, -0.2], [-1, 1, 1], [0.2, -1, -1], [1, 1, 1]], float)
    samples = sample_cubemap(faces, edge_dirs)
    truth = smooth_function(edge_dirs / np.linalg.norm(edge_dirs, axis=1, keepdims=True))
    assert np.max(np.abs(samples - truth)) < 0.01


def test_faces_from_latlong_round_trip():
    n = 16
    latlong = smooth_function(latlong_directions(4 * n, 8 * n)).astype(np.float32)
    faces = faces_from_latlong(latlong, n)
    assert faces.shape == (6, n, n, 3)
    assert np.max(np.abs(faces - smooth_function(face_directions(n)))) < 0.01


def test_bad_cubemaps_are_refused():
    with pytest.raises(BadOption, match=r"\(6, N, N, C\)"):
        to_cube(np.zeros((5, 4, 4, 3)))
    with pytest.raises(BadOption, match="RGB or RGBA"):
        to_cross(np.zeros((6, 4, 4, 2)))
