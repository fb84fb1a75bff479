"""Baked cubemaps against SPEC §4: every marker of the bundled cubemap_markers.usda lands on the pixel
the SPEC's formulas predict in every layout's file (faces, cube, latlong, cross), the `faces` and
`cube` files differ by exactly the stated mirrorings, and the cross is seamless."""

from __future__ import annotations

from functools import cache

import numpy as np
import OpenImageIO as oiio
import pytest
from pxr import Sdf

from conftest import SCENES, save_failure_images
from renderer.options import BakeOptions
from tests.spec_tables import CROSS_CELL, CUBE_CAMERA, SPEC_FACES

MARKERS_SCENE = SCENES / "cubemap_markers.usda"
N = 64
FACES = ("px", "nx", "py", "ny", "pz", "nz")

def read_exr(path) -> np.ndarray:
    image = oiio.ImageBuf(str(path))
    assert not image.has_error, image.geterror()
    return image.get_pixels(oiio.FLOAT)


def faces_pixel(face: str, d, n: int) -> tuple[float, float] | None:
    """Continuous (column, row) of direction d in the `faces` image of `face` (None: not on it).
    Inverts the SPEC_FACES table: the major component is 1 after dividing by it."""
    d = np.asarray(d, np.float64)
    major = np.array(SPEC_FACES[face](0.0, 0.0))
    along = d @ major
    if along <= 0 or np.max(np.abs(d)) > along + 1e-12:
        return None
    q = d / along
    s_axis = np.array(SPEC_FACES[face](1.0, 0.0)) - major
    t_axis = np.array(SPEC_FACES[face](0.0, 1.0)) - major
    sc, tc = q @ s_axis, q @ t_axis
    return (sc + 1) / 2 * n - 0.5, (tc + 1) / 2 * n - 0.5


def cube_pixel(face: str, d, n: int) -> tuple[float, float] | None:
    forward, up = (np.array(v, np.float64) for v in CUBE_CAMERA[face])
    right = np.cross(forward, up)
    d = np.asarray(d, np.float64)
    along = d @ forward
    if along <= 0 or np.max(np.abs(d)) > along + 1e-12:
        return None
    x, y = d @ right / along, d @ up / along
    return (x + 1) / 2 * n - 0.5, (1 - y) / 2 * n - 0.5


def latlong_pixel(d, height: int, width: int) -> tuple[float, float]:
    """SPEC's lat-long formulas inverted: lambda = atan2(x, z), phi = asin(y)."""
    d = np.asarray(d, np.float64) / np.linalg.norm(d)
    longitude, latitude = np.arctan2(d[0], d[2]), np.arcsin(d[1])
    return (0.5 - longitude / (2 * np.pi)) * (width - 1), (0.5 - latitude / np.pi) * (height - 1)


@cache
def marker_table() -> dict:
    """name -> (unit direction, emissive colour, face) from the scene's customLayerData."""
    data = Sdf.Layer.FindOrOpen(str(MARKERS_SCENE)).customLayerData
    return {name: (np.array(m["direction"], np.float64), np.array(m["emissiveColor"], np.float64), m["face"])
            for name, m in data["markers"].items()}


def marker_mask(image: np.ndarray, colour: np.ndarray) -> np.ndarray:
    """Pixels whose chromaticity (rgb / max) is the marker's and that are bright enough to be it."""
    rgb = image[..., :3]
    peak = rgb.max(axis=-1)
    lit = peak > 0.05 * colour.max()
    ratio = rgb / np.maximum(peak, 1e-6)[..., None]
    return lit & np.all(np.abs(ratio - colour / colour.max()) < 0.12, axis=-1)


def centroid_offset(image: np.ndarray, mask: np.ndarray, origin, wrap_width=None) -> tuple[float, float]:
    """Brightness-weighted mean (column, row) of the masked pixels minus `origin`; with wrap_width
    (a lat-long map, whose column 0 and W - 1 are one meridian) column offsets wrap around."""
    rows, columns = np.nonzero(mask)
    weights = image[rows, columns, :3].max(axis=-1)
    dx = columns - origin[0]
    if wrap_width is not None:
        dx = (dx + wrap_width / 2) % wrap_width - wrap_width / 2
    return float(np.average(dx, weights=weights)), float(np.average(rows - origin[1], weights=weights))


@pytest.fixture(scope="module")
def bakes(engine, tmp_path_factory) -> dict:
    """One bake per layout: {layout: (folder, manifest)}."""
    out = {}
    for layout in ("faces", "cube", "latlong", "cross"):
        folder = tmp_path_factory.mktemp(f"markers_{layout}")
        manifest = engine.bake(str(MARKERS_SCENE), BakeOptions(probe="/World/MarkerProbe", size=N, layout=layout,
                                                               strategy="gs"), folder)
        out[layout] = (folder, manifest)
    return out


def on_faces(direction, pixel_of) -> list[tuple[str, tuple[float, float]]]:
    return [(face, p) for face in FACES if (p := pixel_of(face, direction, N)) is not None]


def assert_marker_at(image, colour, predicted, name, where, tolerance=1.0, wrap_width=None):
    mask = marker_mask(image, colour)
    assert mask.any(), f"marker {name} not found in {where}"
    dx, dy = centroid_offset(image, mask, predicted, wrap_width)
    assert abs(dx) <= tolerance and abs(dy) <= tolerance, (
        f"marker {name} in {where} off by ({dx:.2f}, {dy:.2f}) px from SPEC's ({predicted[0]:.2f}, {predicted[1]:.2f})")


@pytest.mark.parametrize("name", sorted(m for m in marker_table() if not m.startswith("corner")))
def test_marker_lands_where_spec_predicts_in_faces_and_cube(bakes, name):
    direction, colour, face = marker_table()[name]
    folder = bakes["faces"][0]
    hits = on_faces(direction, faces_pixel)
    assert [f for f, _ in hits] == [face]
    predicted = hits[0][1]
    assert_marker_at(read_exr(folder / f"{face}.exr"), colour, predicted, name, f"{face}.exr")
    for other in FACES:
        if other != face:
            assert not marker_mask(read_exr(folder / f"{other}.exr"), colour).any(), f"marker {name} leaked onto {other}.exr"
    cube = read_exr(bakes["cube"][0] / "cube.exr")
    k = FACES.index(face)
    assert_marker_at(cube[k * N:(k + 1) * N], colour, cube_pixel(face, direction, N), name, f"cube.exr face {face}")


@pytest.mark.parametrize("name", sorted(m for m in marker_table() if not m.startswith("corner")))
def test_marker_lands_where_spec_predicts_in_latlong_and_cross(bakes, name):
    direction, colour, face = marker_table()[name]
    latlong = read_exr(bakes["latlong"][0] / "latlong.exr")
    height, width = latlong.shape[:2]
    assert (height, width) == (2 * N, 4 * N)
    x, y = latlong_pixel(direction, height, width)
    if abs(direction[1]) > 0.99:  # a pole: the marker spans every column of the top or bottom rows
        rows = np.nonzero(marker_mask(latlong, colour).any(axis=1))[0]
        assert rows.size and np.all(np.abs(rows - y) <= 3), f"pole marker {name} in rows {rows.tolist()}, SPEC: {y:.1f}"
    else:
        assert_marker_at(latlong, colour, (x, y), name, "latlong.exr", wrap_width=width - 1)
    cross = read_exr(bakes["cross"][0] / "cross.exr")
    row_cell, column_cell = CROSS_CELL[face]
    column, row = cube_pixel(face, direction, N)
    assert_marker_at(cross, colour, (column + column_cell * N, row + row_cell * N), name, "cross.exr")


def test_corner_marker_covers_the_corner_texel_of_px_py_pz_only(bakes):
    direction, colour, _ = marker_table()["corner_px_py_pz"]
    folder = bakes["faces"][0]
    for face in FACES:
        image = read_exr(folder / f"{face}.exr")
        mask = marker_mask(image, colour)
        if face not in ("px", "py", "pz"):
            assert not mask.any(), f"corner marker on {face}.exr"
            continue
        # the (1, 1, 1) corner of this face, nudged half a texel inside it
        nudged = direction.copy()
        axis = "xyz".index(face[1])
        nudged[[k for k in range(3) if k != axis]] *= 1 - 1.0 / N
        column, row = faces_pixel(face, nudged, N)
        assert mask[int(round(row)), int(round(column))], f"corner texel ({column:.0f}, {row:.0f}) of {face}.exr is not white"
        assert mask.sum() >= 2, f"corner marker covers {mask.sum()} texels of {face}.exr"


def test_faces_and_cube_differ_by_exactly_the_spec_mirrorings(bakes):
    folder = bakes["faces"][0]
    cube = read_exr(bakes["cube"][0] / "cube.exr")
    assert cube.shape == (6 * N, N, 4)
    for k, face in enumerate(FACES):
        faces_image = read_exr(folder / f"{face}.exr")
        photo = cube[k * N:(k + 1) * N]
        if face in ("py", "ny"):
            expected = faces_image[::-1]  # top-bottom
        else:
            expected = faces_image[:, ::-1]  # left-right
        if not np.array_equal(photo, expected):
            save_failure_images(f"cube_mirroring_{face}", photo, expected)
        assert np.array_equal(photo, expected), f"cube.exr face {face} is not the SPEC mirroring of {face}.exr"


def test_cross_cells_are_the_cube_faces_and_unused_cells_are_transparent(bakes):
    cross = read_exr(bakes["cross"][0] / "cross.exr")
    assert cross.shape == (3 * N, 4 * N, 4)
    cube = read_exr(bakes["cube"][0] / "cube.exr")
    used = np.zeros((3, 4), bool)
    for k, face in enumerate(FACES):
        row, column = CROSS_CELL[face]
        used[row, column] = True
        np.testing.assert_array_equal(cross[row * N:(row + 1) * N, column * N:(column + 1) * N], cube[k * N:(k + 1) * N])
    for row, column in zip(*np.nonzero(~used)):
        assert not cross[row * N:(row + 1) * N, column * N:(column + 1) * N].any(), f"unused cell {row, column} not 0"


# Edges shared by cells of the cross (and the wrap from pz's right to nx's left): for each,
# two (rows, columns) slices of the cross, the texel lines just either side of the edge.
def cross_seams(n: int) -> dict[str, tuple]:
    def cell(face):
        r, c = CROSS_CELL[face]
        return r * n, c * n

    seams = {}
    for left, right in (("nx", "nz"), ("nz", "px"), ("px", "pz")):
        (r0, c0), (r1, c1) = cell(left), cell(right)
        seams[f"{left}|{right}"] = ((slice(r0, r0 + n), c0 + n - 1), (slice(r1, r1 + n), c1))
    (r0, c0), (r1, c1) = cell("pz"), cell("nx")
    seams["pz|nx (wrap)"] = ((slice(r0, r0 + n), c0 + n - 1), (slice(r1, r1 + n), c1))
    for top, bottom in (("py", "nz"), ("nz", "ny")):
        (r0, c0), (r1, c1) = cell(top), cell(bottom)
        seams[f"{top}/{bottom}"] = ((r0 + n - 1, slice(c0, c0 + n)), (r1, slice(c1, c1 + n)))
    return seams


def seam_and_interior_errors(cross: np.ndarray, n: int) -> dict[str, tuple[float, float]]:
    """Per seam: mean |a - b| of the texels either side of it, and the same for the texel lines one
    and two texels inside the first cell (the capture's own smoothness at that edge)."""
    out = {}
    for name, (a, b) in cross_seams(n).items():
        first, second = cross[a][..., :3], cross[b][..., :3]
        if isinstance(a[0], slice):  # vertical edge: step one column inwards
            inner = cross[a[0], a[1] - 1][..., :3]
        else:
            inner = cross[a[0] - 1, a[1]][..., :3]
        out[name] = (float(np.mean(np.abs(first - second))), float(np.mean(np.abs(first - inner))))
    return out


@pytest.fixture(scope="module")
def showcase_cross(engine, tmp_path_factory) -> np.ndarray:
    """A cross of the showcase (sky gradient, sun, checker floor, statue) from above the floor."""
    folder = tmp_path_factory.mktemp("showcase_cross")
    engine.bake(str(SCENES / "reflections_showcase.usda"),
                BakeOptions(position=(1.5, 1.2, 2.0), size=N, layout="cross", strategy="gs"), folder)
    return read_exr(folder / "cross.exr")


def test_cross_is_seamless(showcase_cross):
    errors = seam_and_interior_errors(showcase_cross, N)
    for name, (seam, interior) in errors.items():
        assert seam <= 2.0 * interior + 0.02, f"seam {name}: mean |difference| {seam:.4f} vs {interior:.4f} inside a face"


def test_seam_check_catches_a_mirrored_face(showcase_cross):
    """The seam measure is sensitive: mirroring one cell (the classic cubemap bug) breaks its seams."""
    broken = showcase_cross.copy()
    r, c = CROSS_CELL["px"]
    broken[r * N:(r + 1) * N, c * N:(c + 1) * N] = broken[r * N:(r + 1) * N, c * N:(c + 1) * N][:, ::-1]
    errors = seam_and_interior_errors(broken, N)
    assert any(seam > 2.0 * interior + 0.02 for name, (seam, interior) in errors.items() if "px" in name)
