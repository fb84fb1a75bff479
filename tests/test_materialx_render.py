"""MaterialX materials drawn, checked by value: each generated network, in both forms (USD shader
prims and a referenced `.mtlx` document), reads as the same Material (to 6 decimals) as the
UsdPreviewSurface it stands for, and its frame agrees with that material's within 1e-3 (lit by a
DistantLight at an angle, so diffuse, metallic, roughness, IOR, emission, opacity and normal show)."""

from __future__ import annotations

import dataclasses

import numpy as np
import OpenImageIO as oiio
import pytest
from pxr import Gf, Sdf, UsdGeom, UsdShade

from renderer.options import RenderOptions
from renderer.scene import open_scene
from tests.conftest import save_failure_images
from tests.mtlx_builders import Link, Network, mtlx_document, usd_network
from tests.usd_builders import bind, camera, distant_light, new_stage, preview_material

pytestmark = pytest.mark.gl

LIT = RenderOptions(width=160, height=90, reflections="none", fallback_light="none", msaa=1)
TOLERANCE = 1e-3  # largest difference of a frame's channel from the UsdPreviewSurface frame's
COLUMNS = [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (1.0, 1.0, 1.0)]
# tangent-space normals (x, y, z) of four columns, stored as n · 0.5 + 0.5
NORMALS = [(0.0, 0.0, 1.0), (0.6, 0.0, 0.8), (0.0, 0.6, 0.8), (-0.6, 0.0, 0.8)]

STANDARD = "ND_standard_surface_surfaceshader"
OPEN_PBR = "ND_open_pbr_surface_surfaceshader"
PREVIEW = "ND_UsdPreviewSurface_surfaceshader"
CONSTANT_PREVIEW = {"diffuseColor": (0.4, 0.2, 0.1), "metallic": 0.25, "roughness": 0.4, "ior": 1.8,
                    "emissiveColor": (0.0, 0.1, 0.2), "opacity": 0.75}
IMAGE = ("ND_image_color3", {"file": "columns.png", "texcoord": Link("uv")})
UV = ("ND_texcoord_vector2", {"index": 0})

# name -> (MaterialX network, the UsdPreviewSurface: constants, and textures by input)
CASES = {
    "standard_surface constants": (
        Network(STANDARD, {"base": 0.5, "base_color": (0.8, 0.4, 0.2), "metalness": 0.25, "specular_roughness": 0.4,
                           "specular_IOR": 1.8, "emission": 0.5, "emission_color": (0.0, 0.2, 0.4),
                           "opacity": (0.75, 0.75, 0.75)}),
        (CONSTANT_PREVIEW, {})),
    "open_pbr_surface constants": (
        Network(OPEN_PBR, {"base_weight": 0.5, "base_color": (0.8, 0.4, 0.2), "base_metalness": 0.25,
                           "specular_roughness": 0.4, "specular_ior": 1.8, "emission_luminance": 0.5,
                           "emission_color": (0.0, 0.2, 0.4), "geometry_opacity": 0.75}),
        (CONSTANT_PREVIEW, {})),
    "UsdPreviewSurface node constants": (Network(PREVIEW, dict(CONSTANT_PREVIEW)), (CONSTANT_PREVIEW, {})),
    "standard_surface textured": (
        Network(STANDARD, {"base_color": Link("half"), "specular_roughness": Link("green"), "metalness": 0.5}, {
            "uv": UV, "image": IMAGE,
            "half": ("ND_multiply_color3FA", {"in1": Link("image"), "in2": 0.5}),
            "green": ("ND_extract_color3", {"in": Link("image"), "index": 1})}),
        ({"metallic": 0.5, "ior": 1.5}, {"diffuseColor": {"scale": (0.5, 0.5, 0.5, 1.0)}, "roughness": {"output": "g"}})),
    "open_pbr_surface coated": (
        Network(OPEN_PBR, {"base_color": (0.2, 0.4, 0.8), "coat_weight": 0.75, "coat_roughness": 0.2,
                           "specular_roughness": 0.6}),
        ({"diffuseColor": (0.2, 0.4, 0.8), "clearcoat": 0.75, "clearcoatRoughness": 0.2, "roughness": 0.6}, {})),
    "open_pbr_surface tiled, normal-mapped": (
        Network(OPEN_PBR, {"base_color": Link("tiled"), "geometry_normal": Link("bump"), "specular_roughness": 0.3}, {
            "uv": UV,
            "tiled": ("ND_tiledimage_color3", {"file": "columns.png", "texcoord": Link("uv"), "uvtiling": (2.0, 1.0),
                                               "uvoffset": (0.25, 0.0)}),
            "normals": ("ND_image_vector3", {"file": "normals.png", "texcoord": Link("uv")}),
            "bump": ("ND_normalmap_float", {"in": Link("normals"), "scale": 0.5})}),
        ({"roughness": 0.3, "ior": 1.5, "diffuseColor": (0.8, 0.8, 0.8)},
         {"diffuseColor": {"transform": ((2.0, 1.0), (-0.25, 0.0))},
          "normal": {"file": "normals.png", "scale": (1.0, 1.0, 2.0, 1.0), "bias": (-0.5, -0.5, -1.0, 0.0)}})),
    # place2d (scale s, rotate a, offset o, SRT) is UsdTransform2d (scale 1/s, rotation −a, translation −o)
    "standard_surface place2d": (
        Network(STANDARD, {"base_color": Link("image")}, {
            "uv": UV, "image": ("ND_image_color3", {"file": "columns.png", "texcoord": Link("placed")}),
            "placed": ("ND_place2d_vector2", {"texcoord": Link("uv"), "scale": (0.5, 2.0), "rotate": 30.0,
                                              "offset": (0.25, 0.125)})}),
        ({"roughness": 0.2, "ior": 1.5},
         {"diffuseColor": {"transform": ((2.0, 0.5), (-0.25, -0.125), -30.0)}})),
    "UsdPreviewSurface node normal-mapped": (
        Network(PREVIEW, {"normal": Link("normals", "rgb"), "roughness": 0.3}, {
            "normals": ("ND_UsdUVTexture", {"file": "normals.png", "scale": (2.0, 2.0, 2.0, 1.0),
                                            "bias": (-1.0, -1.0, -1.0, 0.0)})}),
        ({"roughness": 0.3}, {"normal": {"file": "normals.png", "scale": (2.0, 2.0, 2.0, 1.0), "bias": (-1.0, -1.0, -1.0, 0.0)}})),
    "UsdPreviewSurface node textured, primvar": (
        Network(PREVIEW, {"diffuseColor": Link("texture", "rgb"), "metallic": Link("metal"), "roughness": 0.2}, {
            "reader": ("ND_UsdPrimvarReader_vector2", {"varname": "st"}),
            "texture": ("ND_UsdUVTexture", {"file": "columns.png", "st": Link("reader"), "scale": (0.5, 1.0, 1.0, 1.0)}),
            "metal": ("ND_geompropvalue_float", {"geomprop": "metal"})}),
        ({"roughness": 0.2}, {"diffuseColor": {"scale": (0.5, 1.0, 1.0, 1.0)}, "metallic": {"primvar": "metal"}})),
}


def write_texture(path, texels) -> None:
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(len(texels), 1, 3, "uint8"))
    out.write_image(np.array([texels], np.float32))
    out.close()


def lit_strip(stage) -> UsdGeom.Mesh:
    """Two unit squares (x in [-1, 1]) facing the camera, st = ((x + 1) / 2, y + 0.5), a constant
    primvar `metal` = 0.8, lit at an angle."""
    mesh = UsdGeom.Mesh.Define(stage, "/World/Strip")
    mesh.CreatePointsAttr([(x, y, 0.0) for y in (-0.5, 0.5) for x in (-1.0, 0.0, 1.0)])
    mesh.CreateFaceVertexCountsAttr([4, 4])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 4, 3, 1, 2, 5, 4])
    primvars = UsdGeom.PrimvarsAPI(mesh)
    primvars.CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex).Set(
        [Gf.Vec2f(i / 2.0, row) for row in (0, 1) for i in range(3)])
    primvars.CreatePrimvar("metal", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.constant).Set([0.8])
    camera(stage, "/World/Camera", (0.0, 0.0, 4.0))
    distant_light(stage, "/World/Sun", (-35.0, 25.0, 0.0), intensity=2.0)
    return mesh


def preview_network(stage, path: str, constants: dict, textures: dict) -> UsdShade.Material:
    """UsdPreviewSurface with `constants`, and per input a raw UsdUVTexture (file, scale, bias,
    output, a UsdTransform2d (scale, translation, rotation) on st) or a UsdPrimvarReader_float (primvar)."""
    material = preview_material(stage, path, **constants)
    surface = UsdShade.Shader(stage.GetPrimAtPath(f"{path}/Surface"))
    for name, spec in textures.items():
        kind = Sdf.ValueTypeNames.Color3f if name in ("diffuseColor", "emissiveColor") else Sdf.ValueTypeNames.Float
        if "primvar" in spec:
            reader = UsdShade.Shader.Define(stage, f"{path}/{name}Reader")
            reader.CreateIdAttr("UsdPrimvarReader_float")
            reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set(spec["primvar"])
            surface.CreateInput(name, kind).ConnectToSource(reader.CreateOutput("result", Sdf.ValueTypeNames.Float))
            continue
        texture = UsdShade.Shader.Define(stage, f"{path}/{name}Texture")
        texture.CreateIdAttr("UsdUVTexture")
        texture.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(spec.get("file", "columns.png"))
        texture.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("raw")
        for key in ("scale", "bias"):
            if key in spec:
                texture.CreateInput(key, Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(*spec[key]))
        if "transform" in spec:
            transform = UsdShade.Shader.Define(stage, f"{path}/{name}Transform")
            transform.CreateIdAttr("UsdTransform2d")
            transform.CreateInput("scale", Sdf.ValueTypeNames.Float2).Set(Gf.Vec2f(*spec["transform"][0]))
            transform.CreateInput("translation", Sdf.ValueTypeNames.Float2).Set(Gf.Vec2f(*spec["transform"][1]))
            if len(spec["transform"]) > 2:
                transform.CreateInput("rotation", Sdf.ValueTypeNames.Float).Set(spec["transform"][2])
            texture.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(
                transform.CreateOutput("result", Sdf.ValueTypeNames.Float2))
        output = spec.get("output", "rgb")
        value_type = Sdf.ValueTypeNames.Float3 if output == "rgb" else Sdf.ValueTypeNames.Float
        surface.CreateInput(name, Sdf.ValueTypeNames.Normal3f if name == "normal" else kind).ConnectToSource(
            texture.CreateOutput(output, value_type))
    return material


def write_scene(tmp_path, name: str, form: str, case: str) -> str:
    """The strip with the case's material in `form`: "preview" (UsdPreviewSurface), "usd" (MaterialX
    shader prims) or "mtlx" (a document the layer references under /World/Looks)."""
    write_texture(tmp_path / "columns.png", COLUMNS)
    write_texture(tmp_path / "normals.png", [tuple(0.5 * c + 0.5 for c in n) for n in NORMALS])
    network, (constants, textures) = CASES[case]
    path = tmp_path / f"{name}.usda"
    stage = new_stage(path)
    mesh = lit_strip(stage)
    if form == "preview":
        material = preview_network(stage, "/World/Looks/Look", constants, textures)
    elif form == "usd":
        material = usd_network(stage, "/World/Looks/Look", network, color_space="lin_rec709")
    else:
        mtlx_document(tmp_path / f"{name}.mtlx", {"Look": network}, color_space="lin_rec709")
        looks = stage.DefinePrim("/World/Looks")
        looks.GetReferences().AddReference(f"./{name}.mtlx", "/MaterialX/Materials")
        # the material is not there while the document is not composed: bound by path
        UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).GetDirectBindingRel().SetTargets(["/World/Looks/Look"])
        material = None
    if material is not None:
        bind(mesh, material)
    stage.Save()
    return str(path)


def rounded(value):
    """A Material's values to 6 decimals (USD stores floats in 32 bits, the definitions' defaults too)."""
    if dataclasses.is_dataclass(value):
        return tuple(rounded(getattr(value, f.name)) for f in dataclasses.fields(value))
    if isinstance(value, dict):
        return {key: rounded(item) for key, item in value.items()}
    if isinstance(value, (tuple, list)):
        return tuple(rounded(item) for item in value)
    return round(value, 6) if isinstance(value, float) else value


def read_material(path: str):
    scene = open_scene(path)
    (item,) = scene.evaluate().items
    return rounded(dataclasses.replace(item.material, path="")), scene.info()["warnings"]


@pytest.mark.parametrize("form", ["usd", "mtlx"])
@pytest.mark.parametrize("case", sorted(CASES))
def test_materialx_matches_its_usd_preview_surface(engine, tmp_path, case, form):
    expected_path = write_scene(tmp_path, "preview", "preview", case)
    path = write_scene(tmp_path, "materialx", form, case)
    material, warnings = read_material(path)
    expected, _ = read_material(expected_path)
    assert [w for w in warnings if "approximated" not in w["detail"]] == []  # a coat is, as a clearcoat is
    assert material == expected
    result, reference = engine.render(path, LIT).image, engine.render(expected_path, LIT).image
    assert reference[..., :3].max() > 0.05, "the reference frame is dark"
    difference = float(np.abs(result - reference).max())
    if difference > TOLERANCE:
        folder = save_failure_images(f"materialx-{case.replace(' ', '-').replace(',', '')}-{form}", result, reference)
        pytest.fail(f"{case} ({form}) differs from its UsdPreviewSurface by {difference:.4f}; images in {folder}")
