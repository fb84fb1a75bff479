"""The lights of a pass packed for scene_lights.glsl: at most MAX_LIGHTS, grouped by type, the
shadowed ones first, and the layout (counts per type) a forward program compiles in."""

from __future__ import annotations

from dataclasses import dataclass

from ..gl.constants import MAX_LIGHTS, MAX_POINT_SHADOWS
from ..scene.types import Light


@dataclass
class PackedLights:
    """The first MAX_LIGHTS lights in the order scene_lights.glsl reads them: grouped distant,
    sphere, rect, with the shadowed distant light first and the shadowed sphere lights first in
    shadow-slot order; `layout` is what the shader compiles in."""

    lights: list[Light]
    shadow_index: int | None  # the shadowed distant light (lights[0]), an index into the unpacked list
    point_shadow_indices: list[int]  # the shadowed sphere lights, slot k = lights[layout.distant + k]
    layout: LightLayout


@dataclass(frozen=True)
class LightLayout:
    """Light counts per type and shadow counts, compiled into a forward program."""

    distant: int = 0
    sphere: int = 0
    rect: int = 0
    distant_shadows: int = 0  # 0 or 1
    point_shadows: int = 0

    def defines(self) -> dict[str, int]:
        return {"LIGHTS_DISTANT": self.distant, "LIGHTS_SPHERE": self.sphere, "LIGHTS_RECT": self.rect,
                "DISTANT_SHADOWS": self.distant_shadows, "POINT_SHADOWS": self.point_shadows}


def pack_lights(lights: list[Light], shadow_index: int | None, point_shadow_indices: list[int]) -> PackedLights:
    """Pack `lights` given which of them cast shadows (a distant light, sphere lights in slot order)."""
    indices = range(min(len(lights), MAX_LIGHTS))
    shadow_index = shadow_index if shadow_index in indices else None
    point_shadow_indices = [k for k in point_shadow_indices if k in indices][:MAX_POINT_SHADOWS]
    first = ([shadow_index] if shadow_index is not None else []) + point_shadow_indices

    def group(kind: str) -> list[int]:
        return [k for k in first if lights[k].type == kind] + [k for k in indices if lights[k].type == kind and k not in first]

    distant, sphere, rect = group("distant"), group("sphere"), group("rect")
    layout = LightLayout(len(distant), len(sphere), len(rect), int(shadow_index is not None), len(point_shadow_indices))
    return PackedLights([lights[k] for k in distant + sphere + rect], shadow_index, point_shadow_indices, layout)
