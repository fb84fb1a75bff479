"""The constants and enums GLSL and Python share are typed once (renderer/gl/constants.py) and put
into every program as #defines: no GLSL file defines them or spells their values, and the arrays
GLSL sizes with them have the lengths the Python packing writes."""

from __future__ import annotations

import re
from importlib import resources
from pathlib import Path

import pytest

from renderer.gl import shaders
from renderer.gl.constants import (
    CUBE_FACES,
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
    shader_defines,
)
from renderer.gl.shaders import ShaderError, load_program
from renderer.options import DEBUG_VIEWS, LIGHTING_MODES, REFLECTION_MODES
from renderer.scene.materials import TEXTURE_CHANNELS
from renderer.shading.lights import LightLayout
from renderer.shading.programs import CLEARCOAT_VARIANT, SAMPLER_NAMES

RENDERER = Path(__file__).resolve().parents[1] / "renderer"
GLSL = {path.name: path.read_text() for path in (resources.files("renderer") / "shaders").iterdir() if path.is_file()}
PYTHON = {path.relative_to(RENDERER).as_posix(): path.read_text() for path in RENDERER.rglob("*.py")}


def code(text: str) -> str:
    """GLSL without its // comments."""
    return re.sub(r"//.*", "", text)


def test_no_glsl_file_defines_a_shared_constant():
    shared = shader_defines()
    for name, text in GLSL.items():
        defined = set(re.findall(r"^\s*#\s*define\s+(\w+)", text, re.MULTILINE))
        assert not defined & shared.keys(), f"{name} defines {sorted(defined & shared.keys())} itself"


@pytest.mark.parametrize("pattern", [
    r"CAPTURE_TARGET\s*[=!<>]=?\s*\d",  # targets 0-3 compared by number
    r"DEBUG_VIEW\s*[=!<>]=?\s*\d",
    r"REFLECTION_MODE\s*[=!<>]=?\s*\d",
    r"LIGHTING_PROBES",  # the old boolean stand-in for LIGHTING_MODE
    r"channel\s*==\s*\d",  # texture channels by number
    r"hasTexture\(\s*\d",  # texture slots by number
    r"sampleSlot\(\s*\w+\s*,\s*\d",
    r"uniform\s+\w+\s+\w+\s*\[\s*\d",  # a uniform array sized with a bare number
    r"sh\[\s*9\s*\]",
])
def test_glsl_names_the_shared_values(pattern):
    hits = [f"{name}: {match.group(0)}" for name, text in GLSL.items() for match in re.finditer(pattern, code(text))]
    assert not hits, hits


def test_python_names_the_shared_values():
    owner = "gl/constants.py"
    for path, text in PYTHON.items():
        if path == owner:
            continue
        for name in ("MAX_LIGHTS", "MAX_POINT_SHADOWS", "MAX_DRAW_PROBES", "SH_COEFFICIENTS", "TEXTURE_SLOTS"):
            assert not re.search(rf"^{name}\s*=", text, re.MULTILINE), f"{path} defines {name} again"
        # unit 0 serves the one-sampler programs (sky to cube, prefilter); the others are TextureUnit's
        assert not re.search(r"\.use\(\s*[1-9]\d*\s*\)", text), f"{path} binds a texture unit by number"
        assert not re.search(r'"CAPTURE_TARGET":\s*\d', text), f"{path} gives a capture target by number"
        assert "REFLECTION_MODES.index" not in text, f"{path} ties the reflection mode to a tuple's position"
    sky = PYTHON["passes/sky.py"]
    assert "TextureUnit.SKY" in sky and not re.search(r"u_skyCube\"\]\.value\s*=\s*\d", sky)


def test_the_enums_are_the_options_and_the_units_do_not_overlap():
    assert [m.name.lower() for m in ReflectionMode] == list(REFLECTION_MODES)
    assert [m.name.lower().replace("_", "+") for m in LightingMode] == list(LIGHTING_MODES)
    assert {m.name.lower() for m in DebugView} - {"none"} <= set(DEBUG_VIEWS)
    assert [m.name.lower() for m in TextureChannel] == list(TEXTURE_CHANNELS)
    assert len(SAMPLER_NAMES) == len(TEXTURE_SLOTS)
    assert [m.value for m in CaptureTarget] == list(range(len(CaptureTarget)))
    units = ([TextureUnit.MATERIAL + k for k in range(len(TEXTURE_SLOTS))] + [TextureUnit.SKY, TextureUnit.SHADOW]
             + [TextureUnit.PROBE + k for k in range(MAX_DRAW_PROBES)]
             + [TextureUnit.POINT_SHADOW + k for k in range(MAX_POINT_SHADOWS)] + [TextureUnit.BRDF_LUT])
    assert len(set(units)) == len(units), "texture units overlap"


def test_each_material_slot_is_tested_and_sampled_by_its_name_with_its_sampler():
    """surface_material.glsl names slot k (TEXTURE_SLOTS[k], bit k of MATERIAL_TEXTURES) by its
    SLOT_ define and samples it with SAMPLER_NAMES[k], the sampler on unit MATERIAL + k."""
    slots = {value: name for name, value in shader_defines().items() if name.startswith("SLOT_")}
    assert sorted(slots) == list(range(len(TEXTURE_SLOTS)))
    text = code(GLSL["surface_material.glsl"])
    for k, sampler in enumerate(SAMPLER_NAMES):
        assert f"hasTexture({slots[k]})" in text and f"sampleSlot({sampler}, {slots[k]}," in text, TEXTURE_SLOTS[k]


@pytest.mark.gl
def test_every_program_is_given_the_shared_defines(engine, tmp_path, monkeypatch):
    (tmp_path / "use.vert").write_text("void main() { gl_Position = vec4(float(MAX_LIGHTS + CAPTURE_TARGET_INSTANCED"
                                       " + REFLECTION_PARALLAX + DEBUG_VIEW_COVERAGE + UNIT_SKY + CHANNEL_A"
                                       " + SLOT_OPACITY)); }\n")
    monkeypatch.setattr(shaders, "SHADER_DIR", tmp_path)
    load_program(engine.ctx, "use.vert").release()
    with pytest.raises(ShaderError, match="MAX_LIGHTS"):
        load_program(engine.ctx, "use.vert", defines={"MAX_LIGHTS": 8})


@pytest.mark.gl
def test_glsl_arrays_have_the_python_packing_lengths(engine):
    """A forward program that reads every element of every shared array (all lights, shadows,
    probes, texture slots, the clearcoat's included): the driver reports each array at its declared length."""
    layout = LightLayout(distant=1, sphere=MAX_LIGHTS - 2, rect=1, distant_shadows=1, point_shadows=MAX_POINT_SHADOWS)
    program = engine.forward.get(CaptureTarget.FRAME, "parallax", "lights+probes",
                                 material=((1 << len(TEXTURE_SLOTS)) - 1) | CLEARCOAT_VARIANT,
                                 lights=layout, probes=MAX_DRAW_PROBES)
    expected = {
        **{name: MAX_LIGHTS for name in ("u_lightPos", "u_lightDir", "u_lightRadiance", "u_lightSize", "u_lightResponse")},
        "u_pointShadow": MAX_POINT_SHADOWS, "u_pointShadowRange": MAX_POINT_SHADOWS,
        **{name: MAX_DRAW_PROBES for name in ("u_probeCube", "u_probeLevels", "u_probeWorldToLocal", "u_probePosition",
                                              "u_probeHasBox", "u_probeBoxMin", "u_probeBoxMax", "u_probeHasInfluence",
                                              "u_probeInfluenceMin", "u_probeInfluenceMax", "u_probeBlend",
                                              "u_probePriority")},
        "u_probeSH": MAX_DRAW_PROBES * SH_COEFFICIENTS, "u_skySH": SH_COEFFICIENTS,
        **{name: len(TEXTURE_SLOTS) for name in ("u_texScale", "u_texBias", "u_texChannel")},
    }
    layered = engine.forward.get(CaptureTarget.INSTANCED, "sky", "lights")
    assert layered["u_faceViewProj"].array_length == CUBE_FACES
    lengths = {name: program[name].array_length for name in expected if name in program}
    assert lengths == expected
