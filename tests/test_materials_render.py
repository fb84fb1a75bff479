"""SPEC §2's UsdPreviewSurface row drawn, checked by value: generated scenes of emissive (unlit)
surfaces, so each pixel is the input's value exactly."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Sdf, UsdGeom, UsdLux, UsdShade

from renderer.options import RenderOptions
from renderer.scene import open_scene
from tests.conftest import save_failure_images
from tests.usd_builders import bind, camera, distant_light, dome_light, new_stage, preview_material, quad

pytestmark = pytest.mark.gl

UNLIT = RenderOptions(width=160, height=90, reflections="sky", fallback_light="none", msaa=1)


def strip(stage, path: str, faces: int = 3) -> UsdGeom.Mesh:
    """`faces` unit squares side by side along x, centred on the origin, facing +Z."""
    x0 = -faces / 2.0
    points = [(x0 + i, y, 0.0) for y in (-0.5, 0.5) for i in range(faces + 1)]
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr(points)
    mesh.CreateFaceVertexCountsAttr([4] * faces)
    mesh.CreateFaceVertexIndicesAttr([k for i in range(faces) for k in (i, i + 1, faces + 2 + i, faces + 1 + i)])
    return mesh


def emissive(stage, path: str, colour) -> UsdShade.Material:
    return preview_material(stage, path, diffuseColor=(0.0, 0.0, 0.0), emissiveColor=colour, ior=1.0)


def face_colours(image: np.ndarray, faces: int = 3) -> list[np.ndarray]:
    """The pixel at each face's centre of a strip seen by camera_on_strip()."""
    width, height = image.shape[1], image.shape[0]
    # camera 4 units away, focal 35, aperture 36: a world unit spans 35 / 36 / 4 * width pixels
    per_unit = 35.0 / 36.0 / 4.0 * width
    return [image[height // 2, int(width / 2 + (i - (faces - 1) / 2) * per_unit), :3] for i in range(faces)]


def camera_on_strip(stage) -> None:
    camera(stage, "/World/Camera", (0.0, 0.0, 4.0))


def test_geom_subsets_bind_their_materials_to_their_faces(engine, tmp_path):
    stage = new_stage(tmp_path / "subsets.usda")
    mesh = strip(stage, "/World/Strip")
    bind(mesh, emissive(stage, "/World/Red", (1.0, 0.0, 0.0)))
    binding = UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim())
    green = binding.CreateMaterialBindSubset("Green", [2], UsdGeom.Tokens.face)
    blue = binding.CreateMaterialBindSubset("Blue", [0], UsdGeom.Tokens.face)
    bind(green, emissive(stage, "/World/Green", (0.0, 1.0, 0.0)))
    bind(blue, emissive(stage, "/World/Blue", (0.0, 0.0, 1.0)))
    camera_on_strip(stage)
    stage.Save()
    path = str(tmp_path / "subsets.usda")
    colours = face_colours(engine.render(path, UNLIT).image)
    assert np.array_equal(np.array(colours), [(0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)])
    scene = open_scene(path)
    items = {item.path: item for item in scene.evaluate().items}
    assert set(items) == {"/World/Strip", "/World/Strip/Green", "/World/Strip/Blue"}
    assert not scene.info()["warnings"]
    geometries = scene.evaluate().geometries
    assert [geometries[items[p].geometry_key].triangle_count for p in sorted(items)] == [2, 2, 2]


def reader_material(stage, path: str, kind: str, primvar: str, fallback=None, input_name: str = "emissiveColor"):
    """Emission (or another input) read from `primvar` by a UsdPrimvarReader_<kind>."""
    material = emissive(stage, path, (0.0, 0.0, 0.0))
    reader = UsdShade.Shader.Define(stage, f"{path}/Reader")
    reader.CreateIdAttr(f"UsdPrimvarReader_{kind}")
    reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set(primvar)
    value_type = {"float": Sdf.ValueTypeNames.Float, "float3": Sdf.ValueTypeNames.Float3}[kind]
    if fallback is not None:
        reader.CreateInput("fallback", value_type).Set(Gf.Vec3f(*fallback) if kind == "float3" else fallback)
    output = reader.CreateOutput("result", value_type)
    surface = UsdShade.Shader(stage.GetPrimAtPath(f"{path}/Surface"))
    surface.CreateInput(input_name, Sdf.ValueTypeNames.Color3f).ConnectToSource(output)
    return material


COLUMNS = [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (1.0, 1.0, 0.0)]
FACES = COLUMNS[:3]


@pytest.mark.parametrize("interpolation, values, expected", [
    ("constant", [(0.25, 0.5, 1.0)], [(0.25, 0.5, 1.0)] * 3),
    ("uniform", FACES, FACES),
    # points: the bottom row's four columns, then the top row's; a face's centre is the mean of its two
    # diagonal corners' colours
    ("vertex", COLUMNS * 2, [np.mean(COLUMNS[i:i + 2], axis=0) for i in range(3)]),
    ("varying", COLUMNS * 2, [np.mean(COLUMNS[i:i + 2], axis=0) for i in range(3)]),
    ("faceVarying", [c for c in FACES for _ in range(4)], FACES),
])
def test_a_primvar_reader_feeds_its_input_at_every_interpolation(engine, tmp_path, interpolation, values, expected):
    stage = new_stage(tmp_path / "reader.usda")
    mesh = strip(stage, "/World/Strip")
    bind(mesh, reader_material(stage, "/World/Tinted", "float3", "tint", fallback=(0.5, 0.5, 0.5)))
    primvar = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("tint", Sdf.ValueTypeNames.Color3fArray, interpolation)
    primvar.Set([Gf.Vec3f(*c) for c in values])
    camera_on_strip(stage)
    stage.Save()
    colours = face_colours(engine.render(str(tmp_path / "reader.usda"), UNLIT).image)
    assert np.allclose(colours, expected, atol=0.03), colours


def test_a_primvar_reader_without_its_primvar_reads_its_fallback(engine, tmp_path):
    stage = new_stage(tmp_path / "fallback.usda")
    mesh = strip(stage, "/World/Strip")
    bind(mesh, reader_material(stage, "/World/Tinted", "float3", "absent", fallback=(0.25, 0.5, 0.75)))
    other = strip(stage, "/World/Other")
    UsdGeom.XformCommonAPI(other).SetTranslate(Gf.Vec3d(0.0, 2.0, 0.0))
    bind(other, reader_material(stage, "/World/Grey", "float", "absent", fallback=0.5))
    camera_on_strip(stage)
    stage.Save()
    path = str(tmp_path / "fallback.usda")
    assert np.allclose(face_colours(engine.render(path, UNLIT).image), [(0.25, 0.5, 0.75)] * 3)
    materials = {item.path: item.material for item in open_scene(path).evaluate().items}
    assert materials["/World/Other"].emissive == (0.5, 0.5, 0.5)  # a float's fallback in all three


def test_display_color_through_a_reader_is_the_diffuse(tmp_path):
    stage = new_stage(tmp_path / "display.usda")
    mesh = strip(stage, "/World/Strip")
    bind(mesh, reader_material(stage, "/World/Shown", "float3", "displayColor", input_name="diffuseColor"))
    mesh.CreateDisplayColorAttr([Gf.Vec3f(0.1, 0.2, 0.3)])
    stage.Save()
    scene = open_scene(str(tmp_path / "display.usda"))
    (item,) = scene.evaluate().items
    assert item.material.diffuse == pytest.approx((0.1, 0.2, 0.3)) and item.material.vertex_input is None
    assert not scene.info()["warnings"]


def test_a_cutout_covers_where_opacity_reaches_its_threshold(engine, tmp_path):
    """opacityThreshold 0.5 over per-face opacities 0.3, 0.5, 0.7: coverage 0, 1, 1, unblended."""
    stage = new_stage(tmp_path / "cutout.usda")
    mesh = strip(stage, "/World/Strip")
    material = reader_material(stage, "/World/Cut", "float", "coverage", input_name="opacity")
    surface = UsdShade.Shader(stage.GetPrimAtPath("/World/Cut/Surface"))
    surface.CreateInput("emissiveColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(1.0, 0.5, 0.25))
    surface.CreateInput("opacityThreshold", Sdf.ValueTypeNames.Float).Set(0.5)
    bind(mesh, material)
    UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("coverage", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.uniform).Set([0.3, 0.5, 0.7])
    camera_on_strip(stage)
    stage.Save()
    path = str(tmp_path / "cutout.usda")
    # the black sky where uncovered; the full emission (not times its opacity) where covered
    colours = face_colours(engine.render(path, UNLIT).image)
    assert np.array_equal(np.array(colours), [(0.0, 0.0, 0.0), (1.0, 0.5, 0.25), (1.0, 0.5, 0.25)])
    assert not open_scene(path).info()["warnings"]


def columns_texture(tmp_path) -> str:
    """A 4 x 1 image of texels red, green, blue, white (s = 0.125, 0.375, 0.625, 0.875 at their centres)."""
    import OpenImageIO as oiio

    texels = np.array([[(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 1)]], np.float32)
    image = str(tmp_path / "columns.png")
    out = oiio.ImageOutput.create(image)
    out.open(image, oiio.ImageSpec(4, 1, 3, "uint8"))
    out.write_image(texels)
    out.close()
    return image


def textured_strip(stage, file: str = "./columns.png", **inputs) -> UsdShade.Shader:
    """A two-face strip (x in [-1, 1]: st = (x + 1, y + 0.5)) whose emission is a raw UsdUVTexture
    of `file` with `inputs` (token or float4 values); its surface and texture under /World/Tex."""
    mesh = strip(stage, "/World/Strip", faces=2)
    UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex).Set(
        [Gf.Vec2f(i, row) for row in (0, 1) for i in range(3)])
    emissive(stage, "/World/Tex", (0.0, 0.0, 0.0))
    texture = UsdShade.Shader.Define(stage, "/World/Tex/Columns")
    texture.CreateIdAttr("UsdUVTexture")
    texture.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(file)
    texture.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("raw")
    for name, value in inputs.items():
        if isinstance(value, str):
            texture.CreateInput(name, Sdf.ValueTypeNames.Token).Set(value)
        else:
            texture.CreateInput(name, Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(*value))
    surface = UsdShade.Shader(stage.GetPrimAtPath("/World/Tex/Surface"))
    surface.CreateInput("emissiveColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(
        texture.CreateOutput("rgb", Sdf.ValueTypeNames.Float3))
    bind(mesh, UsdShade.Material(stage.GetPrimAtPath("/World/Tex")))
    camera_on_strip(stage)
    return texture


def strip_pixel(image: np.ndarray, s: float) -> np.ndarray:
    """The colour at st = (s, 0.5) of textured_strip() seen by camera_on_strip()."""
    width, height = image.shape[1], image.shape[0]
    per_unit = 35.0 / 36.0 / 4.0 * width
    return image[height // 2, int(round(width / 2 + (s - 1.0) * per_unit)), :3]


@pytest.mark.parametrize("wrap, expected", [
    ("repeat", (1.0, 0.0, 0.0)),  # s 1.125 -> 0.125: the first texel
    ("mirror", (1.0, 1.0, 1.0)),  # s 1.125 -> 0.875: the last
    ("clamp", (1.0, 1.0, 1.0)),  # the edge texel
    ("black", (0.0, 0.0, 0.0)),
])
def test_wrap_modes_past_the_texture(engine, tmp_path, wrap, expected):
    columns_texture(tmp_path)
    stage = new_stage(tmp_path / "wrap.usda")
    textured_strip(stage, wrapS=wrap)
    stage.Save()
    path = str(tmp_path / "wrap.usda")
    result = engine.render(path, UNLIT).image
    inside, past = strip_pixel(result, 0.375), strip_pixel(result, 1.125)  # s 0.375: the second texel
    # within a pixel of the texel centres: bilinear filtering mixes in at most 0.15 of a neighbour
    assert np.allclose(inside, (0.0, 1.0, 0.0), atol=0.15) and np.allclose(past, expected, atol=0.15), (inside, past)
    assert not open_scene(path).info()["warnings"]


@pytest.mark.parametrize("rotation, scale, translation, expected", [
    # s' = 0.5 * 0.375 + 0.4375 = 0.625: blue (translating first would give 0.406: green)
    (0.0, (0.5, 1.0), (0.4375, 0.0), (0.0, 0.0, 1.0)),
    # scale (0.375, 0.25), rotate 90 degrees -> (-0.25, 0.375), translate -> s' 0.125: red (rotating
    # before scaling would give s' -0.125 -> 0.875: white)
    (90.0, (1.0, 0.5), (0.375, 0.0), (1.0, 0.0, 0.0)),
])
def test_a_transform2d_on_st_moves_the_texels(engine, tmp_path, rotation, scale, translation, expected):
    """st' = R(rotation) (scale * st) + translation between the primvar reader and the texture, at st (0.375, 0.5)."""
    columns_texture(tmp_path)
    stage = new_stage(tmp_path / "transform.usda")
    texture = textured_strip(stage)
    reader = UsdShade.Shader.Define(stage, "/World/Tex/Reader")
    reader.CreateIdAttr("UsdPrimvarReader_float2")
    reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
    transform = UsdShade.Shader.Define(stage, "/World/Tex/Transform")
    transform.CreateIdAttr("UsdTransform2d")
    transform.CreateInput("in", Sdf.ValueTypeNames.Float2).ConnectToSource(reader.CreateOutput("result", Sdf.ValueTypeNames.Float2))
    transform.CreateInput("rotation", Sdf.ValueTypeNames.Float).Set(rotation)
    transform.CreateInput("scale", Sdf.ValueTypeNames.Float2).Set(Gf.Vec2f(*scale))
    transform.CreateInput("translation", Sdf.ValueTypeNames.Float2).Set(Gf.Vec2f(*translation))
    texture.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(transform.CreateOutput("result", Sdf.ValueTypeNames.Float2))
    stage.Save()
    path = str(tmp_path / "transform.usda")
    pixel = strip_pixel(engine.render(path, UNLIT).image, 0.375)
    # within a pixel of the texel centre (a texel spans 0.125 / 0.5 of st here): at most 0.15 of a neighbour
    assert np.allclose(pixel, expected, atol=0.15), pixel
    assert not open_scene(path).info()["warnings"]


def test_a_missing_texture_reads_its_fallback(engine, tmp_path):
    """The fallback is the texture's value as it is (no scale or bias), through the output read."""
    stage = new_stage(tmp_path / "fallback.usda")
    textured_strip(stage, "./missing.png", fallback=(0.25, 0.5, 0.75, 1.0), scale=(2.0, 2.0, 2.0, 1.0))
    stage.Save()
    path = str(tmp_path / "fallback.usda")
    assert np.allclose(face_colours(engine.render(path, UNLIT).image, faces=2), [(0.25, 0.5, 0.75)] * 2)
    scene = open_scene(path)
    assert scene.evaluate().items[0].material.emissive == (0.25, 0.5, 0.75)
    assert [(w["prim"], w["feature"]) for w in scene.info()["warnings"]] == [("/World/Tex/Columns", "asset")]


def constant_texture(path, texel) -> None:
    """A 2 x 2 float (linear) image of one texel."""
    import OpenImageIO as oiio

    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(2, 2, 3, "float"))
    out.write_image(np.tile(np.asarray(texel, np.float32), (2, 2, 1)))
    out.close()


TILT = np.radians(30.0)


@pytest.mark.parametrize("axis, green_down", [("x", False), ("y", False), ("y", True)])
def test_a_normal_map_tilts_the_lambert_term(engine, tmp_path, axis, green_down):
    """A white Lambert plane (ior 1: no specular) under a DistantLight tilted 30 degrees along the
    tangent (x, s) or bitangent (y, t): a map encoding n = the light's direction, texel (n + 1) / 2
    with scale 2 and bias -1 (green down: texel G = (1 - n.y) / 2, scale.g -2, bias.g 1), lights it
    fully, against cos 30 degrees for the unmapped plane; dot(n, l) = 1 within 1 % (half-float texels)."""
    n = np.array([np.sin(TILT), 0.0, np.cos(TILT)] if axis == "x" else [0.0, np.sin(TILT), np.cos(TILT)])
    flip = -1.0 if green_down else 1.0
    constant_texture(tmp_path / "normal.exr", ((n[0] + 1) / 2, (flip * n[1] + 1) / 2, (n[2] + 1) / 2))
    shades = []
    for mapped in (False, True):
        stage = new_stage(tmp_path / f"normal{mapped}.usda")
        mesh = strip(stage, "/World/Strip", faces=2)
        UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex).Set(
            [Gf.Vec2f(i, row) for row in (0, 1) for i in range(3)])
        material = preview_material(stage, "/World/Lambert", diffuseColor=(1.0, 1.0, 1.0), ior=1.0)
        if mapped:
            texture = UsdShade.Shader.Define(stage, "/World/Lambert/Normal")
            texture.CreateIdAttr("UsdUVTexture")
            texture.CreateInput("file", Sdf.ValueTypeNames.Asset).Set("./normal.exr")
            texture.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("raw")
            texture.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(2.0, 2.0 * flip, 2.0, 1.0))
            texture.CreateInput("bias", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(-1.0, -flip, -1.0, 0.0))
            surface = UsdShade.Shader(stage.GetPrimAtPath("/World/Lambert/Surface"))
            surface.CreateInput("normal", Sdf.ValueTypeNames.Normal3f).ConnectToSource(
                texture.CreateOutput("rgb", Sdf.ValueTypeNames.Float3))
        bind(mesh, material)
        # the light's +Z (where it comes from) rotated onto n: about y by +30 degrees, or about x by -30
        distant_light(stage, "/World/Sun", (0.0, 30.0, 0.0) if axis == "x" else (-30.0, 0.0, 0.0))
        camera_on_strip(stage)
        stage.Save()
        path = str(tmp_path / f"normal{mapped}.usda")
        shades.append(np.mean(face_colours(engine.render(path, UNLIT).image, faces=2)))
        assert not open_scene(path).info()["warnings"]
    assert shades[1] / shades[0] == pytest.approx(1.0 / np.cos(TILT), rel=0.01), shades



def lit_strip(engine, tmp_path, name: str, inputs: dict, texture: tuple[str, float | tuple[float, float, float]] | None = None,
              dome: bool = True, sun: bool = False) -> np.ndarray:
    """A grey strip (roughness 0.5, ior 1.5: diffuse and specular) lit by a white DomeLight (indirect
    light only: the sky's SH and its reflection) and/or a DistantLight along the view, with
    `inputs` and (input, texel) read from a constant texture (a float texel through its `r`
    output, a colour through `rgb`); its faces' centre pixels."""
    stage = new_stage(tmp_path / f"{name}.usda")
    mesh = strip(stage, "/World/Strip")
    UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex).Set(
        [Gf.Vec2f(i / 3.0, row) for row in (0, 1) for i in range(4)])
    material = preview_material(stage, "/World/Grey", **({"diffuseColor": (0.5, 0.5, 0.5)} | inputs))
    if texture is not None:
        input_name, texel = texture
        colour = isinstance(texel, tuple)
        constant_texture(tmp_path / f"{name}.exr", texel if colour else (texel,) * 3)
        node = UsdShade.Shader.Define(stage, "/World/Grey/Map")
        node.CreateIdAttr("UsdUVTexture")
        node.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(f"./{name}.exr")
        surface = UsdShade.Shader(stage.GetPrimAtPath("/World/Grey/Surface"))
        value_type = Sdf.ValueTypeNames.Color3f if colour else Sdf.ValueTypeNames.Float
        surface.CreateInput(input_name, value_type).ConnectToSource(
            node.CreateOutput("rgb" if colour else "r", Sdf.ValueTypeNames.Float3 if colour else Sdf.ValueTypeNames.Float))
    bind(mesh, material)
    if dome:
        dome_light(stage, "/World/Sky", (1.0, 1.0, 1.0))
    if sun:
        distant_light(stage, "/World/Sun", (0.0, 0.0, 0.0))
    camera_on_strip(stage)
    stage.Save()
    path = str(tmp_path / f"{name}.usda")
    assert not open_scene(path).info()["warnings"]
    return np.array(face_colours(engine.render(path, UNLIT).image))


@pytest.mark.parametrize("occluded, texture, ratio", [({"occlusion": 0.5}, None, 0.5), ({}, ("occlusion", 0.25), 0.25)])
def test_occlusion_scales_the_indirect_light_only(engine, tmp_path, occluded, texture, ratio):
    """Under a DomeLight alone, occlusion 0.5 (a constant) or 0.25 (a texture) scales the shaded
    radiance by itself (within 1 %: half-float texels and frames); under a DistantLight alone it
    changes no pixel value."""
    full = lit_strip(engine, tmp_path, "open", {"occlusion": 1.0})
    part = lit_strip(engine, tmp_path, "occluded", occluded, texture)
    assert full.min() > 0.05
    assert np.allclose(part / full, ratio, rtol=0.01), part / full
    direct = lit_strip(engine, tmp_path, "open_sun", {"occlusion": 1.0}, dome=False, sun=True)
    assert np.array_equal(lit_strip(engine, tmp_path, "occluded_sun", occluded, texture, dome=False, sun=True), direct)


def test_a_specular_color_texture_is_the_specular_workflows_f0(engine, tmp_path):
    """A black-diffuse strip in the specular workflow under a white DomeLight reflects only its
    specularColor: read from a constant texture it gives the same pixels as the same constant
    (within 1 %: half-float texels and frames), and far more than the default specularColor 0."""
    specular = (0.6, 0.3, 0.1)
    workflow = {"diffuseColor": (0.0, 0.0, 0.0), "useSpecularWorkflow": True}
    constant = lit_strip(engine, tmp_path, "constant", workflow | {"specularColor": specular})
    textured = lit_strip(engine, tmp_path, "textured", workflow, ("specularColor", specular))
    unset = lit_strip(engine, tmp_path, "unset", workflow)
    assert constant.min() > 0.02
    assert np.allclose(textured, constant, rtol=0.01), (textured, constant)
    assert unset.max() < 0.1 * constant.max(), (unset, constant)


def coated_sphere(engine, tmp_path, clearcoat: float, source: str = "constant") -> np.ndarray:
    """A white, rough (roughness 1), ior 1 (no base specular) unit sphere at the origin, seen from
    +Z 4 units away under a DistantLight from the camera, its clearcoat a constant or read by a
    UsdPrimvarReader_float from the sphere's primvar `coat`; the frame."""
    stage = new_stage(tmp_path / f"coat{clearcoat:g}.usda")
    sphere = UsdGeom.Sphere.Define(stage, "/World/Ball")
    coat = {"clearcoat": clearcoat} if source == "constant" else {}
    material = preview_material(stage, "/World/Coated", diffuseColor=(1.0, 1.0, 1.0), roughness=1.0, ior=1.0,
                                clearcoatRoughness=0.3, **coat)
    if source == "primvar":
        reader = UsdShade.Shader.Define(stage, "/World/Coated/Coat")
        reader.CreateIdAttr("UsdPrimvarReader_float")
        reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("coat")
        UsdShade.Shader(stage.GetPrimAtPath("/World/Coated/Surface")).CreateInput(
            "clearcoat", Sdf.ValueTypeNames.Float).ConnectToSource(reader.CreateOutput("result", Sdf.ValueTypeNames.Float))
        UsdGeom.PrimvarsAPI(sphere).CreatePrimvar("coat", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.constant).Set([clearcoat])
    bind(sphere, material)
    distant_light(stage, "/World/Sun", (0.0, 0.0, 0.0))
    camera_on_strip(stage)
    stage.Save()
    return engine.render(str(tmp_path / f"coat{clearcoat:g}.usda"), UNLIT).image[..., :3]


@pytest.mark.parametrize("source", ["constant", "primvar"])
def test_a_clearcoat_adds_a_highlight_to_a_rough_diffuse_sphere(engine, tmp_path, source):
    """Clearcoat 1 (roughness 0.3) over a Lambert sphere: at the centre, where n = v = l, the coat's
    lobe adds Fc D V E = 0.04 / (pi 0.09^2) / 4 = 0.39 E to the base's (1 - 0.04) / pi = 0.31 E
    (within 10 %: the tessellated normal); where the lobe has died off the base passes 1 - Fc of
    its light, no more."""
    bare, coated = coated_sphere(engine, tmp_path, 0.0, source), coated_sphere(engine, tmp_path, 1.0, source)
    height, width = bare.shape[:2]
    centre = (height // 2, width // 2)
    assert bare[centre] == pytest.approx([1.0 / np.pi] * 3, rel=0.02)
    expected = 0.96 / np.pi + 0.04 / (np.pi * 0.09 ** 2) / 4.0
    assert coated[centre] == pytest.approx([expected] * 3, rel=0.1), coated[centre]
    # the point whose n is 60 degrees from l (x = sin 60, z = cos 60) is seen at tan = x / (4 - z):
    # v is 14 degrees off l there, n.h = cos 67 degrees, D is nil and the base passes 1 - Fc = 0.96
    side = (height // 2, int(width / 2 + np.sin(np.radians(60.0)) / (4.0 - 0.5) * 35.0 / 36.0 * width))
    assert bare[side].mean() > 0.1
    assert 0.94 * bare[side].mean() <= coated[side].mean() <= 0.97 * bare[side].mean(), (bare[side], coated[side])


@pytest.mark.parametrize("light", ["distant", "sphere"])
def test_a_cutouts_holes_let_light_through_to_the_ground(engine, tmp_path, light):
    """A cutout strip (opacities 0.3, 0.5, 0.7 per face, threshold 0.5) one unit above a white
    ground, lit from above and behind (-Z), so that its shadow falls beside it on the ground that
    the camera above sees: a DistantLight at 45 degrees (its shadow map) or a SphereLight at
    (-1, 3, -1) (its shadow cube). Where the first face's hole projects the ground is lit as with
    no strip at all (within 1 %); where the second face's shadow falls it is dark (under 2 %)."""
    shades = {}
    for cutout in (True, False):
        stage = new_stage(tmp_path / f"holes{cutout}.usda")
        ground = quad(stage, "/World/Ground", (0.0, 0.0, 0.0), 4.0, "y")
        bind(ground, preview_material(stage, "/World/White", diffuseColor=(1.0, 1.0, 1.0), ior=1.0))
        if cutout:
            mesh = strip(stage, "/World/Strip")
            UsdGeom.XformCommonAPI(mesh).SetTranslate(Gf.Vec3d(0.0, 1.0, 0.0))
            UsdGeom.XformCommonAPI(mesh).SetRotate(Gf.Vec3f(-90.0, 0.0, 0.0))  # facing +Y, x in [-1.5, 1.5]
            material = reader_material(stage, "/World/Cut", "float", "coverage", input_name="opacity")
            surface = UsdShade.Shader(stage.GetPrimAtPath("/World/Cut/Surface"))
            surface.CreateInput("opacityThreshold", Sdf.ValueTypeNames.Float).Set(0.5)
            bind(mesh, material)
            UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("coverage", Sdf.ValueTypeNames.FloatArray,
                                                    UsdGeom.Tokens.uniform).Set([0.3, 0.5, 0.7])
        if light == "distant":
            # travelling along (0, -1, 1) / sqrt 2: the strip's shadow is the strip moved 1 along +Z
            distant_light(stage, "/World/Sun", (-135.0, 0.0, 0.0))
        else:
            # the shadow of the strip's point (x, 1, z) falls at (-1 + 1.5 (x + 1), 0, -1 + 1.5 (z + 1))
            bulb = UsdLux.SphereLight.Define(stage, "/World/Bulb")
            bulb.CreateRadiusAttr(0.05)
            bulb.CreateIntensityAttr(2000.0)
            UsdGeom.XformCommonAPI(bulb).SetTranslate(Gf.Vec3d(-1.0, 3.0, -1.0))
        # 6 units above the ground looking down (-Y), up -Z: ground x to the right, z down the image
        camera(stage, "/World/Camera", (0.0, 6.0, 0.0), (-90.0, 0.0, 0.0))
        stage.Save()
        image = engine.render(str(tmp_path / f"holes{cutout}.usda"), UNLIT).image[..., :3]
        height, width = image.shape[:2]
        per_unit = 35.0 / 36.0 / 6.0 * width  # ground pixels per unit

        def ground(x: float, z: float, image=image, height=height, width=width, per_unit=per_unit) -> float:
            return float(image[int(height / 2 + z * per_unit), int(width / 2 + x * per_unit)].mean())

        # z 0.95: past the strip's outline (z 0.6 on the ground), within both lights' shadows of it
        shades[cutout] = {"hole": ground(-1.0, 0.95), "shadow": ground(0.25, 0.95), "image": image}
    if not (shades[True]["hole"] == pytest.approx(shades[False]["hole"], rel=0.01)
            and shades[True]["shadow"] < 0.02 * shades[False]["shadow"]):
        save_failure_images(f"cutout_shadow_{light}", shades[True]["image"], shades[False]["image"])
        pytest.fail(f"hole {shades[True]['hole']} vs open ground {shades[False]['hole']}; "
                    f"beside the faces {shades[True]['shadow']} vs {shades[False]['shadow']}")
