"""Order-2 spherical harmonics (SH9) of cubemap radiance, and the irradiance they give.

Real SH without the Condon-Shortley phase, coefficient k = l(l+1) + m for l = 0..2, m = -l..l:

    k  (l, m)   Y_k(x, y, z), unit direction
    0  (0,  0)  0.282095
    1  (1, -1)  0.488603 y
    2  (1,  0)  0.488603 z
    3  (1,  1)  0.488603 x
    4  (2, -2)  1.092548 xy
    5  (2, -1)  1.092548 yz
    6  (2,  0)  0.315392 (3z^2 - 1)
    7  (2,  1)  1.092548 xz
    8  (2,  2)  0.546274 (x^2 - y^2)

Projection: c_k = sum over texels of L(d) Y_k(d) d_omega (exact texel solid angles).
Irradiance (Ramamoorthi & Hanrahan 2001): E(n) = sum_k A_l c_k Y_k(n), A = (pi, 2pi/3, pi/4),
the cosine lobe's zonal coefficients. A constant radiance L gives c_0 = 2 sqrt(pi) L, every
other c_k = 0, and E = pi L.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..errors import BadOption
from .faces import Face, direction, texel_solid_angles
from .layouts import check_faces

SH_CONSTANTS = np.array([0.282095, 0.488603, 0.488603, 0.488603, 1.092548, 1.092548, 0.315392, 1.092548, 0.546274])
SH_BAND = np.array([0, 1, 1, 1, 2, 2, 2, 2, 2])
COSINE_LOBE = np.array([np.pi, 2.0 * np.pi / 3.0, np.pi / 4.0])  # A_l, per band
SH_FACE_SIZE = 32  # radiance_sh9 box-filters faces to 32 x 32 first: nine coefficients need no more


def sh_polynomials(dirs) -> np.ndarray:
    """The nine basis polynomials without their constants, (..., 9): 1, y, z, x, xy, yz,
    3z^2 - 1, xz, x^2 - y^2 of unit directions (..., 3)."""
    d = np.asarray(dirs, np.float64)
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    return np.stack([np.ones_like(x), y, z, x, x * y, y * z, 3.0 * z * z - 1.0, x * z, x * x - y * y], axis=-1)


def sh_basis(dirs) -> np.ndarray:
    """Y_0..Y_8 of unit directions (..., 3): (..., 9) float64."""
    return sh_polynomials(dirs) * SH_CONSTANTS


SH_BLOCKS = 64  # faces larger than this are projected in blocks: at most 64 x 64 per face


def _block_starts(n: int) -> np.ndarray:
    """First texel (row or column) of each projection block of an n-texel face edge."""
    blocks = min(n, SH_BLOCKS)
    return (np.arange(blocks) * n) // blocks


@lru_cache(maxsize=16)
def _block_basis(n: int) -> np.ndarray:
    """Y_k at the centre of every projection block, (6, B*B, 9); for n <= SH_BLOCKS each block is
    one texel, so the projection is exact."""
    starts = _block_starts(n)
    centres = (starts + np.append(starts[1:], n) - 1) / 2.0  # in texel coordinates
    jj, ii = np.meshgrid(centres, centres, indexing="ij")
    basis = np.stack([sh_basis(direction(f, ii, jj, n)).reshape(-1, 9) for f in Face])
    basis.flags.writeable = False
    return basis


def project_sh9(faces) -> np.ndarray:
    """SH9 of a cubemap's RGB radiance: faces (6, N, N, C >= 3) -> (9, 3) float64.
    c_k = sum over blocks of Y_k(block centre) * sum over the block's texels of L d_omega, where
    a block is one texel up to N = SH_BLOCKS, and N/SH_BLOCKS texels a side above (the basis is
    smooth at that scale; the radiance integral stays exact)."""
    a = check_faces(faces)
    if a.shape[3] < 3:
        raise BadOption(f"SH9 projection needs RGB faces (got {a.shape[3]} channels)")
    n = a.shape[1]
    starts = _block_starts(n)
    omega = texel_solid_angles(n)[..., None]
    basis = _block_basis(n)
    coeffs = np.zeros((9, 3))
    for f in Face:
        weighted = a[f, :, :, :3] * omega  # L d_omega, float64
        blocks = np.add.reduceat(np.add.reduceat(weighted, starts, axis=0), starts, axis=1)
        coeffs += basis[f].T @ blocks.reshape(-1, 3)
    return coeffs


def check_sh9(coeffs) -> np.ndarray:
    c = np.asarray(coeffs, np.float64)
    if c.shape != (9, 3):
        raise BadOption(f"SH9 coefficients must be 9 x 3 (got shape {c.shape})")
    return c


def sh_irradiance(coeffs, normals) -> np.ndarray:
    """Irradiance E(n) from SH9 radiance coefficients (9, 3) at unit normals (..., 3): (..., 3)."""
    c = check_sh9(coeffs)
    return sh_basis(normals) @ (c * COSINE_LOBE[SH_BAND][:, None])


def sh9_shader_uniform(coeffs) -> list[tuple[float, float, float]]:
    """The nine vec3 of `uniform vec3 sh9[9]`: c_k * A_l * (constant of Y_k), so the shader needs
    only the polynomials:

        vec3 irradiance(vec3 n) {
            return sh9[0] + sh9[1]*n.y + sh9[2]*n.z + sh9[3]*n.x
                 + sh9[4]*(n.x*n.y) + sh9[5]*(n.y*n.z) + sh9[6]*(3.0*n.z*n.z - 1.0)
                 + sh9[7]*(n.x*n.z) + sh9[8]*(n.x*n.x - n.y*n.y);
        }
    """
    c = check_sh9(coeffs)
    packed = c * (COSINE_LOBE[SH_BAND] * SH_CONSTANTS)[:, None]
    return [(float(r), float(g), float(b)) for r, g, b in packed]


def radiance_sh9(faces) -> np.ndarray:
    """SH9 of (6, n, n, C) faces read back from the GPU, box-filtered to SH_FACE_SIZE first when n is
    a multiple of it (a read-back of 256 x 256 faces then costs 64x less to project)."""
    faces = np.asarray(faces, np.float32)
    n = faces.shape[1]
    if n > SH_FACE_SIZE and n % SH_FACE_SIZE == 0:
        k = n // SH_FACE_SIZE
        faces = faces.reshape(6, SH_FACE_SIZE, k, SH_FACE_SIZE, k, faces.shape[3]).mean(axis=(2, 4))
    return project_sh9(faces)
