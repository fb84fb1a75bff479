"""Level of detail of round implicit gprims (Sphere, Cylinder, Cone, Capsule) in captures.

scene/shapes.py tessellates them with N segments around their axis, and at the same angular step
2 pi / N along a sphere's or a capsule's arcs: N = 128 in frames, and coarser levels of 64, 32
and 16 segments. A chord spanning 2 pi / N of a circle of radius r lies within its sagitta
r (1 - cos(pi / N)) of the surface; seen from distance d at the centre of a capture face of S
texels (S / 2 texels per unit of tangent) that is
    e = r (1 - cos(pi / N)) (S / 2) / d   texels.
A capture draws each round gprim at the coarsest level with e <= MAX_SAGITTA_TEXELS, where r is
the world radius of revolution (object radius times the largest axis scale) and d the distance to
the nearest point of the gprim's world bounding sphere; from inside that sphere, the finest. A
texel towards a face's corner subtends up to 3 times less along the radial direction, so there e
stays under 3 MAX_SAGITTA_TEXELS. Vertex normals are the shape's own at every level, so a coarser
level moves the outline by at most e and the shading hardly at all. Its triangles lie inside the
finest level's surface, by at most inset = r sin^2(pi / N) (a quad's centre, r cos^2(pi / N) from
the sphere's), so shadows cast by the finest level (a frame's shadow map) are looked up that much
further out along the normal, or the coarser surface would shadow itself.

The rule depends on the draws, the capture position and the face size only, so every capture
strategy draws the same levels. Frames always draw the finest level.
"""

from __future__ import annotations

import math
from typing import Sequence

MAX_SAGITTA_TEXELS = 0.25  # at the face centre


def sagitta_texels(radius: float, segments: int, distance: float, size: int) -> float:
    """e: texels between a chord of a `segments`-gon of `radius` and its circle, seen from
    `distance` at the centre of a face of `size` texels."""
    return radius * (1.0 - math.cos(math.pi / segments)) * (0.5 * size) / distance


def level_inset(radius: float, segments: int) -> float:
    """How far inside a round surface of `radius` its tessellation with `segments` may lie."""
    return radius * math.sin(math.pi / segments) ** 2


def detail_level(segments: Sequence[int], radius: float, distance: float, size: int, max_texels: float) -> int:
    """Index in `segments` (the levels' segment counts, finest first) of the coarsest level whose
    sagitta_texels is at most `max_texels`; 0 when `distance` <= 0 (inside the bounds)."""
    if distance <= 0.0:
        return 0
    level = 0
    for k in range(1, len(segments)):
        if sagitta_texels(radius, segments[k], distance, size) > max_texels:
            break
        level = k
    return level
