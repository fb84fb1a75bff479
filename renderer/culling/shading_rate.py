"""Shading rate of the draws of a shaded capture: per fragment, or per vertex where triangles
cover only a few texels.

A face of S texels spans 90 degrees, so a texel at the face centre subtends (2 / S)^2 sr. A
triangle of world area a facing the probe from distance d subtends a / d^2 sr, so it covers
    n = a (S / 2)^2 / d^2 texels
(up to 3 sqrt 3, about 5.2 times more towards the face corners, whose texels subtend less). A draw
is shaded per vertex when its mean triangle, put at the nearest point of its world bounding
sphere, covers at most VERTEX_SHADING_MAX_TEXELS. Colours interpolated over such a triangle differ
from colours shaded per texel only by how the shading curves across a few texels, while
llvmpipe's rasteriser shades whole 4 x 4 blocks of a small triangle's texels (and the vertices are
shared by about two triangles each): measured on the stress probe at 512^2, per-vertex shading of
its small objects halves the capture (bench/capture.py prints both rates side by side).

Only single-sided, untextured, rough draws qualify: a vertex cannot tell which side of a
double-sided surface is seen, a texture fetched per vertex would skip its mip filtering, and a
glossier GGX lobe (alpha = roughness^2 below 0.25 rad) is narrower than the angle between the
normals of neighbouring vertices, so a highlight or a sharp reflection falling between them would
be lost (measured: a sun highlight on the stress scene's chrome torus, roughness 0.25). For the
same reason a round implicit gprim drawn at a coarse level of detail (lod.py) qualifies only
while its vertex normals, 2 pi / N apart for N segments, are at most VERTEX_SHADING_MAX_NORMAL_STEP
apart: at 32 segments (11 degrees) the sun's highlight on a rough sphere broke into dots. The rule
depends on the draws, the capture position and the face size only, so every strategy shades alike.
"""

from __future__ import annotations

import math

import numpy as np

from ..scene.types import DrawItem
from .bounds import largest_axis_scales, world_spheres

VERTEX_SHADING_MAX_TEXELS = 4.0  # mean texels per triangle, at the face centre
VERTEX_SHADING_MIN_ROUGHNESS = 0.5  # perceptual roughness
VERTEX_SHADING_MAX_NORMAL_STEP = math.radians(6.0)  # between neighbouring vertex normals of a round gprim


def may_shade_per_vertex(item: DrawItem, material_variant: int) -> bool:
    """Single-sided, no material texture bound nor clearcoat (`material_variant` 0: shading.programs.material_variant),
    roughness at least VERTEX_SHADING_MIN_ROUGHNESS."""
    return (not item.double_sided and material_variant == 0
            and item.material.roughness >= VERTEX_SHADING_MIN_ROUGHNESS)


def normals_close_enough(segments: int) -> bool:
    """A round gprim tessellated with `segments` around its axis (0: a mesh, whose normals are
    the author's) has vertex normals at most VERTEX_SHADING_MAX_NORMAL_STEP apart."""
    return segments == 0 or 2.0 * math.pi / segments <= VERTEX_SHADING_MAX_NORMAL_STEP


def mean_triangle_area(positions: np.ndarray, indices: np.ndarray) -> float:
    """Mean area of a mesh's triangles (object space)."""
    corners = np.asarray(positions, np.float64)[np.asarray(indices, np.int64).reshape(-1, 3)]
    if corners.shape[0] == 0:
        return 0.0
    cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    return float(0.5 * np.linalg.norm(cross, axis=1).mean())


def texels_per_triangle(models: np.ndarray, areas: np.ndarray, centres: np.ndarray, radii: np.ndarray,
                        position, size: int) -> np.ndarray:
    """(D,) texels a draw's mean triangle covers at the nearest point of its world bounding sphere,
    seen from `position` at the centre of a face of `size` texels; inf where `position` lies inside
    the sphere. `models` (D, 4, 4) object to world; `areas`, `centres`, `radii`: object space."""
    world_centres, world_radii = world_spheres(models, centres, radii)
    scale = largest_axis_scales(models)  # world area <= object area * scale^2
    distance = np.linalg.norm(world_centres - np.asarray(position, np.float64), axis=1) - world_radii
    texels = areas * scale ** 2 * (0.5 * size) ** 2 / np.maximum(distance, 1e-12) ** 2
    return np.where(distance > 0.0, texels, np.inf)
