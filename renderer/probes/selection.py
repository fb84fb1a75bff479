"""Which probes shade which draw item (SPEC §3), which items a probe's capture hides, and which
probes need their GGX mip chain."""

from __future__ import annotations

import numpy as np

from ..gl.constants import MAX_DRAW_PROBES
from ..scene.types import DrawItem, ProbeDef


def hidden_from(probe: ProbeDef, item: DrawItem) -> bool:
    """The probe's owner (a gprim, or everything under an owner prim) is hidden from its capture."""
    owner = probe.owner
    return owner is not None and (item.path == owner or item.path.startswith(owner + "/") or item.path.startswith(owner + "["))


def shading_probes(item: DrawItem, definitions: list[ProbeDef]) -> list[ProbeDef]:
    """The probes that may shade `item`: its automatic probe alone, or the authored probes whose
    influence reaches its bounds, highest priority first (then nearest), at most MAX_DRAW_PROBES."""
    for d in definitions:
        if d.automatic and d.applies_to == item.path:
            return [d]
    candidates = []
    for d in definitions:
        if d.automatic:
            continue
        if d.bounded:
            lo, hi = d.influence_world_bounds
            if np.any(item.world_bounds_max < lo) or np.any(item.world_bounds_min > hi):
                continue
        distance = float(np.linalg.norm(item.world_center - d.position))
        candidates.append((-d.priority, distance, d.path, d))
    candidates.sort(key=lambda c: c[:3])
    return [d for *_, d in candidates[:MAX_DRAW_PROBES]]


def probes_needing_mips(items: list, definitions: list[ProbeDef]) -> dict[str, float]:
    """The probes whose GGX mip chain some surface reads (those shading a rough reflective item),
    each with the highest perceptual roughness its receivers read it at (read_roughness). A probe
    that shades only mirrors is read at level 0 and is not listed."""
    roughest: dict[str, float] = {}
    for item in items:
        roughness = read_roughness(item.material) if item.reflective else 0.0
        if roughness > 0.0:
            for d in shading_probes(item, definitions):
                roughest[d.path] = max(roughest.get(d.path, 0.0), roughness)
    return roughest


def is_rough(material) -> bool:
    """Reflections read above roughness 0 anywhere on the surface (read_roughness: the base's or a
    clear coat's, a constant, a texture or a primvar)."""
    return read_roughness(material) > 0.0


def read_roughness(material) -> float:
    """The highest perceptual roughness the surface reads reflections at: its base roughness and,
    with a clear coat, the coat's; 1 where a texture or a primvar feeds either (any value)."""
    varying = set(material.textures) | {material.vertex_input}
    if "roughness" in varying or "clearcoatRoughness" in varying:
        return 1.0
    coated = material.clearcoat > 0.0 or "clearcoat" in varying
    return min(1.0, max(material.roughness, material.clearcoat_roughness if coated else 0.0))
