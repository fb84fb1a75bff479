"""World bounding spheres and the largest axis scale of object-to-world matrices, vectorised over
K draws (models (K, 4, 4), column-vector convention)."""

from __future__ import annotations

import numpy as np


def world_spheres(models: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World bounding spheres of object-space spheres under models (K, 4, 4): centre = M c,
    radius = r * largest axis scale of M."""
    m3 = models[:, :3, :3]
    world = transform_rows(m3.transpose(0, 2, 1), centres) + models[:, :3, 3]
    return world, radii * largest_axis_scales(models)


def largest_axis_scales(models: np.ndarray) -> np.ndarray:
    """(K,) the largest length of the columns of each upper 3 x 3 of models (K, 4, 4)."""
    m3 = models[:, :3, :3]
    squared_scales = m3[:, 0, :] ** 2 + m3[:, 1, :] ** 2 + m3[:, 2, :] ** 2  # |column j|^2
    return np.sqrt(squared_scales.max(axis=1))


def transform_rows(matrices: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """rows[k] @ matrices[k] for (K, 3) rows and (K, 3, 3) matrices (row vectors: x' = x A)."""
    return rows[:, 0:1] * matrices[:, 0, :] + rows[:, 1:2] * matrices[:, 1, :] + rows[:, 2:3] * matrices[:, 2, :]
