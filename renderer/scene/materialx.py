"""MaterialX: `.mtlx` documents a stage references, translated into USD shader prims in usdMtlx's
layout, and MaterialX shader networks (`ND_*` shader prims, authored in USD or translated) mapped
onto Material.

usd-core has no MaterialX file format, so before the stage opens every layer that names a `.mtlx`
(reference, payload or sublayer) is rewritten in memory to name `<document>.mtlx.usda`, a layer
made here from the document and held for the stage's life. Its prims follow usdMtlx:
`/MaterialX/Materials/<material>` (outputs:mtlx:surface to its shader),
`/MaterialX/Shaders/<shader>` (info:id, the node definition), `/MaterialX/NodeGraphs/<graph>`
(referenced inside each material as `NodeGraphs`, so connections stay inside what a reference
to `/MaterialX/Materials` brings in).
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, replace

import MaterialX as mx
import numpy as np
from pxr import Gf, Sdf, Tf, Usd, UsdShade

from .assets import TextureCatalog, anchored, asset_attribute_path, confine
from .materials import COLOR_FIELDS, PREVIEW_INPUTS, TEXTURABLE_INPUTS, _as_field, _source, st_transform
from .types import IDENTITY_ST, Material, PrimvarInput, TextureRef, Vec3, Warnings, vec4

DOCUMENT_SUFFIX = ".mtlx"
TRANSLATED_SUFFIX = ".usda"  # x.mtlx -> the layer x.mtlx.usda, made in memory
LAYER_SUFFIXES = (".usd", ".usda", ".usdc")  # layers searched for .mtlx names (a .usdz's members are not)
# what reading a document raises: malformed XML, a missing include, an include cycle, anything else
READ_ERRORS = (mx.ExceptionParseError, mx.ExceptionFileMissing, mx.ExceptionFoundCycle, mx.Exception)
UV0 = "st"  # the primvar of texcoord index 0 and of an image with no texcoord (usdMtlx's primary UV name)


# ---- the standard libraries ------------------------------------------------------------------

@functools.cache
def standard_library() -> mx.Document:
    """The node definitions MaterialX ships (stdlib, pbrlib, bxdf, ...), loaded once."""
    library = mx.createDocument()
    mx.loadLibraries(mx.getDefaultDataLibraryFolders(), mx.getDefaultDataSearchPath(), library)
    return library


# MaterialX 1.38's names of definitions 1.39 renamed (a 1.38 .mtlx is upgraded on reading; USD prims are not)
RENAMED_DEFINITIONS = {"ND_normalmap": "ND_normalmap_float"}


def node_definition(shader_id: str) -> mx.NodeDef | None:
    return standard_library().getNodeDef(RENAMED_DEFINITIONS.get(shader_id, shader_id)) if shader_id else None


def mx_value(value) -> object:
    """A MaterialX value (float, int, bool, str, Color3, Vector2, Matrix44, ...) as Python or Gf."""
    if isinstance(value, (mx.Color3, mx.Vector3)):
        return Gf.Vec3f(*value.asTuple())
    if isinstance(value, (mx.Color4, mx.Vector4)):
        return Gf.Vec4f(*value.asTuple())
    if isinstance(value, mx.Vector2):
        return Gf.Vec2f(*value.asTuple())
    if isinstance(value, mx.Matrix33):
        return Gf.Matrix3d(*[value[i, j] for i in range(3) for j in range(3)])
    if isinstance(value, mx.Matrix44):
        return Gf.Matrix4d(*[value[i, j] for i in range(4) for j in range(4)])
    return value


# ---- .mtlx documents -> layers -----------------------------------------------------------------

SDF_TYPES = {
    "float": Sdf.ValueTypeNames.Float, "integer": Sdf.ValueTypeNames.Int, "boolean": Sdf.ValueTypeNames.Bool,
    "color3": Sdf.ValueTypeNames.Color3f, "color4": Sdf.ValueTypeNames.Color4f, "vector2": Sdf.ValueTypeNames.Float2,
    "vector3": Sdf.ValueTypeNames.Float3, "vector4": Sdf.ValueTypeNames.Float4, "string": Sdf.ValueTypeNames.String,
    "filename": Sdf.ValueTypeNames.Asset, "matrix33": Sdf.ValueTypeNames.Matrix3d,
    "matrix44": Sdf.ValueTypeNames.Matrix4d,
}  # anything else (surfaceshader, BSDF, ...) is a token


def document_file(path: str) -> str:
    """The file behind a layer path: `x.mtlx` for a translated `x.mtlx.usda` that is not on disk."""
    if path.endswith(DOCUMENT_SUFFIX + TRANSLATED_SUFFIX) and not os.path.isfile(path):
        return path[: -len(TRANSLATED_SUFFIX)]
    return path


def translate_documents(path: str, asset_root: str | None, warnings: Warnings) -> list[Sdf.Layer]:
    """Open the layer at `path` and every layer it names, rewriting each name of a `.mtlx` into its
    translation (made here). Returns the layers to hold while the stage lives: the edited layers and
    the translations. A document outside `asset_root` is InvalidScene (as any layer); one that is
    missing is left to USD, which reports it."""
    held: list[Sdf.Layer] = []
    pending, seen = [path], set()
    while pending:
        layer_path = pending.pop()
        if layer_path in seen:
            continue
        seen.add(layer_path)
        layer = Sdf.Layer.FindOrOpen(layer_path) if not held else _try_open(layer_path)
        if layer is None:
            continue
        held.append(layer)
        present = set()
        for written in filter(None, layer.GetCompositionAssetDependencies()):
            target = anchored(layer, written)
            if written.endswith(DOCUMENT_SUFFIX) or document_file(target) != target:
                document = document_file(target)
                if os.path.isfile(document):
                    held.append(_translated_layer(document, asset_root, warnings))
                    if written.endswith(DOCUMENT_SUFFIX):  # not yet renamed (a layer another stage holds is)
                        present.add(written)
            elif os.path.splitext(target)[1] in LAYER_SUFFIXES and os.path.isfile(target):
                pending.append(target)
        _rename_documents(layer, present)
    return held


def _try_open(path: str) -> Sdf.Layer | None:
    """A layer below the root: one USD cannot read is left to the stage's own report."""
    try:
        return Sdf.Layer.FindOrOpen(path)
    except Exception:  # Tf.ErrorException: the stage reports it as a composition error
        return None


def _rename_documents(layer: Sdf.Layer, documents: set[str]) -> None:
    """Every reference, payload and sublayer of `layer` naming one of `documents` (x.mtlx, as
    written) names x.mtlx.usda instead."""
    if not documents:
        return
    paths = list(layer.subLayerPaths)
    if documents & set(paths):
        layer.subLayerPaths = [p + TRANSLATED_SUFFIX if p in documents else p for p in paths]
    specs: list[Sdf.PrimSpec] = []
    layer.Traverse(Sdf.Path.absoluteRootPath,
                   lambda p: specs.append(layer.GetPrimAtPath(p)) if p.IsPrimPath() or p.IsPrimVariantSelectionPath() else None)
    for spec in filter(None, specs):
        _rename_items(spec.referenceList, documents,
                      lambda r: Sdf.Reference(r.assetPath + TRANSLATED_SUFFIX, r.primPath, r.layerOffset, r.customData))
        _rename_items(spec.payloadList, documents,
                      lambda p: Sdf.Payload(p.assetPath + TRANSLATED_SUFFIX, p.primPath, p.layerOffset))


def _rename_items(list_op, documents: set[str], renamed: Callable) -> None:
    for field in ("explicitItems", "prependedItems", "appendedItems", "deletedItems"):
        items = list(getattr(list_op, field))
        if any(item.assetPath in documents for item in items):
            setattr(list_op, field, [renamed(item) if item.assetPath in documents else item for item in items])


def _translated_layer(document: str, asset_root: str | None, warnings: Warnings) -> Sdf.Layer:
    """The layer `document` + .usda (kept while any stage holds it, rebuilt when the file changed)."""
    confine(document, asset_root, "layer")
    identifier = os.path.abspath(document) + TRANSLATED_SUFFIX
    stamp = f"{os.path.getmtime(document)}:{os.path.getsize(document)}"
    layer = Sdf.Layer.Find(identifier)
    if layer is not None and layer.customLayerData.get("mtlx:source") == stamp:
        return layer
    if layer is None:
        layer = Sdf.Layer.New(Sdf.FileFormat.FindById("usda"), identifier)
    else:
        layer.Clear()
    doc = mx.createDocument()
    try:
        mx.readFromXmlFile(doc, document, mx.FileSearchPath(os.path.dirname(document)))
    except READ_ERRORS as error:
        warnings.add("/", "asset", f"MaterialX document {document} is unreadable ({' '.join(str(error).split())}); "
                                   "its materials are missing")
        return layer
    for uri in {element.getSourceUri() for element in doc.traverseTree() if element.getSourceUri()}:
        confine(os.path.join(os.path.dirname(document), uri), asset_root, "layer")  # xi:include, as written
    doc.setDataLibrary(standard_library())  # node definitions looked up there, not copied in
    try:
        with Sdf.ChangeBlock():  # one change notice for the whole layer
            _DocumentWriter(doc, layer, warnings).write()
    except (Tf.ErrorException, *READ_ERRORS) as error:  # a value its type cannot hold, a malformed element
        layer.Clear()
        warnings.add("/", "asset", f"MaterialX document {document} cannot be translated ({' '.join(str(error).split())[:500]}); "
                                   "its materials are missing")
    layer.customLayerData = {"mtlx:source": stamp}
    return layer


class _DocumentWriter:
    """One document's materials, shaders and node graphs as prim specs (usdMtlx's layout)."""

    ROOT = Sdf.Path("/MaterialX")

    def __init__(self, doc: mx.Document, layer: Sdf.Layer, warnings: Warnings):
        self.doc, self.layer, self.warnings = doc, layer, warnings
        self.where = layer.identifier

    def write(self) -> None:
        self._prim(self.ROOT, "")
        for name in ("Materials", "Shaders", "NodeGraphs"):
            self._prim(self.ROOT.AppendChild(name), "")
        graphs = self.ROOT.AppendChild("NodeGraphs")
        for graph in self.doc.getChildren():  # the document's own (getNodeGraphs has the library's too)
            if isinstance(graph, mx.NodeGraph) and not graph.hasNodeDefString():  # one implementing a definition is no material's
                self._graph(graph, graphs.AppendChild(graph.getName()))
        shaders = {shader.getName() for material in self.doc.getMaterialNodes() for shader in mx.getShaderNodes(material)}
        for node in self.doc.getNodes():  # nodes outside any graph (usdMtlx keeps them beside the graphs)
            if node.getType() not in ("material", "surfaceshader", "displacementshader", "volumeshader") \
                    and node.getName() not in shaders:
                self._node(node, graphs.AppendChild(node.getName()), graphs)
        for material in self.doc.getMaterialNodes():
            self._material(material)
        if self.doc.getLooks() or self.doc.getVariantSets():
            self.warnings.add("/", "shader", f"{self.where}: MaterialX looks and variantsets are not translated; materials keep their own values")

    def _prim(self, path: Sdf.Path, type_name: str) -> Sdf.PrimSpec:
        spec = Sdf.CreatePrimInLayer(self.layer, path)
        spec.specifier = Sdf.SpecifierDef
        if type_name:
            spec.typeName = type_name
        return spec

    def _material(self, material: mx.Node) -> None:
        path = self.ROOT.AppendPath(f"Materials/{material.getName()}")
        spec = self._prim(path, "Material")
        graphs = self._prim(path.AppendChild("NodeGraphs"), "")
        graphs.referenceList.Prepend(Sdf.Reference(primPath=self.ROOT.AppendChild("NodeGraphs")))
        for shader in mx.getShaderNodes(material):
            definition = shader.getNodeDef()
            if shader.getType() != "surfaceshader":
                continue
            shared = self._prim(self.ROOT.AppendPath(f"Shaders/{shader.getName()}"), "Shader")
            self._attribute(shared, "info:id", "token", definition.getName() if definition else shader.getCategory(), uniform=True)
            self._attribute(shared, "outputs:surface", "token", None)
            local = self._prim(path.AppendChild(shader.getName()), "Shader")
            local.referenceList.Prepend(Sdf.Reference(primPath=shared.path))
            # an input a graph or node feeds is the shader's; every other one of its definition's is
            # the material's (usdMtlx's interface), its value there: an opinion on the material sets it
            fed = {inp.getName() for inp in shader.getInputs() if inp.getNodeName() or inp.getNodeGraphString()}
            interface = {inp.getName(): inp for inp in definition.getActiveInputs()} if definition else {}
            interface.update({inp.getName(): inp for inp in shader.getInputs()})
            for name, inp in interface.items():
                if name in fed:
                    self._input(local, inp, path.AppendChild("NodeGraphs"), None)
                    continue
                if inp.getParent() == shader:
                    self._input(spec, inp, path, None)
                else:
                    self._attribute(spec, f"inputs:{name}", inp.getType(), None)
                self._attribute(local, f"inputs:{name}", inp.getType(), None).connectionPathList.Prepend(
                    path.AppendProperty(f"inputs:{name}"))
            self._attribute(spec, "outputs:mtlx:surface", "token", None).connectionPathList.Prepend(
                local.path.AppendProperty("outputs:surface"))

    def _graph(self, graph: mx.NodeGraph, path: Sdf.Path) -> None:
        spec = self._prim(path, "NodeGraph")
        for inp in graph.getInputs():
            self._input(spec, inp, path, None)
        for node in graph.getNodes():
            self._node(node, path.AppendChild(node.getName()), path, graph_path=path)
        for out in graph.getOutputs():
            attr = self._attribute(spec, f"outputs:{out.getName()}", out.getType(), None)
            if out.getNodeName():
                attr.connectionPathList.Prepend(path.AppendPath(f"{out.getNodeName()}.outputs:{out.getOutputString() or 'out'}"))

    def _node(self, node: mx.Node, path: Sdf.Path, siblings: Sdf.Path, graph_path: Sdf.Path | None = None) -> None:
        spec = self._prim(path, "Shader")
        definition = node.getNodeDef()
        self._attribute(spec, "info:id", "token", definition.getName() if definition else node.getCategory(), uniform=True)
        outputs = definition.getActiveOutputs() if definition else []
        for out in outputs or [None]:
            self._attribute(spec, f"outputs:{out.getName() if out else 'out'}", out.getType() if out else node.getType(), None)
        for inp in node.getInputs():
            self._input(spec, inp, siblings, graph_path)

    def _input(self, spec: Sdf.PrimSpec, inp: mx.Input, siblings: Sdf.Path, graph_path: Sdf.Path | None) -> None:
        """A value, or a connection: nodename (a node beside it), nodegraph + output (a graph's
        output), interfacename (its graph's input)."""
        value = None
        if inp.hasValueString():
            value = inp.getResolvedValueString() if inp.getType() == "filename" else mx_value(inp.getValue())
        attr = self._attribute(spec, f"inputs:{inp.getName()}", inp.getType(), value)
        if inp.getType() == "filename" and inp.getActiveColorSpace():
            attr.SetInfo("colorSpace", inp.getActiveColorSpace())
        output = inp.getOutputString() or "out"
        if inp.getNodeGraphString():
            attr.connectionPathList.Prepend(siblings.AppendPath(f"{inp.getNodeGraphString()}.outputs:{output}"))
        elif inp.getNodeName():
            attr.connectionPathList.Prepend(siblings.AppendPath(f"{inp.getNodeName()}.outputs:{output}"))
        elif inp.getInterfaceName() and graph_path is not None:
            attr.connectionPathList.Prepend(graph_path.AppendProperty(f"inputs:{inp.getInterfaceName()}"))

    @staticmethod
    def _attribute(spec: Sdf.PrimSpec, name: str, mx_type: str, value, uniform: bool = False) -> Sdf.AttributeSpec:
        value_type = SDF_TYPES.get(mx_type, Sdf.ValueTypeNames.Token)
        attr = Sdf.AttributeSpec(spec, name, value_type, Sdf.VariabilityUniform if uniform else Sdf.VariabilityVarying)
        if value is not None:
            attr.default = Sdf.AssetPath(value) if value_type == Sdf.ValueTypeNames.Asset else value
        return attr


# ---- shader networks -> Material -------------------------------------------------------------

@dataclass(frozen=True)
class Const:
    values: tuple[float, ...]


@dataclass(frozen=True)
class Texel:
    """A texture read: texel · ref.scale + ref.bias through ref.channel, `size` components."""
    ref: TextureRef
    size: int


@dataclass(frozen=True)
class Coord:
    """Texture coordinates: a primvar's (s, t) through the affine rows of TextureRef.st_transform."""
    primvar: str
    rows: tuple[Vec3, Vec3] = IDENTITY_ST


@dataclass(frozen=True)
class Primvar:
    reader: PrimvarInput


@dataclass(frozen=True)
class NormalMap:
    """ND_normalmap of a texture: n = texel · ref.scale + ref.bias, in tangent space."""
    ref: TextureRef


Term = Const | Texel | Coord | Primvar | NormalMap

SIZES = {"float": 1, "integer": 1, "boolean": 1, "vector2": 2, "color3": 3, "vector3": 3, "color4": 4, "vector4": 4}
CHANNELS = "rgba"
# MaterialX address modes (and UsdUVTexture's wrap tokens) -> TextureRef wrap modes
ADDRESS_MODES = {"periodic": "repeat", "repeat": "repeat", "clamp": "clamp", "mirror": "mirror", "constant": "black",
                 "black": "black", "useMetadata": "repeat"}
# the surfaces mapped: UsdPreviewSurface input -> the node's inputs whose product it is
SURFACES: dict[str, tuple[tuple[str, tuple[str, ...]], ...]] = {
    "standard_surface": (
        ("diffuseColor", ("base_color", "base")), ("metallic", ("metalness",)), ("roughness", ("specular_roughness",)),
        ("ior", ("specular_IOR",)), ("emissiveColor", ("emission_color", "emission")), ("opacity", ("opacity",)),
        ("clearcoat", ("coat",)), ("clearcoatRoughness", ("coat_roughness",)), ("normal", ("normal",)),
    ),
    # emission_luminance in nits taken as the renderer's radiance unit (MaterialX's own graph multiplies them)
    "open_pbr_surface": (
        ("diffuseColor", ("base_color", "base_weight")), ("metallic", ("base_metalness",)),
        ("roughness", ("specular_roughness",)), ("ior", ("specular_ior",)),
        ("emissiveColor", ("emission_color", "emission_luminance")), ("opacity", ("geometry_opacity",)),
        ("clearcoat", ("coat_weight",)), ("clearcoatRoughness", ("coat_roughness",)), ("normal", ("geometry_normal",)),
    ),
    "UsdPreviewSurface": tuple((name, (name,)) for name in PREVIEW_INPUTS) + (("normal", ("normal",)),),
}
# coat weight and colour: the Material's clearcoat (a clear lobe, F0 0.04), coat_color tinting the
# base under it, base_color · mix(1, coat_color, coat)
COATS = {"standard_surface": ("coat", "coat_color"), "open_pbr_surface": ("coat_weight", "coat_color")}
MAX_DEPTH = 64  # connections followed from a surface input (a cycle stops there)


def _floats(value) -> tuple[float, ...] | None:
    try:
        values = tuple(float(v) for v in np.atleast_1d(np.asarray(value, np.float64)).ravel())
    except (TypeError, ValueError):
        return None
    return values if values and all(math.isfinite(v) for v in values) else None


def _broadcast(values: np.ndarray, size: int) -> np.ndarray:
    return np.resize(values, size) if values.size == 1 else values[:size]


def affine(term: Term | None, scale, bias) -> Term | None:
    """term · scale + bias (per component; a scalar applies to all); None where the renderer cannot
    draw it (a primvar or a normal map changed, a single texture channel scaled unevenly)."""
    scale, bias = np.atleast_1d(np.asarray(scale, np.float64)), np.atleast_1d(np.asarray(bias, np.float64))
    if isinstance(term, Const):
        values = np.asarray(term.values)
        size = max(values.size, scale.size, bias.size)
        return Const(tuple((_broadcast(values, size) * _broadcast(scale, size) + _broadcast(bias, size)).tolist()))
    if isinstance(term, Texel):
        ref = term.ref
        if ref.channel == "rgb":
            indices = list(range(min(4, max(term.size, scale.size, bias.size))))
        elif np.ptp(scale) == 0 and np.ptp(bias) == 0:
            indices = [CHANNELS.index(ref.channel)]
            scale, bias = scale[:1], bias[:1]
        else:
            return None
        tex_scale, tex_bias = np.array(ref.scale), np.array(ref.bias)
        for k, i in enumerate(indices):
            s, b = _broadcast(scale, len(indices))[k], _broadcast(bias, len(indices))[k]
            tex_scale[i], tex_bias[i] = tex_scale[i] * s, tex_bias[i] * s + b
        return Texel(replace(ref, scale=vec4(tex_scale), bias=vec4(tex_bias)), max(term.size, len(indices)))
    if isinstance(term, Coord):
        rows = np.array(term.rows) * _broadcast(scale, 2)[:, None]
        rows[:, 2] += _broadcast(bias, 2)
        return Coord(term.primvar, (tuple(rows[0].tolist()), tuple(rows[1].tolist())))
    if isinstance(term, (Primvar, NormalMap)) and np.all(scale == 1) and np.all(bias == 0):
        return term
    return None


def translation(offset) -> np.ndarray:
    matrix = np.eye(3)
    matrix[:2, 2] = offset
    return matrix


def rotation(degrees: float) -> np.ndarray:
    """MaterialX's rotate2d as a 3 x 3 map of (x, y, 1)."""
    angle = math.radians(degrees)
    return np.array([[math.cos(angle), math.sin(angle), 0.0], [-math.sin(angle), math.cos(angle), 0.0], [0.0, 0.0, 1.0]])


def mapped(term: Term | None, matrix: np.ndarray) -> Term | None:
    """A 3 x 3 affine map of (x, y, 1) applied to texture coordinates or a constant vector2."""
    if isinstance(term, Coord):
        rows = matrix @ np.vstack([np.array(term.rows), [0.0, 0.0, 1.0]])
        return Coord(term.primvar, (tuple(rows[0].tolist()), tuple(rows[1].tolist())))
    if isinstance(term, Const) and len(term.values) == 2:
        return Const(tuple((matrix @ np.array([*term.values, 1.0]))[:2].tolist()))
    return None


def product(a: Term | None, b: Term | None) -> Term | None:
    if isinstance(b, Const):
        return affine(a, b.values, 0.0)
    if isinstance(a, Const):
        return affine(b, a.values, 0.0)
    return None


def total(a: Term | None, b: Term | None, sign: float = 1.0) -> Term | None:
    """a + sign · b."""
    if isinstance(b, Const):
        return affine(a, 1.0, np.asarray(b.values) * sign)
    if isinstance(a, Const):
        return affine(b, sign, a.values)
    return None


def _color_space(attr: Usd.Attribute, where: str, warnings: Warnings) -> str:
    """A file input's MaterialX colour space as TextureRef's: srgb_texture decodes, lin_* and raw do
    not, none authored reads as auto."""
    name = attr.GetColorSpace() if attr.HasColorSpace() else ""
    if name in ("", "auto", "sRGB", "raw"):
        return name or "auto"
    if name == "srgb_texture":
        return "sRGB"
    if name.startswith("lin_"):
        return "raw"
    warnings.add(where, "texture", f"colour space {name!r} is not one of srgb_texture, lin_*, raw; auto used")
    return "auto"


class NetworkReader:
    """The surface of a material with no UsdPreviewSurface (MaterialReader's `networks` hook): a
    standard_surface, open_pbr_surface or UsdPreviewSurface MaterialX node and the nodes feeding it,
    evaluated into constants, textures and primvar readers."""

    def __init__(self, textures: TextureCatalog, warnings: Warnings):
        self.textures = textures
        self.warnings = warnings
        self._uv: str | None = None  # the primvar the material being read reads as st (its first texture's)
        self.nodes: dict[str, Callable[[UsdShade.Shader, str, object, int], Term | None]] = {
            "constant": lambda s, o, t, d: self._in(s, "value", t, d),
            "dot": lambda s, o, t, d: self._in(s, "in", t, d),
            "multiply": lambda s, o, t, d: product(self._in(s, "in1", t, d), self._in(s, "in2", t, d)),
            "add": lambda s, o, t, d: total(self._in(s, "in1", t, d), self._in(s, "in2", t, d)),
            "subtract": lambda s, o, t, d: total(self._in(s, "in1", t, d), self._in(s, "in2", t, d), -1.0),
            "divide": self._divide,
            "mix": self._mix,
            "extract": lambda s, o, t, d: self._channel(self._in(s, "in", t, d), int(self._const(s, "index", t, d)[0])),
            "separate2": self._separate, "separate3": self._separate, "separate4": self._separate,
            "convert": self._convert,
            "image": self._image, "tiledimage": self._image, "UsdUVTexture": self._image,
            "texcoord": self._texcoord,
            "geompropvalue": lambda s, o, t, d: self._primvar(s, "geomprop", o, t, d),
            "UsdPrimvarReader": lambda s, o, t, d: self._primvar(s, "varname", o, t, d),
            "UsdTransform2d": self._transform2d,
            "rotate2d": self._rotate2d,
            "place2d": self._place2d,
            "normalmap": self._normalmap,
        }

    def __call__(self, material: UsdShade.Material, time) -> tuple[Material, str | None] | None:
        """Material and the primvar its textures read as st; None when the material has no such surface."""
        found = self._surface_shader(material)
        if found is None:
            return None
        shader, definition = found
        surface = definition.getNodeString()
        self._uv = None
        path, where = str(material.GetPath()), str(shader.GetPath())
        terms = {name: self._surface_term(shader, inputs, time) for name, inputs in SURFACES[surface]}
        notes = []
        if surface in COATS:
            terms["diffuseColor"], coated = self._coat(shader, surface, terms["diffuseColor"], time)
            if not coated:
                del terms["clearcoat"], terms["clearcoatRoughness"]  # no coat: the Material's own (none)
            else:
                notes.append(f"inputs:{COATS[surface][0]} approximated (a clear GGX lobe, F0 0.04, over the base; "
                             "coat_color tints the base)")
        self._check_ignored(shader, definition, {name for _, inputs in SURFACES[surface] for name in inputs}
                            | set(COATS.get(surface, ())), time, notes)
        fields, textures, primvars = {}, {}, {}
        for name, term in terms.items():
            field = PREVIEW_INPUTS.get(name)
            if isinstance(term, NormalMap):
                textures[name] = term.ref
            elif isinstance(term, Texel) and field is None and surface == "UsdPreviewSurface":
                textures[name] = replace(term.ref, channel="rgb")  # UsdPreviewSurface's normal: a tangent-space texture
            elif field is None:
                if isinstance(term, (Texel, Coord, Primvar)):
                    self.warnings.add(where, "shader-input", "a normal not from ND_normalmap is not drawn; the surface's own used")
                continue  # unconnected, or its node could not be evaluated (warned): the surface's own normal
            elif isinstance(term, Const):
                values, colour = list(term.values), field in COLOR_FIELDS
                scalar: object = int(values[0]) if field == "use_specular_workflow" else values[0]  # an integer input
                value = _as_field(field, (values * 3)[:3] if colour and len(values) == 1 else values[:3] if colour else scalar)
                if value is None:
                    self.warnings.add(where, "shader-input", f"the value of {name} is not valid; default used")
                else:
                    fields[field] = value
            elif isinstance(term, Texel) and name in TEXTURABLE_INPUTS:
                scalar = field not in COLOR_FIELDS
                textures[name] = replace(term.ref, channel="r") if scalar and term.ref.channel == "rgb" else term.ref
            elif isinstance(term, Primvar) and name in TEXTURABLE_INPUTS:
                primvars[name] = term.reader
            else:
                self.warnings.add(where, "shader-input", f"{name} takes no texture or primvar here; default used")
        return Material(path=path, textures=textures, primvars=primvars, **fields), self._uv

    @staticmethod
    def _surface_shader(material: UsdShade.Material) -> tuple[UsdShade.Shader, mx.NodeDef] | None:
        """The surface node mapped (SURFACES) on outputs:surface, else on outputs:mtlx:surface, and its definition."""
        for context in ("", "mtlx"):
            output = material.GetSurfaceOutput(context)
            source = _source(output) if output else None
            definition = node_definition(source[0].GetShaderId()) if isinstance(source, tuple) else None
            if definition is not None and definition.getNodeString() in SURFACES:
                return source[0], definition  # type: ignore[index]
        return None

    def _surface_term(self, shader: UsdShade.Shader, inputs: tuple[str, ...], time) -> Term | None:
        """The product of the surface's `inputs` (a normal only when connected)."""
        if inputs == ("normal",) or inputs == ("geometry_normal",):
            inp = shader.GetInput(inputs[0])
            return self._in(shader, inputs[0], time, 0) if inp and isinstance(_source(inp), tuple) else None
        term = self._in(shader, inputs[0], time, 0)
        for name in inputs[1:]:
            term = product(term, self._in(shader, name, time, 0))
        return term

    def _coat(self, shader: UsdShade.Shader, surface: str, diffuse: Term | None, time) -> tuple[Term | None, bool]:
        """The diffuse under a coat, diffuse · mix(1, coat_color, coat), and whether there is one."""
        weight, colour = (self._in(shader, name, time, 0) for name in COATS[surface])
        if isinstance(weight, Const) and weight.values[0] == 0.0:
            return diffuse, False
        tint = total(Const((1.0 - weight.values[0],)), affine(colour, weight.values[0], 0.0)) \
            if isinstance(weight, Const) else None
        return (product(diffuse, tint) if isinstance(tint, Const) else diffuse), True

    def _check_ignored(self, shader: UsdShade.Shader, definition: mx.NodeDef, used: set[str], time,
                       notes: list[str]) -> None:
        """One warning: `notes`, and the surface's inputs away from their defaults that are not drawn."""
        ignored = []
        for inp in shader.GetInputs():
            name = inp.GetBaseName()
            if name in used:
                continue
            source = _source(inp)
            default = definition.getActiveInput(name)
            if isinstance(source, tuple) or default is None:
                ignored.append(name)
                continue
            value = source.Get(time) if isinstance(source, Usd.Attribute) else None
            given, wanted = _floats(value), _floats(mx_value(default.getValue())) if default.hasValueString() else None
            if value is not None and (given is None or wanted is None or not np.allclose(given, wanted)) \
                    and str(value) != default.getValueString():
                ignored.append(name)
        notes = notes + ([f"{', '.join('inputs:' + n for n in ignored)} ignored"] if ignored else [])
        if notes:
            self.warnings.add(shader.GetPath(), "shader-input", "; ".join(notes))

    # -- inputs and nodes ----------------------------------------------------------------------

    def _default(self, shader: UsdShade.Shader, name: str) -> Const:
        definition = node_definition(shader.GetShaderId())
        default = definition.getActiveInput(name) if definition else None
        values = _floats(mx_value(default.getValue())) if default is not None and default.hasValueString() else None
        return Const(values or (0.0,))

    def _in(self, shader: UsdShade.Shader, name: str, time, depth: int) -> Term | None:
        """An input's term: its upstream node's (the input's default, with a warning naming the node,
        where that node cannot be evaluated), else its value, else its definition's default."""
        inp = shader.GetInput(name)
        source = _source(inp) if inp else None
        if isinstance(source, tuple):
            node, output = source
            term = self._node(node, output, time, depth + 1)
            if term is None:
                self.warnings.add(node.GetPath(), "shader", f"{node.GetShaderId() or 'an unknown node'} cannot be "
                                                            f"evaluated; inputs:{name} of {shader.GetPath()} takes its default")
                return self._default(shader, name)
            return term
        value = _floats(source.Get(time)) if isinstance(source, Usd.Attribute) and source.Get(time) is not None else None
        return Const(value) if value is not None else self._default(shader, name)

    def _const(self, shader: UsdShade.Shader, name: str, time, depth: int) -> tuple[float, ...]:
        term = self._in(shader, name, time, depth)
        return term.values if isinstance(term, Const) else self._default(shader, name).values

    def _string(self, shader: UsdShade.Shader, name: str, time, default: str = "") -> str:
        inp = shader.GetInput(name)
        source = _source(inp) if inp else None
        value = source.Get(time) if isinstance(source, Usd.Attribute) else None
        return str(value) if value is not None else default

    def _node(self, node: UsdShade.Shader, output: str, time, depth: int) -> Term | None:
        definition = node_definition(node.GetShaderId())
        handler = self.nodes.get(definition.getNodeString()) if definition else None
        if handler is None or depth > MAX_DEPTH:
            return None
        return handler(node, output, time, depth)

    @staticmethod
    def _output_size(node: UsdShade.Shader, output: str) -> int:
        definition = node_definition(node.GetShaderId())
        out = definition.getActiveOutput(output) if definition else None
        return SIZES.get(out.getType() if out else "", 3)

    def _divide(self, s, o, t, d) -> Term | None:
        divisor = self._in(s, "in2", t, d)
        if not isinstance(divisor, Const) or 0.0 in divisor.values:
            return None
        return affine(self._in(s, "in1", t, d), 1.0 / np.asarray(divisor.values), 0.0)

    def _mix(self, s, o, t, d) -> Term | None:
        """bg · (1 − mix) + fg · mix, with a constant mix and one of fg, bg constant."""
        fg, bg, mix = self._in(s, "fg", t, d), self._in(s, "bg", t, d), self._in(s, "mix", t, d)
        if not isinstance(mix, Const):
            return None
        m = np.asarray(mix.values)
        return total(affine(fg, m, 0.0), affine(bg, 1.0 - m, 0.0))

    @staticmethod
    def _channel(term: Term | None, index: int) -> Term | None:
        if isinstance(term, Const):
            return Const((term.values[min(index, len(term.values) - 1)],))
        if isinstance(term, Texel) and term.ref.channel == "rgb" and 0 <= index < 4:
            return Texel(replace(term.ref, channel=CHANNELS[index]), 1)
        return None

    def _separate(self, s, o, t, d) -> Term | None:
        return self._channel(self._in(s, "in", t, d), "rgbaxyzw".index(o[-1]) % 4 if o[-1:] in "rgbaxyzw" else 0)

    def _convert(self, s, o, t, d) -> Term | None:
        term, size = self._in(s, "in", t, d), self._output_size(s, o)
        if isinstance(term, Const):
            values = term.values * size if len(term.values) == 1 else (term.values + (1.0,))[:size]
            return Const(tuple(values[:size]))
        if isinstance(term, Texel):
            return Texel(term.ref, size)
        return None

    def _primvar(self, s, name_input: str, o, t, d) -> Term | None:
        """geompropvalue (geomprop, default) / UsdPrimvarReader (varname, fallback): a vector2 is
        texture coordinates, anything else a primvar reader."""
        name = self._string(s, name_input, t)
        if self._output_size(s, o) == 2:
            return Coord(name or UV0)
        return Primvar(PrimvarInput(primvar=name, fallback=self._const(s, "default" if name_input == "geomprop" else "fallback", t, d)))

    def _texcoord(self, s, o, t, d) -> Term | None:
        """Index 0 reads primvar st, index k stk."""
        index = int(self._const(s, "index", t, d)[0])
        return Coord(UV0 if index == 0 else f"{UV0}{index}")

    def _coordinates(self, s, name: str, t, d) -> Coord | None:
        """A node's texture coordinate input: what feeds it, else primvar st."""
        inp = s.GetInput(name)
        term = self._in(s, name, t, d) if inp and isinstance(_source(inp), tuple) else Coord(UV0)
        return term if isinstance(term, Coord) else None

    def _transform2d(self, s, o, t, d) -> Term | None:
        """UsdTransform2d: st' = R(rotation) (scale ∘ st) + translation."""
        rows = st_transform(self._const(s, "rotation", t, d)[0], self._const(s, "scale", t, d)[:2],
                            self._const(s, "translation", t, d)[:2])
        return mapped(self._coordinates(s, "in", t, d), np.vstack([np.array(rows), [0, 0, 1]]))

    def _rotate2d(self, s, o, t, d) -> Term | None:
        """rotate2d: (x, y) -> (x cos a + y sin a, −x sin a + y cos a), a in degrees."""
        return mapped(self._in(s, "in", t, d), rotation(self._const(s, "amount", t, d)[0]))

    def _place2d(self, s, o, t, d) -> Term | None:
        """place2d, as MaterialX's graph: operationorder 0 (SRT) ((st − pivot) / scale rotated −
        offset) + pivot, 1 (TRS) ((st − pivot − offset) rotated) / scale + pivot."""
        pivot, offset = (np.asarray(self._const(s, name, t, d)[:2]) for name in ("pivot", "offset"))
        scale = np.asarray(self._const(s, "scale", t, d)[:2])
        if 0.0 in scale:
            return None
        inverse_scale, turn = np.diag([*(1.0 / scale), 1.0]), rotation(self._const(s, "rotate", t, d)[0])
        if int(self._const(s, "operationorder", t, d)[0]) == 0:
            matrix = translation(pivot - offset) @ turn @ inverse_scale @ translation(-pivot)
        else:
            matrix = translation(pivot) @ inverse_scale @ turn @ translation(-pivot - offset)
        return mapped(self._coordinates(s, "texcoord", t, d), matrix)

    def _normalmap(self, s, o, t, d) -> Term | None:
        """n = (2 · in − 1) · (scale, scale, 1)."""
        texel = self._in(s, "in", t, d)
        scale = self._const(s, "scale", t, d)
        sx, sy = (scale[0], scale[0]) if len(scale) == 1 else scale[:2]
        mapped = affine(texel, (2 * sx, 2 * sy, 2.0), (-sx, -sy, -1.0)) if isinstance(texel, Texel) else None
        return NormalMap(replace(mapped.ref, channel="rgb")) if isinstance(mapped, Texel) else None

    def _image(self, s, o, t, d) -> Term | None:
        """image / tiledimage (st · uvtiling − uvoffset) / UsdUVTexture (scale, bias, its outputs)."""
        category = node_definition(s.GetShaderId()).getNodeString()  # type: ignore[union-attr]
        uv_texture = category == "UsdUVTexture"
        size = 4 if o == "rgba" else 1 if o in CHANNELS else self._output_size(s, o)
        coord: Term | None = self._coordinates(s, "st" if uv_texture else "texcoord", t, d)
        if category == "tiledimage":
            coord = affine(coord, self._const(s, "uvtiling", t, d), -np.asarray(self._const(s, "uvoffset", t, d)))
        if not isinstance(coord, Coord):
            return None
        where = str(s.GetPath())
        file_input = s.GetInput("file")
        source = _source(file_input) if file_input else None
        file = asset_attribute_path(source, t) if isinstance(source, Usd.Attribute) else None
        file = self.textures.check(file, where) if file else None
        if file is None:
            fallback = self._in(s, "fallback" if uv_texture else "default", t, d)
            return self._channel(fallback, CHANNELS.index(o)) if uv_texture and o in CHANNELS else fallback
        self._uv = self._uv or coord.primvar
        if coord.primvar != self._uv:
            self.warnings.add(where, "primvar", f"texture coordinates {coord.primvar} differ from {self._uv}; {self._uv} read")
        wraps = [ADDRESS_MODES.get(self._string(s, name, t, "periodic"), "repeat")
                 for name in (("wrapS", "wrapT") if uv_texture else ("uaddressmode", "vaddressmode"))]
        color_space = self._string(s, "sourceColorSpace", t, "") if uv_texture else ""
        ref = TextureRef(file=file, color_space=color_space if color_space in ("sRGB", "raw") else _color_space(
            source, where, self.warnings), wrap_s=wraps[0], wrap_t=wraps[1], st_transform=coord.rows,
            channel=o if uv_texture and o in CHANNELS else "rgb")
        if uv_texture:
            ref = replace(ref, scale=vec4(self._const(s, "scale", t, d)), bias=vec4(self._const(s, "bias", t, d)))
        return Texel(ref, size)
