"""What a shading pass binds besides its draws: lights, sky, shadows and eye (Environment), the
probes of a draw (ProbeBinding), and stand-in textures for unused samplers (DummyTextures)."""

from __future__ import annotations

import colorsys
import zlib
from dataclasses import dataclass, field

import moderngl
import numpy as np

from ..scene.types import Light
from .brdf_lut import environment_brdf_texture
from .lights import PackedLights, pack_lights


@dataclass
class ShadowInfo:
    """The distant light's shadow map: which light, its texture and matrix."""

    light_index: int
    texture: moderngl.Texture
    view_projection: np.ndarray
    texel_world: float  # one shadow texel in world units
    generation: int = 0  # the map drawn (passes/shadow.py): another when the texture holds another


@dataclass
class ProbeBinding:
    """What one probe contributes to a draw: its cube and placement (from ProbeGpu)."""

    cube: moderngl.TextureCube
    levels: int
    world_to_local: np.ndarray
    local_to_world: np.ndarray
    position: np.ndarray
    box: tuple[np.ndarray, np.ndarray] | None
    influence: tuple[np.ndarray, np.ndarray] | None
    blend: float
    priority: int
    sh: np.ndarray  # (9, 3)
    debug_color: tuple[float, float, float] = (1.0, 1.0, 1.0)


def debug_color(path: str) -> tuple[float, float, float]:
    """A saturated colour that stays the same for a probe path in every frame (hue from CRC32)."""
    hue = (zlib.crc32(path.encode()) % 360) / 360.0
    return colorsys.hsv_to_rgb(hue, 0.85, 1.0)


@dataclass
class Environment:
    """Per-frame shading inputs shared by all draws of a pass."""

    lights: list[Light]
    sky_cube: moderngl.TextureCube
    sky_levels: int
    sky_sh: np.ndarray  # (9, 3)
    shadow: ShadowInfo | None
    eye: np.ndarray
    point_shadows: list = field(default_factory=list)  # point_shadow.PointShadow per shadowed SphereLight
    dummy: DummyTextures = field(kw_only=True)

    def packed_lights(self) -> PackedLights:
        return pack_lights(self.lights, self.shadow.light_index if self.shadow is not None else None,
                           [s.light_index for s in self.point_shadows])


class DummyTextures:
    """Textures every pass binds: the environment BRDF table, and valid stand-ins for unused
    samplers (a sampler must never read an incompatible unit)."""

    def __init__(self, ctx: moderngl.Context):
        self.brdf_lut = environment_brdf_texture(ctx)
        self.white = ctx.texture((1, 1), 4, np.ones(4, np.float16).tobytes(), dtype="f2")
        self.empty_cube = ctx.texture_cube((1, 1), 4, np.zeros(24, np.float16).tobytes(), dtype="f2")
        self.shadow = ctx.depth_texture((1, 1), np.ones(1, np.float32).tobytes())
        self.shadow.compare_func = "<="
        self.shadow_cube = ctx.depth_texture_cube((1, 1), np.ones(6, np.float32).tobytes())
        self.shadow_cube.compare_func = "<="

    def release(self) -> None:
        for texture in (self.brdf_lut, self.white, self.empty_cube, self.shadow, self.shadow_cube):
            texture.release()
