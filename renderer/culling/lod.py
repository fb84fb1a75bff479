"""Level of detail of round implicit gprims (Sphere, Cylinder, Cone, Capsule) in frames, captures
and shadow maps.

scene/shapes.py tessellates them with N segments around their axis, and at the same angular step
2 pi / N along a sphere's or a capsule's arcs: N = 128 (a mirror sphere's outline smooth at 1080p
from any distance), and coarser levels of 64, 32 and 16 segments. A chord spanning 2 pi / N of a
circle of radius r lies within its sagitta r (1 - cos(pi / N)) of the surface; where a world unit
spans t texels (or pixels) that is
    e = r (1 - cos(pi / N)) t   texels,
with t = (S / 2) / d at distance d from the centre of a capture face of S texels (S / 2 texels per
unit of tangent), t = 1 / texel size in an orthographic shadow map, and in a frame the most pixels
a unit spans on the gprim's bounding sphere (camera.pixels_per_unit). A gprim is drawn at the
coarsest level with e <= MAX_SAGITTA_TEXELS, where r is its world radius of revolution (object
radius times the largest axis scale) and, in a capture, d the distance to the nearest point of its
world bounding sphere: the finest level from inside that sphere, or where it reaches a frame's eye
plane. A texel towards a capture face's corner subtends up to 3 times less along the radial
direction, so there e stays under 3 MAX_SAGITTA_TEXELS. Vertex normals are the shape's own at
every level, so a coarser level moves the outline by at most e and the shading hardly at all.

A coarser level's triangles lie inside the finest level's surface, by at most
inset = r sin^2(pi / N) (a quad's centre, r cos^2(pi / N) from the sphere's centre). A frame or a
capture draws a coarser level with its shadow lookups started that much further out along the
normal, or it would shadow itself in a shadow map of a finer level; a shadow map of a coarser
level only moves its casters inside, which needs nothing. Frames stop at FRAME_MIN_SEGMENTS: at 16
segments (inset 0.04 r) a small sphere's lit side near its terminator came out up to 25 % brighter
than at full detail, the inset lifting it out of the shadow map's own grazing self-shadow.

The rule depends on the draws, the capture position and the face size only, so every capture
strategy draws the same levels.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

MAX_SAGITTA_TEXELS = 0.25  # at a capture face's centre; anywhere in a shadow map or a frame
FRAME_MIN_SEGMENTS = 64  # frames: coarser levels put the shadow lookups' inset on view (see above)


def sagitta_texels(radius: float, segments: int, texels_per_unit: float) -> float:
    """e: texels between a chord of a `segments`-gon of `radius` and its circle."""
    return radius * (1.0 - math.cos(math.pi / segments)) * texels_per_unit


def level_inset(radius: float, segments: int) -> float:
    """How far inside a round surface of `radius` its tessellation with `segments` may lie."""
    return radius * math.sin(math.pi / segments) ** 2


def detail_level(segments: Sequence[int], radius: float, texels_per_unit: float, max_texels: float) -> int:
    """Index in `segments` (the levels' segment counts, finest first) of the coarsest level whose
    sagitta_texels is at most `max_texels`."""
    level = 0
    for k in range(1, len(segments)):
        if sagitta_texels(radius, segments[k], texels_per_unit) > max_texels:
            break
        level = k
    return level


def pick_level(geometry, scale: float, texels_per_unit: float, max_texels: float, min_segments: int = 0):
    """(level, inset): the level of `geometry` (a GpuGeometry: itself and its .coarser, with
    .segments and .revolution_radius), of at least `min_segments`, to draw under `scale` (largest
    axis scale) where a world unit spans `texels_per_unit` texels, and how far (world units) it
    may lie inside the finest."""
    if not geometry.coarser or not math.isfinite(texels_per_unit):
        return geometry, 0.0
    levels = [geometry] + [g for g in geometry.coarser if g.segments >= min_segments]
    radius = geometry.revolution_radius * scale
    level = levels[detail_level([g.segments for g in levels], radius, texels_per_unit, max_texels)]
    return level, (0.0 if level is geometry else level_inset(radius, level.segments))
