"""The draw list of a frame or a capture: its items in draw order, at their level of detail, and
the GL state each one is drawn with."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import moderngl
import numpy as np

from ..culling.bounds import largest_axis_scales, world_spheres
from ..culling.lod import pick_level
from ..scene.types import DrawItem
from .environment import ProbeBinding

if TYPE_CHECKING:
    from ..gpu_scene import GpuGeometry


@dataclass
class CaptureDraw:
    """One object to capture: the item, its GPU geometry and the probes that shade it."""

    item: DrawItem
    geometry: GpuGeometry
    probes: list[ProbeBinding]
    shadow_inset: float = 0.0  # world units a coarser level lies inside the finest (culling/lod.py)


def draw_models(draws: list[CaptureDraw]) -> np.ndarray:
    """(D, 4, 4) float64 object-to-world matrices."""
    return np.array([np.asarray(d.item.world, np.float64) for d in draws]).reshape(-1, 4, 4)


def set_draw_state(ctx: moderngl.Context, item: DrawItem) -> None:
    """Back-face culling unless doubleSided (a mirroring transform, det < 0, turns the front face
    clockwise); premultiplied blending for opacity < 1."""
    if item.double_sided:
        ctx.disable(moderngl.CULL_FACE)
    else:
        ctx.enable(moderngl.CULL_FACE)
        ctx.cull_face = "back"
    ctx.front_face = "cw" if item.mirrored else "ccw"
    if is_transparent(item):
        ctx.enable(moderngl.BLEND)
        # The stub types two factors; moderngl takes four (separate alpha factors) as well.
        ctx.blend_func = (moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA, moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA)  # type: ignore[assignment]
    else:
        ctx.disable(moderngl.BLEND)


def at_detail(draws: list[CaptureDraw], texels_per_unit: Callable, max_texels: float,
              min_segments: int = 0) -> list[CaptureDraw]:
    """`draws` with each round implicit gprim's geometry at the level detail.py picks, where
    texels_per_unit(centres (K, 3), radii (K,)) gives how many texels a world unit spans on each
    world bounding sphere (inf: the finest level), for sagittas of at most `max_texels` and levels
    of at least `min_segments`."""
    rounds = [k for k, d in enumerate(draws) if d.geometry.coarser]
    if not rounds:
        return draws
    geometries = [draws[k].geometry for k in rounds]
    models = draw_models([draws[k] for k in rounds])
    centres, world_radii = world_spheres(models, np.array([g.centre for g in geometries], np.float64),
                                         np.array([g.radius for g in geometries], np.float64))
    scales = largest_axis_scales(models)
    detailed = list(draws)
    for k, geometry, scale, texels in zip(rounds, geometries, scales, texels_per_unit(centres, world_radii)):
        level, inset = pick_level(geometry, scale, float(texels), max_texels, min_segments)
        if level is not geometry:
            detailed[k] = CaptureDraw(draws[k].item, level, draws[k].probes, inset)
    return detailed


def draw_order(draws: list[CaptureDraw], eye) -> list[CaptureDraw]:
    """Opaque objects near to far from `eye` (the early depth test then skips shading hidden
    fragments), then transparent ones far to near, by the nearest point of each world bounding
    sphere. Deterministic, so every capture strategy draws one order."""
    if not draws:
        return []
    models = draw_models(draws)
    centres, radii = world_spheres(models, np.array([d.geometry.centre for d in draws], np.float64),
                                   np.array([d.geometry.radius for d in draws], np.float64))
    distance = np.linalg.norm(centres - np.asarray(eye, np.float64), axis=1) - radii
    transparent = [is_transparent(d.item) for d in draws]
    opaque = sorted((k for k in range(len(draws)) if not transparent[k]), key=lambda k: (distance[k], k))
    blended = sorted((k for k in range(len(draws)) if transparent[k]), key=lambda k: (-distance[k], k))
    return [draws[k] for k in opaque + blended]


def is_transparent(item: DrawItem) -> bool:
    """Blended (premultiplied) rather than opaque: opacity below 1, an opacity texture or per-vertex
    opacity, unless opacityThreshold makes it a cutout (coverage 0 or 1, drawn opaque)."""
    material = item.material
    if material.opacity_threshold > 0.0:
        return False
    return material.opacity < 1.0 or "opacity" in material.textures or material.vertex_input == "opacity"
