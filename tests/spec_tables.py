"""SPEC §4's cubemap tables, written out by hand from the SPEC text, independently of
renderer/cubemap/faces.py, so that tests compare the renderer against the contract itself."""

from __future__ import annotations

import numpy as np

# `faces` layout: pixel (i, j) with sc = 2(i + 1/2)/N - 1, tc = 2(j + 1/2)/N - 1 looks along
SPEC_FACES = {
    "px": lambda sc, tc: (1.0, -tc, -sc),
    "nx": lambda sc, tc: (-1.0, -tc, sc),
    "py": lambda sc, tc: (sc, 1.0, tc),
    "ny": lambda sc, tc: (sc, -1.0, -tc),
    "pz": lambda sc, tc: (sc, -tc, 1.0),
    "nz": lambda sc, tc: (-sc, -tc, -1.0),
}
# `cube` layout: a pinhole photograph along the face axis, (forward, up), image right = forward x up
CUBE_CAMERA = {
    "px": ((1, 0, 0), (0, 1, 0)),
    "nx": ((-1, 0, 0), (0, 1, 0)),
    "py": ((0, 1, 0), (0, 0, 1)),
    "ny": ((0, -1, 0), (0, 0, -1)),
    "pz": ((0, 0, 1), (0, 1, 0)),
    "nz": ((0, 0, -1), (0, 1, 0)),
}
# `cross` cells (row, column) in units of N
CROSS_CELL = {"py": (0, 1), "nx": (1, 0), "nz": (1, 1), "px": (1, 2), "pz": (1, 3), "ny": (2, 1)}


def spec_direction(name, i, j, n):
    """Unit direction of `faces` texel (column i, row j) of face `name`, size n."""
    sc, tc = 2 * (i + 0.5) / n - 1, 2 * (j + 0.5) / n - 1
    d = np.array(SPEC_FACES[name](sc, tc), float)
    return d / np.linalg.norm(d)


def spec_texel(d, n):
    """SPEC's table inverted by hand: (face name, column, row) of the texel seen along d."""
    x, y, z = d
    ax, ay, az = abs(x), abs(y), abs(z)
    if ax >= ay and ax >= az:
        name, sc, tc = ("px", -z / ax, -y / ax) if x > 0 else ("nx", z / ax, -y / ax)
    elif ay >= az:
        name, sc, tc = ("py", x / ay, z / ay) if y > 0 else ("ny", x / ay, -z / ay)
    else:
        name, sc, tc = ("pz", x / az, -y / az) if z > 0 else ("nz", -x / az, -y / az)
    column = min(int((sc + 1) / 2 * n), n - 1)
    row = min(int((tc + 1) / 2 * n), n - 1)
    return name, column, row
