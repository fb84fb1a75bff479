"""MaterialX networks for tests, written in either of the two forms users bring: USD shader prims
(`info:id` ND_*, the material's outputs:mtlx:surface) or a `.mtlx` document that a layer references.

A network is a surface node definition with its inputs, and named nodes feeding it:

    Network("ND_standard_surface_surfaceshader", {"base": 0.5, "base_color": Link("tex")},
            {"tex": ("ND_image_color3", {"file": "columns.png"})})

Values are Python numbers, tuples or strings; input types come from the node definitions
MaterialX ships."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import MaterialX as mx
from pxr import Gf, Sdf, Usd, UsdShade

from renderer.scene.materialx import SDF_TYPES, node_definition


@dataclass(frozen=True)
class Link:
    """A connection to the node `node`'s output `output`."""

    node: str
    output: str = "out"


@dataclass
class Network:
    surface: str  # the surface node definition, e.g. ND_open_pbr_surface_surfaceshader
    inputs: dict[str, object]
    nodes: dict[str, tuple[str, dict[str, object]]] = field(default_factory=dict)  # name -> (definition, inputs)


def _input_type(definition: str, name: str) -> str:
    nodedef = node_definition(definition)
    assert nodedef is not None, definition
    inp = nodedef.getActiveInput(name)
    assert inp is not None, f"{definition} has no input {name}"
    return inp.getType()


def _output_type(definition: str, output: str) -> str:
    nodedef = node_definition(definition)
    out = nodedef.getActiveOutput(output) if nodedef else None
    return out.getType() if out else "color3"


def _usd_value(mx_type: str, value):
    if mx_type == "filename":
        return Sdf.AssetPath(str(value))
    if isinstance(value, tuple):
        return {2: Gf.Vec2f, 3: Gf.Vec3f, 4: Gf.Vec4f}[len(value)](*value)
    if mx_type == "integer":
        return int(value)
    return float(value) if isinstance(value, (int, float)) else value


def usd_network(stage: Usd.Stage, path: str, network: Network, color_space: str = "") -> UsdShade.Material:
    """The network as USD shader prims under the Material `path` (its nodes beside the surface)."""
    material = UsdShade.Material.Define(stage, path)
    shaders = {}
    for name, (definition, _) in [("Surface", (network.surface, {})), *network.nodes.items()]:
        shader = UsdShade.Shader.Define(stage, f"{path}/{name}")
        shader.CreateIdAttr(definition)
        shaders[name] = shader
    for name, (definition, inputs) in [("Surface", (network.surface, network.inputs)), *network.nodes.items()]:
        for input_name, value in inputs.items():
            mx_type = _input_type(definition, input_name)
            inp = shaders[name].CreateInput(input_name, SDF_TYPES.get(mx_type, Sdf.ValueTypeNames.Token))
            if isinstance(value, Link):
                upstream = network.nodes[value.node][0]
                inp.ConnectToSource(shaders[value.node].CreateOutput(
                    value.output, SDF_TYPES.get(_output_type(upstream, value.output), Sdf.ValueTypeNames.Token)))
            else:
                inp.Set(_usd_value(mx_type, value))
                if mx_type == "filename" and color_space:
                    inp.GetAttr().SetColorSpace(color_space)
    material.CreateSurfaceOutput("mtlx").ConnectToSource(shaders["Surface"].CreateOutput("surface", Sdf.ValueTypeNames.Token))
    return material


def mtlx_document(path: Path, materials: dict[str, Network], color_space: str = "") -> Path:
    """A .mtlx document of `materials` (name -> network): each one's nodes in a nodegraph
    `<name>_graph` whose outputs the surface reads, as documents exported by DCCs are laid out."""
    doc = mx.createDocument()
    for material_name, network in materials.items():
        graph = doc.addNodeGraph(f"{material_name}_graph") if network.nodes else None
        nodes = {}
        for name, (definition, _) in network.nodes.items():
            nodedef = node_definition(definition)
            nodes[name] = graph.addNode(nodedef.getNodeString(), name, nodedef.getType())
            nodes[name].setNodeDefString(definition)
        surface_def = node_definition(network.surface)
        surface = doc.addNode(surface_def.getNodeString(), f"{material_name}_surface", "surfaceshader")
        surface.setNodeDefString(network.surface)
        targets = [(surface, network.surface, network.inputs, True)]
        targets += [(nodes[name], definition, inputs, False) for name, (definition, inputs) in network.nodes.items()]
        for node, definition, inputs, top in targets:
            for input_name, value in inputs.items():
                mx_type = _input_type(definition, input_name)
                inp = node.addInput(input_name, mx_type)
                if isinstance(value, Link) and top:
                    out_name = f"{value.node}_{value.output}"
                    if graph.getOutput(out_name) is None:
                        upstream = network.nodes[value.node][0]
                        out = graph.addOutput(out_name, _output_type(upstream, value.output))
                        out.setNodeName(value.node)
                        if value.output != "out":
                            out.setOutputString(value.output)
                    inp.setNodeGraphString(graph.getName())
                    inp.setOutputString(out_name)
                elif isinstance(value, Link):
                    inp.setNodeName(value.node)
                    if value.output != "out":
                        inp.setOutputString(value.output)
                else:
                    inp.setValueString(", ".join(str(v) for v in value) if isinstance(value, tuple) else str(value))
                    if mx_type == "filename" and color_space:
                        inp.setColorSpace(color_space)
        material = doc.addMaterialNode(material_name)
        material.addInput("surfaceshader", "surfaceshader").setNodeName(surface.getName())
    mx.writeToXmlFile(doc, str(path))
    return path
