"""The constants and enums that GLSL and Python share, defined here once: the shader loader
(shaders.py) puts every one of them into every program as a `#define` (shader_defines), so the
GLSL files name them and never type their values (tests/test_shader_constants.py)."""

from __future__ import annotations

import re
from enum import IntEnum

from ..cubemap.faces import Face

MAX_LIGHTS = 16  # lights a forward program reads (scene_lights.glsl arrays)
MAX_POINT_SHADOWS = 4  # shadowed SphereLights (shadow cubes) per pass
MAX_DRAW_PROBES = 4  # probes shading one draw (reflection_probes.glsl arrays)
CUBE_FACES = len(Face)  # layered captures' face view-projections (u_faceViewProj)
SH_COEFFICIENTS = 9  # SH9: bands 0-2, per colour channel
INSTANCE_BINDING = 0  # shader storage binding of the mesh passes' instance rows (shading/instances.py)
VERTEX_FLOATS = 11  # floats of one interleaved vertex (gpu_scene.VERTEX_FORMAT): position, normal, uv, colour
SKIN_GROUP_SIZE = 64  # invocations of one work group of the skinning compute shaders (local_size_x)
SKIN_POINTS_WIDTH = 2048  # texels a row of the skinned-points image: point p at (p % width, p / width)
SKIN_POINTS_IMAGE = 0  # the image unit skin_points.comp writes the skinned points to
# units MATERIAL + k, in order; GLSL SLOT_*
TEXTURE_SLOTS = ("diffuseColor", "emissiveColor", "metallic", "roughness", "opacity", "normal", "occlusion", "clearcoat",
                 "clearcoatRoughness", "specularColor")


class CaptureTarget(IntEnum):
    """What a mesh program draws into (CAPTURE_TARGET): a frame or one face of a six-pass capture
    (u_viewProj), a geometry-shader capture (the GS picks gl_Layer), or an instanced capture
    (instance k writes the k-th face of the run's mask; the `gs` strategy's runs that reach a
    single face too)."""

    FRAME = 0
    GS = 1
    INSTANCED = 2


class ReflectionMode(IntEnum):
    """The reflection modes of options.REFLECTION_MODES, as compiled in (REFLECTION_MODE); ordered: PROBES and above read probes."""

    NONE = 0
    SKY = 1
    PROBES = 2
    PARALLAX = 3

    @classmethod
    def of(cls, name: str) -> ReflectionMode:
        return cls[name.upper()]


class LightingMode(IntEnum):
    """The lighting modes of options.LIGHTING_MODES, as compiled in (LIGHTING_MODE)."""

    LIGHTS = 0
    LIGHTS_PROBES = 1  # "lights+probes": diffuse from the probes' SH9 as well

    @classmethod
    def of(cls, name: str) -> LightingMode:
        return cls[name.upper().replace("+", "_")]


class DebugView(IntEnum):
    """The debug views the forward shader draws (DEBUG_VIEW); options' "boxes" draws lines instead."""

    NONE = 0
    WEIGHTS = 1  # each probe's weight in its colour, the sky's share in grey
    COVERAGE = 2  # the weighted coverage the reflection sees

    @classmethod
    def of(cls, name: str | None) -> DebugView:
        return cls[name.upper()] if name is not None and name.upper() in cls.__members__ else cls.NONE


class TextureChannel(IntEnum):
    """Which output of a UsdUVTexture a material input reads (scene/materials.py TEXTURE_CHANNELS)."""

    RGB = 0
    R = 1
    G = 2
    B = 3
    A = 4


class TextureWrap(IntEnum):
    """A UsdUVTexture wrap mode (scene/materials.py WRAP_MODES), applied to st in the shader."""

    REPEAT = 0
    CLAMP = 1
    MIRROR = 2
    BLACK = 3


class TextureUnit(IntEnum):
    """Fixed texture units: MATERIAL + slot (TEXTURE_SLOTS), PROBE + k, POINT_SHADOW + k, and the
    skinning compute shaders' SKIN_JOINTS and SKIN_POINTS."""

    MATERIAL = 0
    SKY = MATERIAL + len(TEXTURE_SLOTS)
    SHADOW = SKY + 1
    PROBE = SHADOW + 1
    POINT_SHADOW = PROBE + MAX_DRAW_PROBES
    BRDF_LUT = POINT_SHADOW + MAX_POINT_SHADOWS
    SKIN_JOINTS = BRDF_LUT + 1  # the skinning compute shaders' joint texture (gpu_skinning.py)
    SKIN_POINTS = SKIN_JOINTS + 1  # the skinned points skin_vertices.comp reads


class SkinBuffer(IntEnum):
    """Shader storage bindings of the skinning compute shaders (gpu_skinning.py, skin_*.comp)."""

    REST_POINTS = 1  # vec4[P]: rest points
    INFLUENCES = 2  # vec2[P · K]: joint index (as a float), weight
    SHAPE_STARTS = 3  # int[P + 1]: each point's first blend-shape offset
    SHAPE_OFFSETS = 4  # vec4[E]: offset, blend shape index (as a float)
    SHAPE_WEIGHTS = 6  # float[B] each frame
    VERTEX_POINTS = 8  # int[V]: the point of each vertex
    POINT_TRIANGLES = 9  # int[3 T]: triangles as point indices
    ADJACENCY_STARTS = 10  # int[P + 1]: each point's first triangle in ADJACENT
    ADJACENT = 11  # int[Σ]: the triangles around each point
    REST_NORMALS = 12  # vec4[V]: authored rest normals
    VERTICES = 13  # float[V · VERTEX_FLOATS]: the vertex buffer every pass draws
    REST_TANGENTS = 14  # vec4[V]: rest tangents (normal-mapped draws only)
    TANGENTS = 15  # vec4[V]: the tangent buffer normal-mapped draws read


# every enum's members are GLSL names (the options' strings, spelled as identifiers)
GLSL_ENUMS = {"CAPTURE_TARGET": CaptureTarget, "REFLECTION": ReflectionMode, "LIGHTING": LightingMode,
              "DEBUG_VIEW": DebugView, "CHANNEL": TextureChannel,
              "WRAP": TextureWrap, "UNIT": TextureUnit, "SKIN": SkinBuffer}


def shader_defines() -> dict[str, int]:
    """Every shared constant as a GLSL define: MAX_LIGHTS 16, CAPTURE_TARGET_GS 1, UNIT_SKY 5, …"""
    defines = {"MAX_LIGHTS": MAX_LIGHTS, "MAX_POINT_SHADOWS": MAX_POINT_SHADOWS, "MAX_DRAW_PROBES": MAX_DRAW_PROBES,
               "CUBE_FACES": CUBE_FACES, "SH_COEFFICIENTS": SH_COEFFICIENTS, "INSTANCE_BINDING": INSTANCE_BINDING, "TEXTURE_SLOT_COUNT": len(TEXTURE_SLOTS),
               "VERTEX_FLOATS": VERTEX_FLOATS, "SKIN_GROUP_SIZE": SKIN_GROUP_SIZE, "SKIN_POINTS_WIDTH": SKIN_POINTS_WIDTH,
               "SKIN_POINTS_IMAGE": SKIN_POINTS_IMAGE}
    for prefix, enum in GLSL_ENUMS.items():
        defines.update({f"{prefix}_{member.name}": int(member) for member in enum})
    defines.update({f"SLOT_{glsl_name(slot)}": k for k, slot in enumerate(TEXTURE_SLOTS)})
    return defines


def glsl_name(name: str) -> str:
    """A camelCase name as a GLSL constant's: diffuseColor -> DIFFUSE_COLOR."""
    return re.sub(r"(?<!^)(?=[A-Z])", "_", name).upper()
