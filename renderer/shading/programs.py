"""Forward shading programs of draw items, shared by frames and probe captures.

Programs are compiled per variant (target, reflection mode, lighting, debug view, material
textures, light layout, probe count, shading rate) from renderer/shaders/mesh_transform.vert,
probe_capture.geom (the `gs` targets) and mesh_forward.frag, and cached. Texture units are fixed
(gl/constants.py TextureUnit): material textures, the sky cube, the shadow map, probes, point
shadows, the BRDF table.
"""

from __future__ import annotations

from collections import OrderedDict

import moderngl
import numpy as np

from ..gl.constants import (
    MAX_DRAW_PROBES,
    MAX_LIGHTS,
    MAX_POINT_SHADOWS,
    SH_COEFFICIENTS,
    TEXTURE_SLOTS,
    CaptureTarget,
    DebugView,
    LightingMode,
    ReflectionMode,
    TextureChannel,
    TextureUnit,
    TextureWrap,
)
from ..gl.shaders import load_program
from ..gl.uniforms import gl_matrix, set_sampler_units, set_uniform, set_uniform_array
from ..options import PROBE_MODES
from ..scene.types import IDENTITY_ST, DrawItem, Material
from .environment import DummyTextures, Environment, ProbeBinding
from .lights import LightLayout, PackedLights
from .targets import capture_extensions

MAX_PROGRAMS = 128  # forward program variants kept per engine (ForwardPrograms.trim)
CLEARCOAT_VARIANT = 1 << len(TEXTURE_SLOTS)  # material_variant's bit above the texture slots
SAMPLER_NAMES = ("u_texDiffuse", "u_texEmissive", "u_texMetallic", "u_texRoughness", "u_texOpacity", "u_texNormal",
                 "u_texOcclusion", "u_texClearcoat", "u_texClearcoatRoughness", "u_texSpecularColor")  # TEXTURE_SLOTS


class ForwardPrograms:
    """Lazily compiled forward-shading programs, one per variant. Variants multiply with the scenes
    seen (light layouts, texture sets, probe counts), so the least recently used beyond
    MAX_PROGRAMS are released by trim(), which the engine calls between frames, never while a
    pass holds programs."""

    def __init__(self, ctx: moderngl.Context):
        self.ctx = ctx
        self._programs: OrderedDict[tuple, moderngl.Program] = OrderedDict()

    def get(self, target: CaptureTarget, reflections: str, lighting: str, debug: str | None = None,
            material: int = 0, lights: LightLayout | None = None, probes: int = 0,
            vertex_shading: bool = False) -> moderngl.Program:
        """debug "weights" or "coverage" replaces the shaded colour with that view (frames only);
        `material` the material variant compiled in (material_variant: texture slots, clearcoat),
        `lights` the light layout (pack_lights; None: no lights), `probes` the number of probes
        shading a draw (probe_variant) and `vertex_shading` shades per vertex (captures only,
        culling/shading_rate.py)."""
        lights = lights or LightLayout()
        probes = probe_variant(reflections, probes)
        key = (target, reflections, lighting, debug, material, lights, probes, vertex_shading)
        if key not in self._programs:
            defines = {
                "CAPTURE_TARGET": target,
                "REFLECTION_MODE": ReflectionMode.of(reflections),
                "LIGHTING_MODE": LightingMode.of(lighting),
                "DEBUG_VIEW": DebugView.of(debug),
                "MATERIAL_TEXTURES": material & ((1 << len(TEXTURE_SLOTS)) - 1),
                "CLEARCOAT": bool(material & CLEARCOAT_VARIANT),
                "PROBE_COUNT": probes,
                "SHADE_PER_VERTEX": vertex_shading,
                **lights.defines(),
            }
            self._programs[key] = load_program(
                self.ctx, "mesh_transform.vert", "mesh_forward.frag",
                geometry="probe_capture.geom" if target == CaptureTarget.GS else None,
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
        for slot, name in enumerate(SAMPLER_NAMES):
            set_uniform(program, name, TextureUnit.MATERIAL + slot)
        set_uniform(program, "u_skyCube", TextureUnit.SKY)
        set_uniform(program, "u_shadowMap", TextureUnit.SHADOW)
        set_uniform(program, "u_brdfLut", TextureUnit.BRDF_LUT)
        set_uniform_array(program, "u_probeCube", [TextureUnit.PROBE + k for k in range(MAX_DRAW_PROBES)], MAX_DRAW_PROBES, 0)
        set_sampler_units(program, "u_pointShadow", [TextureUnit.POINT_SHADOW + k for k in range(MAX_POINT_SHADOWS)])

    def release(self) -> None:
        for program in self._programs.values():
            program.release()
        self._programs.clear()


class DepthPrograms:
    """The depth-only programs of the shadow passes, per program target: one that writes every
    texel, and for cutouts (opacityThreshold > 0) one that discards the texels the cutout's colour
    pass discards, with its opacity texture compiled in or not (shadow_depth.frag)."""

    def __init__(self, ctx: moderngl.Context):
        self.ctx = ctx
        self._programs: dict[tuple[CaptureTarget, int | None], moderngl.Program] = {}

    @staticmethod
    def variant(material: Material, textures) -> int | None:
        """None for a surface that covers all it is drawn on, else the cutout's texture set."""
        if material.opacity_threshold <= 0.0:
            return None
        return material_variant(material, textures) & (1 << TEXTURE_SLOTS.index("opacity"))

    def get(self, target: CaptureTarget, variant: int | None) -> moderngl.Program:
        key = (target, variant)
        if key not in self._programs:
            defines = {"CAPTURE_TARGET": target, "CUTOUT": variant is not None, "MATERIAL_TEXTURES": variant or 0}
            self._programs[key] = load_program(
                self.ctx, "mesh_transform.vert", "shadow_depth.frag",
                geometry="probe_capture.geom" if target == CaptureTarget.GS else None,
                defines=defines, extensions=capture_extensions(target))
            set_uniform(self._programs[key], SAMPLER_NAMES[TEXTURE_SLOTS.index("opacity")],
                        TextureUnit.MATERIAL + TEXTURE_SLOTS.index("opacity"))
        return self._programs[key]

    def bind(self, target: CaptureTarget, item: DrawItem, has_vertex_colors: bool, textures,
             dummy: DummyTextures) -> moderngl.Program:
        """The item's depth program for `target`, with, for a cutout, its material (its matrices
        are its instance row)."""
        variant = self.variant(item.material, textures)
        program = self.get(target, variant)
        if variant is not None:
            bind_material(program, item.material, textures, dummy)
            bind_vertex_input(program, item, has_vertex_colors)
        return program

    def release(self) -> None:
        for program in self._programs.values():
            program.release()
        self._programs.clear()


class ForwardPass:
    """The forward programs of one pass (target, reflection mode, lighting, debug view): one
    variant per set of bound material textures (and, in geometry-shader captures, per GS target),
    each given the pass's environment and uniforms (set) when first used."""

    def __init__(self, programs: ForwardPrograms, env: Environment, target: CaptureTarget, reflections: str, lighting: str,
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
            set_uniform(program, name, value)

    def program(self, material: int, target: CaptureTarget | None = None, probes: int = 0,
                vertex_shading: bool = False) -> moderngl.Program:
        key = (self._target if target is None else target, material, probe_variant(self._mode[0], probes), vertex_shading)
        if key not in self._variants:
            program = self._programs.get(key[0], *self._mode, material=key[1], lights=self._lights.layout, probes=key[2],
                                         vertex_shading=vertex_shading)
            bind_environment(program, self._env, self._lights)
            for name, value in self._uniforms.items():
                set_uniform(program, name, value)
            self._variants[key] = program
        return self._variants[key]

    def bind(self, item: DrawItem, has_vertex_colors: bool, textures, dummy: DummyTextures,
             probes: list[ProbeBinding], target: CaptureTarget | None = None, vertex_shading: bool = False,
             shadow_inset: float = 0.0) -> moderngl.Program:
        """The item's program, with its material and probes set; `shadow_inset`: world
        units its geometry may lie inside what cast the shadows (scene_lights.glsl)."""
        program = self.program(material_variant(item.material, textures), target, len(probes), vertex_shading)
        bind_item(program, item, has_vertex_colors, textures, dummy, probes)
        set_uniform(program, "u_shadowInset", float(shadow_inset))
        return program


def probe_variant(reflections: str, probes: int) -> int:
    """The probe count compiled into a program: the draw's (at most MAX_DRAW_PROBES) in the probe
    reflection modes, 0 in the others, which read no probe."""
    return min(probes, MAX_DRAW_PROBES) if reflections in PROBE_MODES else 0


def material_variant(material: Material, textures) -> int:
    """The program variant of a material: bit k set when texture slot k (TEXTURE_SLOTS) is bound
    and its image could be read; CLEARCOAT_VARIANT when it has a clearcoat layer (a constant above
    0, a texture or a primvar reader), so that surfaces without one compile no second lobe."""
    mask = sum(1 << slot for slot, name in enumerate(TEXTURE_SLOTS)
               if name in material.textures and textures(material.textures[name]) is not None)
    coated = (material.clearcoat > 0.0 or "clearcoat" in material.primvars
              or bool(mask & (1 << TEXTURE_SLOTS.index("clearcoat"))))
    return mask | (CLEARCOAT_VARIANT if coated else 0)


def bind_environment(program: moderngl.Program, env: Environment, packed: PackedLights) -> None:
    """Lights (`packed` from env.packed_lights()), sky, shadow and eye: the uniforms that stay
    fixed for a whole pass."""
    lights = packed.lights
    set_uniform_array(program, "u_lightPos", [tuple(light.position) for light in lights], MAX_LIGHTS, (0.0, 0.0, 0.0))
    set_uniform_array(program, "u_lightDir", [tuple(light.direction) for light in lights], MAX_LIGHTS, (0.0, -1.0, 0.0))
    set_uniform_array(program, "u_lightRadiance", [tuple(light.radiance) for light in lights], MAX_LIGHTS, (0.0, 0.0, 0.0))
    set_uniform_array(program, "u_lightSize", [(light.radius if light.type == "sphere" else light.width, light.height, 0.0) for light in lights],
               MAX_LIGHTS, (0.0, 0.0, 0.0))
    set_uniform_array(program, "u_lightResponse", [(light.diffuse, light.specular) for light in lights], MAX_LIGHTS, (1.0, 1.0))
    env.dummy.brdf_lut.use(TextureUnit.BRDF_LUT)
    env.sky_cube.use(TextureUnit.SKY)
    set_uniform(program, "u_skyLevels", float(env.sky_levels))
    set_uniform_array(program, "u_skySH", [tuple(c) for c in env.sky_sh], SH_COEFFICIENTS, (0.0, 0.0, 0.0))
    if packed.shadow_index is not None:
        assert env.shadow is not None  # packed_lights() gives a shadow index only with a shadow
        env.shadow.texture.use(TextureUnit.SHADOW)
        set_uniform(program, "u_shadowViewProj", gl_matrix(env.shadow.view_projection))
        set_uniform(program, "u_shadowTexelWorld", env.shadow.texel_world)
    else:
        env.dummy.shadow.use(TextureUnit.SHADOW)
    by_light = {s.light_index: s for s in env.point_shadows}
    point_shadows = [by_light[k] for k in packed.point_shadow_indices]
    for slot in range(MAX_POINT_SHADOWS):
        cube = point_shadows[slot].cube if slot < len(point_shadows) else env.dummy.shadow_cube
        cube.use(TextureUnit.POINT_SHADOW + slot)
    set_uniform_array(program, "u_pointShadowRange", [(s.near, s.far, s.texel_world) for s in point_shadows],
               MAX_POINT_SHADOWS, (0.05, 1.0, 0.0))
    set_uniform(program, "u_eye", tuple(float(v) for v in env.eye))


def bind_item(program: moderngl.Program, item: DrawItem, has_vertex_colors: bool, textures,
              dummy: DummyTextures, probes: list[ProbeBinding]) -> None:
    """Material and the probes that may shade this item (its matrices are its instance row)."""
    bind_material(program, item.material, textures, dummy)
    bind_vertex_input(program, item, has_vertex_colors)
    set_uniform(program, "u_reflectionAmount", -1.0 if item.reflection_amount is None else float(item.reflection_amount))
    set_uniform(program, "u_probeSpecular", item.reflective)
    bind_probes(program, probes, dummy)


def bind_vertex_input(program: moderngl.Program, item: DrawItem, has_vertex_colors: bool) -> None:
    """The slot the geometry's per-vertex primvar feeds (-1: none)."""
    vertex_input = item.material.vertex_input if has_vertex_colors else None
    set_uniform(program, "u_vertexInput", TEXTURE_SLOTS.index(vertex_input) if vertex_input in TEXTURE_SLOTS else -1)


def bind_material(program: moderngl.Program, material: Material, textures, dummy: DummyTextures) -> None:
    set_uniform(program, "u_diffuse", tuple(material.diffuse))
    set_uniform(program, "u_emissive", tuple(material.emissive))
    set_uniform(program, "u_metallic", float(material.metallic))
    set_uniform(program, "u_roughness", float(material.roughness))
    set_uniform(program, "u_opacity", float(material.opacity))
    set_uniform(program, "u_opacityThreshold", float(material.opacity_threshold))
    set_uniform(program, "u_ior", float(material.ior))
    set_uniform(program, "u_specularColor", tuple(material.specular_color))
    set_uniform(program, "u_useSpecularWorkflow", bool(material.use_specular_workflow))
    set_uniform(program, "u_occlusion", float(material.occlusion))
    set_uniform(program, "u_clearcoat", float(material.clearcoat))
    set_uniform(program, "u_clearcoatRoughness", float(material.clearcoat_roughness))
    if not material.textures:  # its variant reads no texture slot
        return
    scales, biases, channels, wraps, transforms = [], [], [], [], []
    for slot, name in enumerate(TEXTURE_SLOTS):
        ref = material.textures.get(name)
        texture = textures(ref) if ref is not None else None
        (texture or dummy.white).use(TextureUnit.MATERIAL + slot)
        scales.append(tuple(ref.scale) if ref else (1.0, 1.0, 1.0, 1.0))
        biases.append(tuple(ref.bias) if ref else (0.0, 0.0, 0.0, 0.0))
        channels.append(int(TextureChannel[ref.channel.upper()] if ref else TextureChannel.RGB))
        wraps.append((int(TextureWrap[ref.wrap_s.upper()]), int(TextureWrap[ref.wrap_t.upper()])) if ref else (0, 0))
        transforms.append(ref.st_transform if ref else IDENTITY_ST)
    set_uniform_array(program, "u_texScale", scales, len(TEXTURE_SLOTS), (1.0, 1.0, 1.0, 1.0))
    set_uniform_array(program, "u_texBias", biases, len(TEXTURE_SLOTS), (0.0, 0.0, 0.0, 0.0))
    set_uniform_array(program, "u_texChannel", channels, len(TEXTURE_SLOTS), 0)
    set_uniform_array(program, "u_texWrap", wraps, len(TEXTURE_SLOTS), (0, 0))
    set_uniform_array(program, "u_texTransformS", [rows[0] for rows in transforms], len(TEXTURE_SLOTS), IDENTITY_ST[0])
    set_uniform_array(program, "u_texTransformT", [rows[1] for rows in transforms], len(TEXTURE_SLOTS), IDENTITY_ST[1])


def bind_probes(program: moderngl.Program, probes: list[ProbeBinding], dummy: DummyTextures) -> None:
    probes = probes[:MAX_DRAW_PROBES]
    if not probes:  # its variant (PROBE_COUNT 0) reads no probe uniform
        return
    zero3, eye4 = (0.0, 0.0, 0.0), tuple(np.eye(4, dtype=np.float32).ravel())
    for k in range(MAX_DRAW_PROBES):
        (probes[k].cube if k < len(probes) else dummy.empty_cube).use(TextureUnit.PROBE + k)
    set_uniform_array(program, "u_probeLevels", [float(p.levels) for p in probes], MAX_DRAW_PROBES, 1.0)
    set_uniform_array(program, "u_probeWorldToLocal", [gl_matrix(p.world_to_local) for p in probes], MAX_DRAW_PROBES, eye4)
    set_uniform_array(program, "u_probeLocalToWorld", [gl_matrix(p.local_to_world) for p in probes], MAX_DRAW_PROBES, eye4)
    set_uniform_array(program, "u_probePosition", [tuple(p.position) for p in probes], MAX_DRAW_PROBES, zero3)
    set_uniform_array(program, "u_probeHasBox", [int(p.box is not None) for p in probes], MAX_DRAW_PROBES, 0)
    set_uniform_array(program, "u_probeBoxMin", [tuple(p.box[0]) if p.box else zero3 for p in probes], MAX_DRAW_PROBES, zero3)
    set_uniform_array(program, "u_probeBoxMax", [tuple(p.box[1]) if p.box else zero3 for p in probes], MAX_DRAW_PROBES, zero3)
    set_uniform_array(program, "u_probeHasInfluence", [int(p.influence is not None) for p in probes], MAX_DRAW_PROBES, 0)
    set_uniform_array(program, "u_probeInfluenceMin", [tuple(p.influence[0]) if p.influence else zero3 for p in probes], MAX_DRAW_PROBES, zero3)
    set_uniform_array(program, "u_probeInfluenceMax", [tuple(p.influence[1]) if p.influence else zero3 for p in probes], MAX_DRAW_PROBES, zero3)
    set_uniform_array(program, "u_probeBlend", [float(p.blend) for p in probes], MAX_DRAW_PROBES, 0.0)
    set_uniform_array(program, "u_probePriority", [int(p.priority) for p in probes], MAX_DRAW_PROBES, 0)
    set_uniform_array(program, "u_probeDebugColor", [p.debug_color for p in probes], MAX_DRAW_PROBES, (1.0, 1.0, 1.0))
    sh = [tuple(c) for p in probes for c in p.sh]
    set_uniform_array(program, "u_probeSH", sh, MAX_DRAW_PROBES * SH_COEFFICIENTS, zero3)
