"""Forward shading of draw items, shared by frames and probe captures.

Programs are compiled per (target, reflection mode, lighting) from renderer/shaders/mesh_transform.vert,
probe_capture.geom (the `gs` target) and mesh_forward.frag, and cached.
Texture units are fixed: 0-4 material textures, 5 the sky cube, 6 the shadow map, 7-10 probes.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field

import moderngl
import numpy as np

from ..gl.context import set_sampler_units
from ..gl.shaders import load_program
from .brdf_lut import environment_brdf_texture
from ..scene.types import DrawItem, Light, Material
from ..options import PROBE_MODES, REFLECTION_MODES

TARGET_FRAME = 0  # also six-pass capture: u_viewProj
TARGET_GS = 1
TARGET_INSTANCED = 2
TARGET_GS_ONE_FACE = 3  # the geometry shader for runs that reach a single face
GS_TARGETS = (TARGET_GS, TARGET_GS_ONE_FACE)
LAYER_EXTENSION = ("GL_ARB_shader_viewport_layer_array",)  # gl_Layer in a vertex shader
DRAW_PARAMETERS_EXTENSION = ("GL_ARB_shader_draw_parameters",)  # gl_BaseInstanceARB: a capture run's face mask


def capture_extensions(target: int) -> tuple[str, ...]:
    """The GLSL extensions a mesh program for `target` needs."""
    return {TARGET_GS: DRAW_PARAMETERS_EXTENSION, TARGET_GS_ONE_FACE: DRAW_PARAMETERS_EXTENSION,
            TARGET_INSTANCED: DRAW_PARAMETERS_EXTENSION + LAYER_EXTENSION}.get(target, ())


MAX_LIGHTS = 16
MAX_PROGRAMS = 128  # forward program variants kept per engine (ForwardPrograms.trim)
MAX_DRAW_PROBES = 4
TEXTURE_SLOTS = ("diffuseColor", "emissiveColor", "metallic", "roughness", "opacity")
SAMPLER_NAMES = ("u_texDiffuse", "u_texEmissive", "u_texMetallic", "u_texRoughness", "u_texOpacity")
CHANNELS = {"rgb": 0, "r": 1, "g": 2, "b": 3, "a": 4}
UNIT_SKY, UNIT_SHADOW, UNIT_PROBE0, UNIT_POINT_SHADOW0, UNIT_BRDF_LUT = 5, 6, 7, 11, 15
MAX_POINT_SHADOWS = 4
SHADER_DEBUG_VIEWS = {"weights": 1, "coverage": 2}  # "boxes" draws lines over the normal frame


@dataclass
class ShadowInfo:
    """The distant light's shadow map: which light, its texture and matrix."""

    light_index: int
    texture: moderngl.Texture
    view_projection: np.ndarray
    texel_world: float  # one shadow texel in world units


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
    import colorsys
    import zlib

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
    dummy: "DummyTextures" = field(default=None)

    def packed_lights(self) -> "PackedLights":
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


class ForwardPrograms:
    """Lazily compiled forward-shading programs, one per variant. Variants multiply with the scenes
    seen (light layouts, texture sets, probe counts), so the least recently used beyond
    MAX_PROGRAMS are released by trim(), which the engine calls between frames, never while a
    pass holds programs."""

    def __init__(self, ctx: moderngl.Context):
        self.ctx = ctx
        self._programs: OrderedDict[tuple, moderngl.Program] = OrderedDict()

    def get(self, target: int, reflections: str, lighting: str, debug: str | None = None,
            textures: int = 0, lights: "LightLayout | None" = None, probes: int = 0,
            vertex_shading: bool = False) -> moderngl.Program:
        """debug "weights" or "coverage" replaces the shaded colour with that view (frames only);
        `textures` is the set of material texture slots compiled in (material_texture_mask),
        `lights` the light layout (pack_lights; None: no lights), `probes` the number of probes
        shading a draw (probe_variant) and `vertex_shading` shades per vertex (captures only,
        cubemap/shading_rate.py)."""
        lights = lights or LightLayout()
        probes = probe_variant(reflections, probes)
        key = (target, reflections, lighting, debug, textures, lights, probes, vertex_shading)
        if key not in self._programs:
            defines = {
                "CAPTURE_TARGET": target,
                "REFLECTION_MODE": REFLECTION_MODES.index(reflections),
                "LIGHTING_PROBES": lighting == "lights+probes",
                "DEBUG_VIEW": SHADER_DEBUG_VIEWS.get(debug, 0),
                "MATERIAL_TEXTURES": textures,
                "PROBE_COUNT": probes,
                "SHADE_PER_VERTEX": vertex_shading,
                **lights.defines(),
            }
            self._programs[key] = load_program(
                self.ctx, "mesh_transform.vert", "mesh_forward.frag",
                geometry="probe_capture.geom" if target in GS_TARGETS else None,
                defines=defines, extensions=capture_extensions(target))
            self._init_samplers(self._programs[key])
        self._programs.move_to_end(key)
        return self._programs[key]

    def trim(self, keep: int | None = None) -> None:
        """Release the least recently used programs beyond `keep` (default MAX_PROGRAMS)."""
        keep = MAX_PROGRAMS if keep is None else keep
        while len(self._programs) > keep:
            self._programs.popitem(last=False)[1].release()

    def __len__(self) -> int:
        return len(self._programs)

    def live(self) -> list[moderngl.Program]:
        return list(self._programs.values())

    @staticmethod
    def _init_samplers(program: moderngl.Program) -> None:
        for unit, name in enumerate(SAMPLER_NAMES):
            _set(program, name, unit)
        _set(program, "u_skyCube", UNIT_SKY)
        _set(program, "u_shadowMap", UNIT_SHADOW)
        _set(program, "u_brdfLut", UNIT_BRDF_LUT)
        _set_array(program, "u_probeCube", [UNIT_PROBE0 + k for k in range(MAX_DRAW_PROBES)], MAX_DRAW_PROBES, 0)
        set_sampler_units(program, "u_pointShadow", [UNIT_POINT_SHADOW0 + k for k in range(MAX_POINT_SHADOWS)])

    def release(self) -> None:
        for program in self._programs.values():
            program.release()
        self._programs.clear()


class ForwardPass:
    """The forward programs of one pass (target, reflection mode, lighting, debug view): one
    variant per set of bound material textures (and, in geometry-shader captures, per GS target),
    each given the pass's environment and uniforms (set) when first used."""

    def __init__(self, programs: ForwardPrograms, env: Environment, target: int, reflections: str, lighting: str,
                 debug: str | None = None):
        self._programs = programs
        self._env = env
        self._lights = env.packed_lights()
        self._target = target
        self._mode = (reflections, lighting, debug)
        self._uniforms: dict[str, object] = {}
        self._variants: dict[tuple[int, int, int, bool], moderngl.Program] = {}

    def set(self, name: str, value) -> None:
        """A uniform for every variant of the pass (a view-projection, a face's matrices)."""
        self._uniforms[name] = value
        for program in self._variants.values():
            _set(program, name, value)

    def program(self, textures: int, target: int | None = None, probes: int = 0,
                vertex_shading: bool = False) -> moderngl.Program:
        key = (self._target if target is None else target, textures, probe_variant(self._mode[0], probes), vertex_shading)
        if key not in self._variants:
            program = self._programs.get(key[0], *self._mode, textures=key[1], lights=self._lights.layout, probes=key[2],
                                         vertex_shading=vertex_shading)
            bind_environment(program, self._env, self._lights)
            for name, value in self._uniforms.items():
                _set(program, name, value)
            self._variants[key] = program
        return self._variants[key]

    def bind(self, item: DrawItem, has_vertex_colors: bool, textures, dummy: "DummyTextures",
             probes: list[ProbeBinding], target: int | None = None, vertex_shading: bool = False,
             shadow_inset: float = 0.0) -> moderngl.Program:
        """The item's program, with its model matrix, material and probes set; `shadow_inset`: world
        units its geometry may lie inside what cast the shadows (scene_lights.glsl)."""
        program = self.program(material_texture_mask(item.material, textures), target, len(probes), vertex_shading)
        bind_item(program, item, has_vertex_colors, textures, dummy, probes)
        _set(program, "u_shadowInset", float(shadow_inset))
        return program


def probe_variant(reflections: str, probes: int) -> int:
    """The probe count compiled into a program: the draw's (at most MAX_DRAW_PROBES) in the probe
    reflection modes, 0 in the others, which read no probe."""
    return min(probes, MAX_DRAW_PROBES) if reflections in PROBE_MODES else 0


def material_texture_mask(material: Material, textures) -> int:
    """Bit k set when texture slot k (TEXTURE_SLOTS) is bound and its image could be read."""
    return sum(1 << slot for slot, name in enumerate(TEXTURE_SLOTS)
               if name in material.textures and textures(material.textures[name]) is not None)


def _write(program: moderngl.Program, name: str, uniform: moderngl.Uniform, value) -> None:
    """Write a uniform unless it already holds `value` (the last value written is kept per
    program in program.extra: many draws in a row share materials, lights and probes)."""
    if program.extra is None:
        program.extra = {}
    if program.extra.get(name) != value:
        uniform.value = value
        program.extra[name] = value


def _set(program: moderngl.Program, name: str, value) -> None:
    """Set a uniform if the compiled program still has it (unused uniforms are optimised away)."""
    uniform = program.get(name, None)  # a dict lookup; `name in program` walks every member
    if uniform is not None:
        _write(program, name, uniform, value)


def gl_matrix(matrix: np.ndarray) -> tuple:
    """A numpy matrix (column-vector convention) as GL's column-major uniform value."""
    return tuple(np.asarray(matrix, np.float32).T.ravel())


def _set_array(program: moderngl.Program, name: str, values: list, length: int, fill) -> None:
    """Set a uniform array padded to `length`; the driver may report a shorter array when the
    shader only reads its first elements, and then only those are set."""
    uniform = program.get(name, None)
    if uniform is not None:
        active = min(length, uniform.array_length)
        padded = list(values) + [fill] * (length - len(values))
        _write(program, name, uniform, padded[:active] if active > 1 else padded[0])


@dataclass
class PackedLights:
    """The first MAX_LIGHTS lights in the order scene_lights.glsl reads them: grouped distant,
    sphere, rect, with the shadowed distant light first and the shadowed sphere lights first in
    shadow-slot order; `layout` is what the shader compiles in."""

    lights: list[Light]
    shadow_index: int | None  # the shadowed distant light (lights[0]), an index into the unpacked list
    point_shadow_indices: list[int]  # the shadowed sphere lights, slot k = lights[layout.distant + k]
    layout: "LightLayout"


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


def bind_environment(program: moderngl.Program, env: Environment, packed: PackedLights) -> None:
    """Lights (`packed` from env.packed_lights()), sky, shadow and eye: the uniforms that stay
    fixed for a whole pass."""
    lights = packed.lights
    _set_array(program, "u_lightPos", [tuple(l.position) for l in lights], MAX_LIGHTS, (0.0, 0.0, 0.0))
    _set_array(program, "u_lightDir", [tuple(l.direction) for l in lights], MAX_LIGHTS, (0.0, -1.0, 0.0))
    _set_array(program, "u_lightRadiance", [tuple(l.radiance) for l in lights], MAX_LIGHTS, (0.0, 0.0, 0.0))
    _set_array(program, "u_lightSize", [(l.radius if l.type == "sphere" else l.width, l.height, 0.0) for l in lights],
               MAX_LIGHTS, (0.0, 0.0, 0.0))
    _set_array(program, "u_lightResponse", [(l.diffuse, l.specular) for l in lights], MAX_LIGHTS, (1.0, 1.0))
    env.dummy.brdf_lut.use(UNIT_BRDF_LUT)
    env.sky_cube.use(UNIT_SKY)
    _set(program, "u_skyLevels", float(env.sky_levels))
    _set_array(program, "u_skySH", [tuple(c) for c in env.sky_sh], 9, (0.0, 0.0, 0.0))
    if packed.shadow_index is not None:
        env.shadow.texture.use(UNIT_SHADOW)
        _set(program, "u_shadowViewProj", gl_matrix(env.shadow.view_projection))
        _set(program, "u_shadowTexelWorld", env.shadow.texel_world)
    else:
        env.dummy.shadow.use(UNIT_SHADOW)
    by_light = {s.light_index: s for s in env.point_shadows}
    point_shadows = [by_light[k] for k in packed.point_shadow_indices]
    for slot in range(MAX_POINT_SHADOWS):
        cube = point_shadows[slot].cube if slot < len(point_shadows) else env.dummy.shadow_cube
        cube.use(UNIT_POINT_SHADOW0 + slot)
    _set_array(program, "u_pointShadowRange", [(s.near, s.far, s.texel_world) for s in point_shadows],
               MAX_POINT_SHADOWS, (0.05, 1.0, 0.0))
    _set(program, "u_eye", tuple(float(v) for v in env.eye))


def bind_item(program: moderngl.Program, item: DrawItem, has_vertex_colors: bool, textures,
              dummy: DummyTextures, probes: list[ProbeBinding]) -> None:
    """Model matrix, material and the probes that may shade this item."""
    _set(program, "u_model", item.gl_world)
    _set(program, "u_normalMatrix", item.gl_normal_matrix)
    bind_material(program, item.material, textures, dummy)
    _set(program, "u_useVertexColor", bool(item.material.from_display_color and has_vertex_colors))
    _set(program, "u_reflectionAmount", -1.0 if item.reflection_amount is None else float(item.reflection_amount))
    _set(program, "u_probeSpecular", item.reflective)
    bind_probes(program, probes, dummy)


def bind_material(program: moderngl.Program, material: Material, textures, dummy: DummyTextures) -> None:
    _set(program, "u_diffuse", tuple(material.diffuse))
    _set(program, "u_emissive", tuple(material.emissive))
    _set(program, "u_metallic", float(material.metallic))
    _set(program, "u_roughness", float(material.roughness))
    _set(program, "u_opacity", float(material.opacity))
    _set(program, "u_ior", float(material.ior))
    _set(program, "u_specularColor", tuple(material.specular_color))
    _set(program, "u_useSpecularWorkflow", bool(material.use_specular_workflow))
    if not material.textures:  # its variant reads no texture slot
        return
    scales, biases, channels = [], [], []
    for slot, name in enumerate(TEXTURE_SLOTS):
        ref = material.textures.get(name)
        texture = textures(ref) if ref is not None else None
        (texture or dummy.white).use(slot)
        scales.append(tuple(ref.scale) if ref else (1.0, 1.0, 1.0, 1.0))
        biases.append(tuple(ref.bias) if ref else (0.0, 0.0, 0.0, 0.0))
        channels.append(CHANNELS.get(ref.channel, 0) if ref else 0)
    _set_array(program, "u_texScale", scales, 5, (1.0, 1.0, 1.0, 1.0))
    _set_array(program, "u_texBias", biases, 5, (0.0, 0.0, 0.0, 0.0))
    _set_array(program, "u_texChannel", channels, 5, 0)


def bind_probes(program: moderngl.Program, probes: list[ProbeBinding], dummy: DummyTextures) -> None:
    probes = probes[:MAX_DRAW_PROBES]
    if not probes:  # its variant (PROBE_COUNT 0) reads no probe uniform
        return
    zero3, eye4 = (0.0, 0.0, 0.0), tuple(np.eye(4, dtype=np.float32).ravel())
    for k in range(MAX_DRAW_PROBES):
        (probes[k].cube if k < len(probes) else dummy.empty_cube).use(UNIT_PROBE0 + k)
    _set_array(program, "u_probeLevels", [float(p.levels) for p in probes], MAX_DRAW_PROBES, 1.0)
    _set_array(program, "u_probeWorldToLocal", [gl_matrix(p.world_to_local) for p in probes], MAX_DRAW_PROBES, eye4)
    _set_array(program, "u_probeLocalToWorld", [gl_matrix(p.local_to_world) for p in probes], MAX_DRAW_PROBES, eye4)
    _set_array(program, "u_probePosition", [tuple(p.position) for p in probes], MAX_DRAW_PROBES, zero3)
    _set_array(program, "u_probeHasBox", [int(p.box is not None) for p in probes], MAX_DRAW_PROBES, 0)
    _set_array(program, "u_probeBoxMin", [tuple(p.box[0]) if p.box else zero3 for p in probes], MAX_DRAW_PROBES, zero3)
    _set_array(program, "u_probeBoxMax", [tuple(p.box[1]) if p.box else zero3 for p in probes], MAX_DRAW_PROBES, zero3)
    _set_array(program, "u_probeHasInfluence", [int(p.influence is not None) for p in probes], MAX_DRAW_PROBES, 0)
    _set_array(program, "u_probeInfluenceMin", [tuple(p.influence[0]) if p.influence else zero3 for p in probes], MAX_DRAW_PROBES, zero3)
    _set_array(program, "u_probeInfluenceMax", [tuple(p.influence[1]) if p.influence else zero3 for p in probes], MAX_DRAW_PROBES, zero3)
    _set_array(program, "u_probeBlend", [float(p.blend) for p in probes], MAX_DRAW_PROBES, 0.0)
    _set_array(program, "u_probePriority", [int(p.priority) for p in probes], MAX_DRAW_PROBES, 0)
    _set_array(program, "u_probeDebugColor", [p.debug_color for p in probes], MAX_DRAW_PROBES, (1.0, 1.0, 1.0))
    sh = [tuple(c) for p in probes for c in p.sh]
    _set_array(program, "u_probeSH", sh, MAX_DRAW_PROBES * 9, zero3)
