"""Matrix helpers shared by the loader: USD's row-vector matrices to column-vector numpy, the
Z-up rotation, and transforming points and boxes."""

from __future__ import annotations

import numpy as np

# Z-up stage -> Y-up render world: (x, y, z) -> (x, z, -y)
Z_UP_TO_Y_UP = np.array(
    [[1, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1]], dtype=np.float64
)


def stage_to_world_matrix(up_axis: str) -> np.ndarray:
    """The rotation applied to every stage-space position (identity for a Y-up stage)."""
    return Z_UP_TO_Y_UP.copy() if up_axis == "Z" else np.eye(4)


def from_gf(matrix) -> np.ndarray:
    """Gf.Matrix4d (row vectors, p' = p·M) -> float64 4x4 for column vectors (p' = M·p)."""
    return np.array(matrix, dtype=np.float64).T


def transform_points(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply an affine 4x4 to (N, 3) points."""
    return points @ matrix[:3, :3].T + matrix[:3, 3]


def transform_direction(matrix: np.ndarray, direction) -> np.ndarray:
    """Rotate/scale a direction by the 3x3 part and normalise it."""
    d = matrix[:3, :3] @ np.asarray(direction, dtype=np.float64)
    length = np.linalg.norm(d)
    return d / length if length > 0 else d


# corner k of a box takes hi on axis a where CORNER_PICKS[k, a]: x in bit 2 of k, y in bit 1, z in bit 0
CORNER_PICKS = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], bool)


def box_corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(..., 8, 3) float64 corners of the boxes [lo, hi] ((..., 3) each), in CORNER_PICKS order."""
    return np.where(CORNER_PICKS, np.asarray(hi, np.float64)[..., None, :], np.asarray(lo, np.float64)[..., None, :])


def transform_bounds(matrix: np.ndarray, box_min: np.ndarray, box_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounds of a transformed box (its eight corners)."""
    moved = transform_points(matrix, box_corners(box_min, box_max))
    return moved.min(axis=0), moved.max(axis=0)


def axis_scales(matrix: np.ndarray) -> np.ndarray:
    """Length of each transformed basis axis: the world scale along local X, Y, Z."""
    return np.linalg.norm(matrix[:3, :3], axis=0)


def translation_matrix(position) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = position
    return m


def invertible(matrix: np.ndarray) -> bool:
    """Finite, with a finite inverse in float32: what drawing needs (normal matrices, probe boxes)."""
    single = np.asarray(matrix, np.float32)
    if not np.isfinite(single).all():
        return False
    try:
        inverse = np.linalg.inv(single)
    except np.linalg.LinAlgError:
        return False
    return bool(np.isfinite(inverse).all())
