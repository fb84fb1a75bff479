"""Cubemap layouts (SPEC §4) made from the six `faces` images of faces.py: OpenEXR's cube and
lat-long environment maps and the horizontal cross, plus seam-aware sampling of a cubemap.

Every function takes and returns float arrays indexed [row, column, channel], row 0 first in
the file; a cubemap is (6, N, N, C) in face order px nx py ny pz nz.

`cube` faces are pinhole photographs from the cube's centre: looking along the face axis with
up = +Y (px nx pz nz), +Z (py) or -Z (ny), image right = forward x up. Writing the photograph's
direction at pixel (i, j) with x = 2(i + 1/2)/N - 1 (right) and y = 1 - 2(j + 1/2)/N (up):

    face  forward  right  up    photo direction    `faces` direction at the same (i, j)
    px    +X       +Z     +Y    ( 1,  y,  x)       ( 1,  y, -x)    columns reversed
    nx    -X       -Z     +Y    (-1,  y, -x)       (-1,  y,  x)    columns reversed
    py    +Y       +X     +Z    ( x,  1,  y)       ( x,  1, -y)    rows reversed
    ny    -Y       +X     -Z    ( x, -1, -y)       ( x, -1,  y)    rows reversed
    pz    +Z       -X     +Y    (-x,  y,  1)       ( x,  y,  1)    columns reversed
    nz    -Z       +X     +Y    ( x,  y, -1)       (-x,  y, -1)    columns reversed

so a `cube` face is its `faces` image mirrored left-right (side faces) or top-bottom (py, ny).
"""

from __future__ import annotations

import numpy as np

from ..errors import BadOption
from .faces import Face, direction, direction_to_face_texel, face_directions

# Which image axis of a `faces` image is reversed to make its `cube` photograph.
_ROWS, _COLUMNS = 0, 1
CUBE_MIRROR_AXIS = {
    Face.PX: _COLUMNS,
    Face.NX: _COLUMNS,
    Face.PY: _ROWS,
    Face.NY: _ROWS,
    Face.PZ: _COLUMNS,
    Face.NZ: _COLUMNS,
}

# Horizontal cross cells (row, column) in units of N:      py
#                                                    nx  nz  px  pz
#                                                          ny
CROSS_CELLS = {
    Face.PY: (0, 1),
    Face.NX: (1, 0),
    Face.NZ: (1, 1),
    Face.PX: (1, 2),
    Face.PZ: (1, 3),
    Face.NY: (2, 1),
}


def check_faces(faces) -> np.ndarray:
    """The cubemap as a (6, N, N, C) float array, or one precise error."""
    a = np.asarray(faces)
    if a.ndim != 4 or a.shape[0] != 6 or a.shape[1] != a.shape[2] or a.shape[1] < 1:
        raise BadOption(f"a cubemap must be (6, N, N, C) faces (got shape {a.shape})")
    return a


def _mirror(image: np.ndarray, face: Face) -> np.ndarray:
    return np.flip(image, axis=CUBE_MIRROR_AXIS[face])


def to_cube(faces) -> np.ndarray:
    """OpenEXR cube environment map: the six photographs stacked top to bottom, (6N, N, C)."""
    a = check_faces(faces)
    return np.concatenate([_mirror(a[f], f) for f in Face], axis=0)


def faces_from_cube(cube) -> np.ndarray:
    """Inverse of to_cube: (6N, N, C) -> (6, N, N, C) `faces` images."""
    c = np.asarray(cube)
    if c.ndim != 3 or c.shape[0] != 6 * c.shape[1]:
        raise BadOption(f"a cube environment map must be N wide and 6N tall (got shape {c.shape})")
    n = c.shape[1]
    return np.stack([_mirror(c[f * n : (f + 1) * n], f) for f in Face])


def to_cross(faces) -> np.ndarray:
    """Horizontal cross of the `cube` photographs, (3N, 4N, 4). Colour and alpha of the faces
    are kept (alpha 1 where the faces have none); the six unused cells are 0 with alpha 0."""
    a = check_faces(faces)
    n, channels = a.shape[1], a.shape[3]
    if channels not in (3, 4):
        raise BadOption(f"a cross needs RGB or RGBA faces (got {channels} channels)")
    cross = np.zeros((3 * n, 4 * n, 4), np.float32)
    for f, (row, column) in CROSS_CELLS.items():
        cell = cross[row * n : (row + 1) * n, column * n : (column + 1) * n]
        cell[..., :channels] = _mirror(a[f], f)
        if channels == 3:
            cell[..., 3] = 1.0
    return cross


def latlong_directions(height: int, width: int) -> np.ndarray:
    """Directions of a lat-long map's pixels, (H, W, 3) float64: pixel (x, y) looks along
    (sin l cos p, sin p, cos l cos p) with l = -2 pi (x/(W-1) - 1/2), p = -pi (y/(H-1) - 1/2)."""
    x = np.arange(width, dtype=np.float64)
    y = np.arange(height, dtype=np.float64)
    longitude = -2.0 * np.pi * (x / max(width - 1, 1) - 0.5)
    latitude = -np.pi * (y / max(height - 1, 1) - 0.5)
    lon, lat = np.meshgrid(longitude, latitude, indexing="xy")
    return np.stack([np.sin(lon) * np.cos(lat), np.sin(lat), np.cos(lon) * np.cos(lat)], axis=-1)


def to_latlong(faces) -> np.ndarray:
    """OpenEXR lat-long environment map of the cubemap, (2N, 4N, C) float32, sampled bilinearly
    across face edges (sample_cubemap)."""
    a = check_faces(faces)
    n = a.shape[1]
    return sample_cubemap(a, latlong_directions(2 * n, 4 * n))


def pad_faces(faces) -> np.ndarray:
    """Each face with a one-texel border taken from its neighbours: (6, N+2, N+2, C).
    Border texel (i, j) (i or j in {-1, N}) takes the neighbour texel nearest to the direction
    of face f's plane extended to (i, j); a corner takes the corner texel it points at."""
    a = check_faces(faces)
    n = a.shape[1]
    padded = np.zeros((6, n + 2, n + 2, a.shape[3]), a.dtype)
    padded[:, 1:-1, 1:-1] = a
    ring = np.arange(-1, n + 1)
    jj, ii = np.meshgrid(ring, ring, indexing="ij")
    border = (ii < 0) | (ii >= n) | (jj < 0) | (jj >= n)
    i_border, j_border = ii[border], jj[border]
    for f in Face:
        face, column, row = nearest_texels(direction(f, i_border, j_border, n), n)
        padded[f, j_border + 1, i_border + 1] = a[face, row, column]
    return padded


def nearest_texels(dirs, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(face, column, row) integer arrays of the texels of an n x n cubemap containing dirs."""
    face, s, t = direction_to_face_texel(dirs)
    column = np.clip(np.floor(s * n).astype(np.intp), 0, n - 1)
    row = np.clip(np.floor(t * n).astype(np.intp), 0, n - 1)
    return face, column, row


def sample_cubemap(faces, dirs) -> np.ndarray:
    """Bilinear samples of the cubemap along dirs (..., 3): (..., C) float32. Within a face this
    is GL's bilinear filter; at an edge the missing neighbour comes from the adjacent face
    (pad_faces), like GL_TEXTURE_CUBE_MAP_SEAMLESS up to the corner texels."""
    a = check_faces(faces)
    n = a.shape[1]
    padded = pad_faces(a).astype(np.float32)
    face, s, t = direction_to_face_texel(dirs)
    # continuous texel coordinate in the padded face: texel centre k + 1/2 sits at k + 1
    u = s * n + 0.5
    v = t * n + 0.5
    u0 = np.clip(np.floor(u).astype(np.intp), 0, n)
    v0 = np.clip(np.floor(v).astype(np.intp), 0, n)
    fu = np.clip(u - u0, 0.0, 1.0)[..., None].astype(np.float32)
    fv = np.clip(v - v0, 0.0, 1.0)[..., None].astype(np.float32)
    top = padded[face, v0, u0] * (1 - fu) + padded[face, v0, u0 + 1] * fu
    bottom = padded[face, v0 + 1, u0] * (1 - fu) + padded[face, v0 + 1, u0 + 1] * fu
    return top * (1 - fv) + bottom * fv


def sample_latlong(image, dirs) -> np.ndarray:
    """Bilinear samples of a lat-long map (H, W, C) along dirs (..., 3): (..., C) float32.
    Columns 0 and W-1 both hold the -Z meridian, so longitude needs no wrap-around."""
    img = np.asarray(image, np.float32)
    if img.ndim != 3 or img.shape[0] < 2 or img.shape[1] < 2:
        raise BadOption(f"a lat-long map must be (H, W, C) with H, W >= 2 (got shape {img.shape})")
    h, w = img.shape[:2]
    d = np.asarray(dirs, np.float64)
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    longitude = np.arctan2(d[..., 0], d[..., 2])
    latitude = np.arcsin(np.clip(d[..., 1], -1.0, 1.0))
    x = (0.5 - longitude / (2.0 * np.pi)) * (w - 1)
    y = np.clip((0.5 - latitude / np.pi) * (h - 1), 0.0, h - 1)
    x0 = np.clip(np.floor(x).astype(np.intp), 0, w - 2)
    y0 = np.clip(np.floor(y).astype(np.intp), 0, h - 2)
    fx = (x - x0)[..., None].astype(np.float32)
    fy = (y - y0)[..., None].astype(np.float32)
    top = img[y0, x0] * (1 - fx) + img[y0, x0 + 1] * fx
    bottom = img[y0 + 1, x0] * (1 - fx) + img[y0 + 1, x0 + 1] * fx
    return top * (1 - fy) + bottom * fy


def faces_from_latlong(image, n: int) -> np.ndarray:
    """A (6, n, n, C) cubemap sampled from a lat-long map (a DomeLight texture, for its SH9)."""
    return sample_latlong(image, face_directions(n))
