"""Cubemap conventions: the one source of truth for face order, texel directions and capture
matrices (SPEC §4). Every layout, the GL capture and the shaders follow this module.

Face order is +X, -X, +Y, -Y, +Z, -Z (GL layer 0..5, names px nx py ny pz nz), in the Y-up
render world. A face texel (column i, row j) of an N x N face, row 0 first in memory, has
s = (i + 1/2)/N, t = (j + 1/2)/N, sc = 2s - 1, tc = 2t - 1 and holds the radiance seen along

    direction = major + sc * s_axis + tc * t_axis        (then normalised)

with the axes of FACE_AXES (the GL cube map selection table read backwards):

    face  major   s_axis  t_axis   direction at (sc, tc)
    px    +X      -Z      -Y       ( 1, -tc, -sc)
    nx    -X      +Z      -Y       (-1, -tc,  sc)
    py    +Y      +X      +Z       ( sc,  1,  tc)
    ny    -Y      +X      -Z       ( sc, -1, -tc)
    pz    +Z      +X      -Y       ( sc, -tc,  1)
    nz    -Z      -X      -Y       (-sc, -tc, -1)

Each face as stored (row 0 on top, column 0 on the left), labelled with the world axis
at each edge:

            px        nx        py        ny        pz        nz
            +Y        +Y        -Z        +Z        +Y        +Y
         +Z    -Z  -Z    +Z  -X    +X  -X    +X  -X    +X  +X    -X
            -Y        -Y        +Z        -Z        -Y        -Y

Compared with a photograph taken from the centre (layouts.to_cube), the side faces are
mirrored left-right and py, ny top-bottom.

The capture renders face f with capture_views(p)[f] and capture_projection(near, far) into
GL cube layer f. Window x = column, window y = row (window y = 0 is row 0 of the texture), so
NDC x = sc and NDC y = tc: the view's right axis is s_axis, its up axis t_axis and it looks
along `major` (lookAt with up -Y for the side faces, +Z for py, -Z for ny). Each view is a
proper rotation (det +1) and the projection is the standard GL one, so counter-clockwise front
faces stay counter-clockwise: no winding change is needed for the capture.
"""

from __future__ import annotations

import math
from enum import IntEnum

import numpy as np

from ..errors import BadOption


class Face(IntEnum):
    """Cube face = GL layer = GL_TEXTURE_CUBE_MAP_POSITIVE_X + value."""

    PX = 0
    NX = 1
    PY = 2
    NY = 3
    PZ = 4
    NZ = 5

    @property
    def label(self) -> str:
        """The SPEC name: px nx py ny pz nz."""
        return FACE_NAMES[self]

    @classmethod
    def parse(cls, name: str) -> Face:
        """A face from its SPEC name ("px" ... "nz")."""
        if name not in FACE_NAMES:
            raise BadOption(f"face must be one of {', '.join(FACE_NAMES)} (got {name!r})")
        return cls(FACE_NAMES.index(name))


FACE_NAMES = ("px", "nx", "py", "ny", "pz", "nz")

# FACE_AXES[f] = (major, s_axis, t_axis): direction = major + sc*s_axis + tc*t_axis.
FACE_AXES = np.array(
    [
        [(1, 0, 0), (0, 0, -1), (0, -1, 0)],  # px
        [(-1, 0, 0), (0, 0, 1), (0, -1, 0)],  # nx
        [(0, 1, 0), (1, 0, 0), (0, 0, 1)],  # py
        [(0, -1, 0), (1, 0, 0), (0, 0, -1)],  # ny
        [(0, 0, 1), (1, 0, 0), (0, -1, 0)],  # pz
        [(0, 0, -1), (-1, 0, 0), (0, -1, 0)],  # nz
    ],
    dtype=np.float64,
)


def direction(face, i, j, n: int) -> np.ndarray:
    """Unit direction through texel (column i, row j) of an n x n face; i, j may be arrays or
    fractional (the texel centre of integer (i, j) is at (i + 1/2)/n). Shape (..., 3) float64."""
    axes = FACE_AXES[np.asarray(face, np.intp)]
    major, s_axis, t_axis = axes[..., 0, :], axes[..., 1, :], axes[..., 2, :]
    sc = (2.0 * (np.asarray(i, np.float64) + 0.5) / n - 1.0)[..., None]
    tc = (2.0 * (np.asarray(j, np.float64) + 0.5) / n - 1.0)[..., None]
    d = major + sc * s_axis + tc * t_axis
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def face_directions(n: int) -> np.ndarray:
    """Directions of every texel centre: (6, n, n, 3) float64 indexed [face, row j, column i]."""
    jj, ii = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    return np.stack([direction(f, ii, jj, n) for f in Face])


def direction_to_face_texel(dirs) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The GL cube map lookup: for directions (..., 3) return (face, s, t) with face an int
    array and s, t in [0, 1] (texel column = floor(s*N), row = floor(t*N)). The major axis is
    the largest |component|; ties go to x, then y (GL leaves ties to the implementation)."""
    d = np.asarray(dirs, np.float64)
    axis = np.argmax(np.abs(d), axis=-1)
    major = np.take_along_axis(d, axis[..., None], axis=-1)[..., 0]
    if np.any(major == 0.0):
        raise BadOption("direction_to_face_texel: zero-length direction")
    face = 2 * axis + (major < 0)
    _, s_axis, t_axis = np.moveaxis(FACE_AXES[face], -2, 0)
    sc = np.sum(d * s_axis, axis=-1) / np.abs(major)
    tc = np.sum(d * t_axis, axis=-1) / np.abs(major)
    return face, 0.5 * (sc + 1.0), 0.5 * (tc + 1.0)


def capture_views(position) -> np.ndarray:
    """World -> view matrices of the six faces, (6, 4, 4) float32 for column vectors.
    Rows of the rotation: right = s_axis, up = t_axis, back = -major (the camera looks down -Z)."""
    p = np.asarray(position, np.float64).reshape(3)
    views = np.zeros((6, 4, 4), np.float64)
    for f in Face:
        major, s_axis, t_axis = FACE_AXES[f]
        rotation = np.stack([s_axis, t_axis, -major])
        views[f, :3, :3] = rotation
        views[f, :3, 3] = -rotation @ p
        views[f, 3, 3] = 1.0
    return views.astype(np.float32)


def capture_projection(near: float, far: float) -> np.ndarray:
    """GL perspective, 90 degree field of view, aspect 1, clip z in [-w, w]: (4, 4) float32.
    near and far are in scene units, 0 < near < far."""
    if not (0.0 < near < far) or not math.isfinite(far):
        raise BadOption(f"capture clip range needs 0 < near < far, finite (got near={near}, far={far})")
    return np.array(
        [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, (far + near) / (near - far), 2.0 * far * near / (near - far)],
            [0.0, 0.0, -1.0, 0.0],
        ],
        np.float32,
    )


def face_frustum_planes(position, near: float, far: float) -> np.ndarray:
    """Each face's view frustum as six planes (-s, +s, -t, +t side planes, near, far):
    (6, 6, 4) float64 rows (a, b, c, d) with unit normals pointing inside, so a point x is
    inside a plane when a*x + b*y + c*z + d >= 0 and that value is its distance."""
    p = np.asarray(position, np.float64).reshape(3)
    planes = np.zeros((6, 6, 4), np.float64)
    root_half = math.sqrt(0.5)
    for f in Face:
        major, s_axis, t_axis = FACE_AXES[f]
        # 90 degree frustum: |s.v| <= major.v and |t.v| <= major.v for v = x - p.
        normals = [
            (major + s_axis) * root_half,
            (major - s_axis) * root_half,
            (major + t_axis) * root_half,
            (major - t_axis) * root_half,
            major,
            -major,
        ]
        offsets = [0.0, 0.0, 0.0, 0.0, -near, far]  # major.v >= near, major.v <= far
        for k, (normal, offset) in enumerate(zip(normals, offsets)):
            planes[f, k, :3] = normal
            planes[f, k, 3] = offset - normal @ p
    return planes


def spheres_visible(planes: np.ndarray, centres, radii) -> np.ndarray:
    """Which faces may see each bounding sphere: (6, K) bool from face_frustum_planes' planes,
    sphere centres (K, 3) and radii (K,). Conservative: a sphere is culled only when it lies
    wholly outside one plane."""
    c = np.asarray(centres, np.float64).reshape(-1, 3)
    r = np.asarray(radii, np.float64).reshape(-1)
    distances = planes[..., :3].reshape(36, 3) @ c.T + planes[..., 3].reshape(36, 1)  # (6 faces x 6 planes, K)
    return distances.reshape(6, 6, -1).min(axis=1) >= -r


def texel_solid_angles(n: int) -> np.ndarray:
    """Exact solid angle of every texel of an n x n face, (n, n) float64 (the same on each face;
    the six faces sum to 4 pi). For a texel spanning [x0, x1] x [y0, y1] on the plane at distance
    1, omega = A(x0, y0) - A(x0, y1) - A(x1, y0) + A(x1, y1), A(x, y) = atan2(x*y, sqrt(x^2 + y^2 + 1))."""
    edges = np.linspace(-1.0, 1.0, n + 1)
    x, y = np.meshgrid(edges, edges, indexing="xy")
    corner = np.arctan2(x * y, np.sqrt(x * x + y * y + 1.0))
    return corner[:-1, :-1] - corner[1:, :-1] - corner[:-1, 1:] + corner[1:, 1:]
