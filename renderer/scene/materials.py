"""UsdShade materials -> Material: UsdPreviewSurface inputs, UsdUVTexture textures, UsdPrimvarReader_*
inputs, displayColor."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np
from pxr import Usd, UsdGeom, UsdShade

from .assets import TextureCatalog, asset_attribute_path
from .types import IDENTITY_ST, Material, PrimvarInput, TextureRef, Vec3, Warnings, vec3, vec4

# UsdPreviewSurface input -> Material field
PREVIEW_INPUTS = {
    "diffuseColor": "diffuse",
    "emissiveColor": "emissive",
    "metallic": "metallic",
    "roughness": "roughness",
    "opacity": "opacity",
    "opacityThreshold": "opacity_threshold",
    "ior": "ior",
    "specularColor": "specular_color",
    "useSpecularWorkflow": "use_specular_workflow",
    "occlusion": "occlusion",
    "clearcoat": "clearcoat",
    "clearcoatRoughness": "clearcoat_roughness",
}
TEXTURABLE_INPUTS = ("diffuseColor", "emissiveColor", "metallic", "roughness", "opacity", "specularColor",
                     "occlusion", "clearcoat", "clearcoatRoughness")
MAP_INPUTS = ("normal",)  # inputs drawn only from a texture (a tangent-space normal map): a constant is ignored
# the UsdPreviewSurface inputs the renderer ignores -> their spec defaults (an input at its default changes nothing)
IGNORED_INPUTS = {
    "normal": (0.0, 0.0, 1.0),
    "opacityMode": "transparent",
    "displacement": 0.0,
}
CLEARCOAT_NOTE = "inputs:clearcoat approximated (a second GGX lobe, F0 0.04, over the base layer)"
TEXTURE_CHANNELS = ("rgb", "r", "g", "b", "a")
# the readers of numeric primvars (UsdPrimvarReader_string yields no surface value)
PRIMVAR_READERS = tuple(f"UsdPrimvarReader_{kind}" for kind in ("float", "float2", "float3", "float4", "int",
                                                                 "normal", "point", "vector"))
COLOR_FIELDS = ("diffuse", "emissive", "specular_color")
WRAP_MODES = ("repeat", "clamp", "mirror", "black")
COLOR_SPACES = ("auto", "sRGB", "raw")
DEFAULT_FALLBACK = (0.0, 0.0, 0.0, 1.0)  # UsdUVTexture inputs:fallback
# reads a material with no UsdPreviewSurface (materialx.NetworkReader): the Material and the primvar
# its textures read as st, or None when it cannot
NetworkReader = Callable[[UsdShade.Material, Any], "tuple[Material, str | None] | None"]


def _source(shader_input: UsdShade.Input) -> tuple[UsdShade.Shader, str] | Usd.Attribute | None:
    """What produces an input's value: (shader, output name) for a connection, else the attribute
    holding the value (the input itself or a material interface input it is connected to)."""
    attrs = shader_input.GetValueProducingAttributes(shaderOutputsOnly=False)
    if not attrs:
        return None
    attr = attrs[0]
    if UsdShade.Output.IsOutput(attr):
        return UsdShade.Shader(attr.GetPrim()), UsdShade.Utils.GetBaseNameAndType(attr.GetName())[0]
    return attr


def _value(shader: UsdShade.Shader, name: str, time, default):
    inp = shader.GetInput(name)
    source = _source(inp) if inp else None
    if isinstance(source, Usd.Attribute):
        value = source.Get(time)
        if value is not None:
            return value
    return default


def _same(value, default) -> bool:
    """An input's value (None: none authored) is the default: text compared as text, numbers as floats."""
    if value is None:
        return True
    if isinstance(default, str):
        return str(value) == default
    try:
        return bool(np.allclose(np.asarray(value, np.float64), np.asarray(default, np.float64)))
    except (TypeError, ValueError):
        return False


def _as_field(field: str, value):
    """The Material field's value from an input's, or None when the input holds the wrong type (an
    unknown type name reads as an unregistered value), the wrong length, or a non-finite number."""
    if field in COLOR_FIELDS:
        try:
            colour = tuple(float(c) for c in value)
        except (TypeError, ValueError):
            return None
        return colour if len(colour) == 3 and all(math.isfinite(c) for c in colour) else None
    if field == "use_specular_workflow":
        return bool(value) if isinstance(value, (bool, int)) else None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return None
    return float(value)


class MaterialReader:
    """Reads bound materials; a material whose network has no time samples is read once."""

    def __init__(self, textures: TextureCatalog, warnings: Warnings, networks: NetworkReader | None = None):
        self.textures = textures
        self.warnings = warnings
        self.networks = networks
        self._static: dict[str, Material] = {}
        self._animated: set[str] = set()
        self._uv_primvar: dict[str, str] = {}

    def bound_material(self, prim: Usd.Prim) -> UsdShade.Material | None:
        material, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial(UsdShade.Tokens.preview)
        return material if material and material.GetPrim().IsValid() else None

    def read(self, material: UsdShade.Material, time) -> Material:
        path = str(material.GetPath())
        if path in self._static:
            return self._static[path]
        result = self._read(material, time)
        if path in self._animated:
            return result
        if any(a.ValueMightBeTimeVarying() for p in Usd.PrimRange(material.GetPrim()) for a in p.GetAttributes()):
            self._animated.add(path)
        else:
            self._static[path] = result
        return result

    def uv_primvar(self, material: UsdShade.Material | None) -> str:
        """The primvar the material's textures read as st (UsdPrimvarReader_float2 varname), "st" if none."""
        if material is None:
            return "st"
        self.read(material, Usd.TimeCode.Default())
        return self._uv_primvar.get(str(material.GetPath()), "st")

    def vertex_primvar(self, material: UsdShade.Material | None) -> str:
        """The primvar the geometry carries per vertex: the first one a reader of the material's
        reads (by input name), else displayColor."""
        if material is None:
            return "displayColor"
        read = self.read(material, Usd.TimeCode.Default())
        return next((read.primvars[name].primvar for name in sorted(read.primvars)), "displayColor")

    def _read(self, material: UsdShade.Material, time) -> Material:
        path = str(material.GetPath())
        shader, _, _ = material.ComputeSurfaceSource()
        if not shader or shader.GetShaderId() != "UsdPreviewSurface":
            network = self.networks(material, time) if self.networks else None
            if network is not None:
                if network[1]:
                    self._uv_primvar.setdefault(path, network[1])
                return network[0]
            found = shader or material.ComputeSurfaceSource("mtlx")[0]
            kind = f"surface shader {found.GetShaderId()}" if found else "no surface shader"
            self.warnings.add(path, "shader", f"{kind} is not UsdPreviewSurface; default material used")
            return Material(path=path)
        where = str(shader.GetPath())
        defaults = Material()
        fields = {}
        for name, field in PREVIEW_INPUTS.items():
            fields[field] = _as_field(field, _value(shader, name, time, getattr(defaults, field)))
            if fields[field] is None:
                self.warnings.add(where, "shader-input", f"inputs:{name} is not a valid value; default used")
                fields[field] = getattr(defaults, field)
        self._check_ignored_inputs(shader, time)
        textures, primvars = {}, {}
        for name in TEXTURABLE_INPUTS:
            inp = shader.GetInput(name)
            source = _source(inp) if inp else None
            if isinstance(source, tuple) and source[0].GetShaderId() in PRIMVAR_READERS:
                primvars[name] = self._primvar_input(source[0], time)
            elif isinstance(source, tuple):
                texture = self._texture(source[0], source[1], time, path, name)
                if isinstance(texture, TextureRef):
                    textures[name] = texture
                elif texture is not None:
                    fields[PREVIEW_INPUTS[name]] = texture
        for name in MAP_INPUTS:
            inp = shader.GetInput(name)
            source = _source(inp) if inp else None
            # a texture only: without a readable file the surface keeps its own normal
            texture = self._texture(source[0], source[1], time, path, name) if isinstance(source, tuple) else None
            if isinstance(texture, TextureRef):
                textures[name] = texture
        return Material(path=path, textures=textures, primvars=primvars, **fields)

    @staticmethod
    def _primvar_input(reader: UsdShade.Shader, time) -> PrimvarInput:
        fallback = np.atleast_1d(np.asarray(_value(reader, "fallback", time, 0.0), np.float64))
        return PrimvarInput(primvar=str(_value(reader, "varname", time, "")), fallback=tuple(float(v) for v in fallback))

    def _check_ignored_inputs(self, shader: UsdShade.Shader, time) -> None:
        """One warning naming the shader's inputs that change the look and are not drawn: the
        ignored UsdPreviewSurface inputs away from their defaults, unknown inputs, and connections to
        inputs that take no texture; and a clearcoat that is drawn approximated."""
        ignored = []
        for inp in shader.GetInputs():
            name = inp.GetBaseName()
            connected = isinstance(_source(inp), tuple)
            if name in TEXTURABLE_INPUTS or (name in PREVIEW_INPUTS and not connected) or (name in MAP_INPUTS and connected):
                continue
            if name in IGNORED_INPUTS and not connected and _same(_value(shader, name, time, None), IGNORED_INPUTS[name]):
                continue
            ignored.append(name)
        notes = [f"{', '.join('inputs:' + name for name in ignored)} ignored"] if ignored else []
        clearcoat = shader.GetInput("clearcoat")
        if clearcoat and (isinstance(_source(clearcoat), tuple) or not _same(_value(shader, "clearcoat", time, None), 0.0)):
            notes.append(CLEARCOAT_NOTE)
        if notes:
            self.warnings.add(shader.GetPath(), "shader-input", "; ".join(notes))

    def _texture(self, shader: UsdShade.Shader, output: str, time, material_path: str,
                 input_name: str) -> TextureRef | tuple[float, ...] | float | None:
        """The texture feeding `input_name`; its `fallback` output (as the input's field value) when
        it names no file that can be read; None when the node is not a UsdUVTexture."""
        where = str(shader.GetPath())
        if shader.GetShaderId() != "UsdUVTexture":
            self.warnings.add(where, "shader", f"{shader.GetShaderId() or 'an unknown shader'} is not UsdUVTexture; "
                                               f"inputs:{input_name} of {material_path} ignored")
            return None
        if output not in TEXTURE_CHANNELS:
            self.warnings.add(where, "texture", f"texture output {output!r} is not one of {', '.join(TEXTURE_CHANNELS)}; rgb used")
            output = "rgb"
        file_input = shader.GetInput("file")
        source = _source(file_input) if file_input else None
        file = asset_attribute_path(source, time) if isinstance(source, Usd.Attribute) else None
        if file is None:
            self.warnings.add(where, "texture", "UsdUVTexture has no file; its fallback used")
        else:
            file = self.textures.check(file, where)
        if file is None and input_name in MAP_INPUTS:
            return None
        if file is None:
            return _fallback_value(PREVIEW_INPUTS[input_name], vec4(_value(shader, "fallback", time, DEFAULT_FALLBACK)), output)
        return TextureRef(
            file=file,
            color_space=self._token(shader, "sourceColorSpace", time, "auto", COLOR_SPACES),
            # "useMetadata" (the schema default) reads as repeat
            wrap_s=self._wrap(shader, "wrapS", time),
            wrap_t=self._wrap(shader, "wrapT", time),
            scale=vec4(_value(shader, "scale", time, (1.0, 1.0, 1.0, 1.0))),
            bias=vec4(_value(shader, "bias", time, (0.0, 0.0, 0.0, 0.0))),
            channel=output,
            st_transform=self._st_transform(shader, time, material_path, where),
        )

    def _wrap(self, shader: UsdShade.Shader, name: str, time) -> str:
        if str(_value(shader, name, time, "useMetadata")) == "useMetadata":
            return "repeat"
        return self._token(shader, name, time, "repeat", WRAP_MODES)

    def _token(self, shader: UsdShade.Shader, name: str, time, default: str, allowed: tuple[str, ...]) -> str:
        value = str(_value(shader, name, time, default))
        if value in allowed:
            return value
        self.warnings.add(shader.GetPath(), "texture", f"{name} {value!r} unknown; {default} used")
        return default

    def _st_transform(self, texture: UsdShade.Shader, time, material_path: str, where: str) -> tuple[Vec3, Vec3]:
        """The affine map of a UsdTransform2d between the texture's st and its primvar reader
        (identity without one), noting the primvar the reader reads as the material's st."""
        st = texture.GetInput("st")
        source = _source(st) if st else None
        transform = IDENTITY_ST
        if isinstance(source, tuple) and source[0].GetShaderId() == "UsdTransform2d":
            transform = st_transform(_value(source[0], "rotation", time, 0.0), _value(source[0], "scale", time, (1.0, 1.0)),
                                     _value(source[0], "translation", time, (0.0, 0.0)))
            st = source[0].GetInput("in")
            source = _source(st) if st else None
        if not isinstance(source, tuple):
            return transform
        reader = source[0]
        if reader.GetShaderId() != "UsdPrimvarReader_float2":
            self.warnings.add(reader.GetPath(), "shader", f"{reader.GetShaderId() or 'an unknown shader'} is not "
                                                          f"UsdPrimvarReader_float2; st of {where} reads primvar st")
            return transform
        name = str(_value(reader, "varname", Usd.TimeCode.Default(), "st"))
        self._uv_primvar.setdefault(material_path, name)
        return transform


def st_transform(rotation: float, scale, translation) -> tuple[Vec3, Vec3]:
    """UsdTransform2d as rows of a 2 x 3 affine map: st' = R(rotation) (scale * st) + translation,
    rotation in degrees counter-clockwise."""
    angle = math.radians(float(rotation))
    cos, sin = math.cos(angle), math.sin(angle)
    sx, sy = (float(v) for v in scale)
    tx, ty = (float(v) for v in translation)
    return (cos * sx, -sin * sy, tx), (sin * sx, cos * sy, ty)


def _field_value(field: str, values) -> object:
    """A primvar's value (1 to 4 numbers) as a Material field's: colours take its first three
    (a scalar for all three), scalars its first; None when it is not finite."""
    values = [float(v) for v in np.atleast_1d(np.asarray(values, np.float64)).ravel()]
    if not values:
        return None
    if field in COLOR_FIELDS:
        return _as_field(field, (values * 3)[:3] if len(values) == 1 else (values + [0.0, 0.0])[:3])
    return _as_field(field, values[0])


def _fallback_value(field: str, fallback: tuple[float, float, float, float], output: str) -> Any:
    """A UsdUVTexture's fallback (rgba, taken as it is: no scale or bias) through its output, as
    `field`'s value; the field's default when it is not finite."""
    values = fallback[:3] if output == "rgb" else (fallback["rgba".index(output)],)
    value = _field_value(field, values)
    return getattr(Material(), field) if value is None else value


def with_primvars(material: Material, gprim: UsdGeom.Gprim, time, per_vertex: str | None) -> Material:
    """`material` on one gprim: the input whose reader reads the primvar the geometry carries per
    vertex (`per_vertex`, None when it carries none) takes the vertex values; every other reader
    input the primvar's first value, or the reader's fallback where the gprim has no such primvar."""
    if not material.primvars:
        return material
    values: dict[str, Any] = {}
    vertex_input = None
    primvars = UsdGeom.PrimvarsAPI(gprim.GetPrim())
    for name, reader in sorted(material.primvars.items()):
        if reader.primvar == per_vertex and vertex_input is None:
            vertex_input = name
            continue
        primvar = primvars.FindPrimvarWithInheritance(reader.primvar) if reader.primvar else None
        found = primvar.ComputeFlattened(time) if primvar and primvar.HasValue() else None
        value = _field_value(PREVIEW_INPUTS[name], found[0]) if found is not None and len(found) else None
        values[PREVIEW_INPUTS[name]] = value if value is not None else _field_value(PREVIEW_INPUTS[name], reader.fallback)
    return dataclasses.replace(material, vertex_input=vertex_input,
                               **{k: v for k, v in values.items() if v is not None})


def display_color_material(gprim: UsdGeom.Gprim, time, vertex_colors: bool) -> Material:
    """No bound material: diffuse is the displayColor, per vertex when the geometry carries it
    (`vertex_colors`; the constant is then white), else its first value; opacity is a constant
    displayOpacity."""
    primvars = UsdGeom.PrimvarsAPI(gprim.GetPrim())
    diffuse, opacity = Material.diffuse, Material.opacity
    color = primvars.GetPrimvar("displayColor")
    if color and color.HasValue():
        values = color.ComputeFlattened(time)
        if values is not None and len(values):
            diffuse = (1.0, 1.0, 1.0) if vertex_colors else vec3(values[0])
    alpha = primvars.GetPrimvar("displayOpacity")
    if alpha and alpha.HasValue() and alpha.GetInterpolation() == UsdGeom.Tokens.constant:
        values = alpha.Get(time)
        if values is not None and len(values) and np.isfinite(values[0]):
            opacity = float(values[0])
    return Material(diffuse=diffuse, opacity=opacity, vertex_input="diffuseColor" if vertex_colors else None)
