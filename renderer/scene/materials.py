"""UsdShade materials -> Material: UsdPreviewSurface inputs, UsdUVTexture textures, displayColor."""

from __future__ import annotations

import math

import numpy as np
from pxr import Usd, UsdGeom, UsdShade

from .assets import TextureCatalog, asset_attribute_path
from .types import Material, TextureRef

# UsdPreviewSurface input -> Material field
PREVIEW_INPUTS = {
    "diffuseColor": "diffuse",
    "emissiveColor": "emissive",
    "metallic": "metallic",
    "roughness": "roughness",
    "opacity": "opacity",
    "ior": "ior",
    "specularColor": "specular_color",
    "useSpecularWorkflow": "use_specular_workflow",
}
TEXTURABLE_INPUTS = ("diffuseColor", "emissiveColor", "metallic", "roughness", "opacity", "specularColor")
TEXTURE_CHANNELS = ("rgb", "r", "g", "b", "a")
WRAP_MODES = ("repeat", "clamp", "mirror", "black")
COLOR_SPACES = ("auto", "sRGB", "raw")


def _source(shader_input: UsdShade.Input):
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


def _as_field(field: str, value):
    """The Material field's value from an input's, or None when the input holds the wrong type (an
    unknown type name reads as an unregistered value), the wrong length, or a non-finite number."""
    if field in ("diffuse", "emissive", "specular_color"):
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

    def __init__(self, textures: TextureCatalog, problems: list[str]):
        self.textures = textures
        self.problems = problems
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

    def _read(self, material: UsdShade.Material, time) -> Material:
        path = str(material.GetPath())
        shader, _, _ = material.ComputeSurfaceSource()
        if not shader or shader.GetShaderId() != "UsdPreviewSurface":
            self.problems.append(f"{path}: no UsdPreviewSurface surface shader; default material used")
            return Material(path=path)
        defaults = Material()
        fields = {}
        for name, field in PREVIEW_INPUTS.items():
            fields[field] = _as_field(field, _value(shader, name, time, getattr(defaults, field)))
            if fields[field] is None:
                self.problems.append(f"{path}: inputs:{name} is not a valid value; default used")
                fields[field] = getattr(defaults, field)
        textures = {}
        for name in TEXTURABLE_INPUTS:
            inp = shader.GetInput(name)
            source = _source(inp) if inp else None
            if isinstance(source, tuple):
                texture = self._texture(*source, time, path, f"{path}.{name}")
                if texture is not None:
                    textures[name] = texture
        return Material(path=path, textures=textures, **fields)

    def _texture(self, shader: UsdShade.Shader, output: str, time, material_path: str, where: str) -> TextureRef | None:
        if shader.GetShaderId() != "UsdUVTexture":
            self.problems.append(f"{where}: connected to {shader.GetShaderId() or 'an unknown shader'}, not UsdUVTexture; ignored")
            return None
        file_input = shader.GetInput("file")
        source = _source(file_input) if file_input else None
        file = asset_attribute_path(source, time) if isinstance(source, Usd.Attribute) else None
        if file is None:
            self.problems.append(f"{where}: UsdUVTexture has no file; ignored")
            return None
        file = self.textures.check(file, where)
        if file is None:
            return None
        if output not in TEXTURE_CHANNELS:
            self.problems.append(f"{where}: texture output {output!r} is not one of {', '.join(TEXTURE_CHANNELS)}; rgb used")
            output = "rgb"
        self._note_uv_primvar(shader, material_path, where)
        return TextureRef(
            file=file,
            color_space=self._token(shader, "sourceColorSpace", time, "auto", COLOR_SPACES, where),
            # "useMetadata" (the schema default) and unknown modes read as repeat
            wrap_s=self._token(shader, "wrapS", time, "repeat", WRAP_MODES, None),
            wrap_t=self._token(shader, "wrapT", time, "repeat", WRAP_MODES, None),
            scale=tuple(float(c) for c in _value(shader, "scale", time, (1.0, 1.0, 1.0, 1.0))),
            bias=tuple(float(c) for c in _value(shader, "bias", time, (0.0, 0.0, 0.0, 0.0))),
            channel=output,
        )

    def _token(self, shader, name, time, default, allowed, where) -> str:
        value = str(_value(shader, name, time, default))
        if value in allowed:
            return value
        if where is not None:
            self.problems.append(f"{where}: {name} {value!r} unknown; {default} used")
        return default

    def _note_uv_primvar(self, texture: UsdShade.Shader, material_path: str, where: str) -> None:
        st = texture.GetInput("st")
        source = _source(st) if st else None
        if not isinstance(source, tuple):
            return
        reader = source[0]
        if reader.GetShaderId() != "UsdPrimvarReader_float2":
            self.problems.append(f"{where}: st comes from {reader.GetShaderId()}, not UsdPrimvarReader_float2; primvar st used")
            return
        name = str(_value(reader, "varname", Usd.TimeCode.Default(), "st"))
        self._uv_primvar.setdefault(material_path, name)


def display_color_material(gprim: UsdGeom.Gprim, time, vertex_colors: bool) -> Material:
    """No bound material: diffuse is the displayColor, white when the geometry carries it per
    vertex (`vertex_colors`), else its first value; opacity is a constant displayOpacity."""
    primvars = UsdGeom.PrimvarsAPI(gprim.GetPrim())
    diffuse, opacity = Material.diffuse, Material.opacity
    color = primvars.GetPrimvar("displayColor")
    if color and color.HasValue():
        values = color.ComputeFlattened(time)
        if values is not None and len(values):
            diffuse = (1.0, 1.0, 1.0) if vertex_colors else tuple(float(c) for c in values[0])
    alpha = primvars.GetPrimvar("displayOpacity")
    if alpha and alpha.HasValue() and alpha.GetInterpolation() == UsdGeom.Tokens.constant:
        values = alpha.Get(time)
        if values is not None and len(values) and np.isfinite(values[0]):
            opacity = float(values[0])
    return Material(diffuse=diffuse, opacity=opacity, from_display_color=True)
