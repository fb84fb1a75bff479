"""Materials (UsdPreviewSurface, UsdUVTexture), texture checks, lights and cameras."""

import math
import struct
import zlib

import numpy as np
import OpenImageIO as oiio
import pytest
from pxr import Sdf, UsdUtils

from renderer.errors import InvalidScene
from renderer.scene import open_scene
from renderer.scene.materials import CLEARCOAT_NOTE
from renderer.scene.types import Material


def write(tmp_path, body: str, name: str = "scene.usda") -> str:
    path = tmp_path / name
    path.write_text("#usda 1.0\n" + body)
    return str(path)


def write_image(path, width: int, height: int, pixel_type: str = "uint8") -> str:
    path.parent.mkdir(parents=True, exist_ok=True)
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(width, height, 3, pixel_type))
    out.write_image(np.full((height, width, 3), 0.5, np.float32))
    out.close()
    return str(path)


def write_png_header(path, width: int, height: int) -> None:
    """A PNG whose header claims width x height but whose pixel data is ten bytes: decoding it fails."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    header = chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + header + chunk(b"IDAT", zlib.compress(bytes(10))) + chunk(b"IEND", b""))


TEXTURED = """
def Mesh "M" (
    prepend apiSchemas = ["MaterialBindingAPI"]
)
{
    int[] faceVertexCounts = [4]
    int[] faceVertexIndices = [0, 1, 2, 3]
    point3f[] points = [(0,0,0), (1,0,0), (1,1,0), (0,1,0)]
    texCoord2f[] primvars:uv = [(0,0), (3,0), (3,3), (0,3)] (interpolation = "vertex")
    rel material:binding = </Mat>
}
def Material "Mat"
{
    float inputs:rough = 0.3
    token outputs:surface.connect = </Mat/Surface.outputs:surface>
    def Shader "Surface"
    {
        uniform token info:id = "UsdPreviewSurface"
        color3f inputs:diffuseColor.connect = </Mat/Tex.outputs:rgb>
        color3f inputs:emissiveColor = (1, 2, 3)
        float inputs:metallic.connect = </Mat/Tex.outputs:r>
        float inputs:roughness.connect = </Mat.inputs:rough>
        float inputs:opacity = 0.5
        float inputs:ior = 1.33
        color3f inputs:specularColor = (0.1, 0.2, 0.3)
        int inputs:useSpecularWorkflow = 1
        token outputs:surface
    }
    def Shader "Tex"
    {
        uniform token info:id = "UsdUVTexture"
        asset inputs:file = @./tex/albedo.png@
        token inputs:sourceColorSpace = "sRGB"
        token inputs:wrapS = "clamp"
        token inputs:wrapT = "mirror"
        float4 inputs:scale = (2, 2, 2, 1)
        float4 inputs:bias = (0.1, 0, 0, 0)
        float2 inputs:st.connect = </Mat/Reader.outputs:result>
        float3 outputs:rgb
        float outputs:r
    }
    def Shader "Reader"
    {
        uniform token info:id = "UsdPrimvarReader_float2"
        string inputs:varname = "uv"
        float2 outputs:result
    }
}
"""


def test_preview_surface_inputs_and_texture_refs(tmp_path):
    texture = write_image(tmp_path / "tex" / "albedo.png", 8, 4)
    scene = open_scene(write(tmp_path, TEXTURED), asset_root=str(tmp_path))
    frame = scene.evaluate(0)
    material = frame.items[0].material
    assert material.path == "/Mat" and material.vertex_input is None
    assert material.emissive == (1, 2, 3) and material.opacity == 0.5
    assert material.roughness == pytest.approx(0.3)  # through the material's interface input
    assert material.ior == pytest.approx(1.33) and material.use_specular_workflow
    assert material.specular_color == pytest.approx((0.1, 0.2, 0.3))
    diffuse, metallic = material.textures["diffuseColor"], material.textures["metallic"]
    assert diffuse.file == texture and diffuse.channel == "rgb" and metallic.channel == "r"
    assert diffuse.color_space == "sRGB" and diffuse.wrap_s == "clamp" and diffuse.wrap_t == "mirror"
    assert diffuse.scale == (2, 2, 2, 1) and diffuse.bias == pytest.approx((0.1, 0, 0, 0))
    assert set(material.textures) == {"diffuseColor", "metallic"}
    # the primvar reader's varname picks primvars:uv as the mesh's texture coordinates
    assert frame.geometries["/M"].uvs.tolist() == [[0, 0], [3, 0], [3, 3], [0, 3]]
    assert scene.problems == [] and scene.warnings == []


def test_occlusion_and_clearcoat_are_read_and_the_coat_is_said_to_be_approximated(tmp_path):
    write_image(tmp_path / "tex" / "albedo.png", 2, 2)
    body = TEXTURED.replace("float inputs:ior = 1.33", "float inputs:ior = 1.33\n"
                            "        float inputs:occlusion.connect = </Mat/Tex.outputs:g>\n"
                            "        float inputs:clearcoat = 0.5\n        float inputs:clearcoatRoughness = 0.2")
    body = body.replace("float outputs:r", "float outputs:r\n        float outputs:g")
    scene = open_scene(write(tmp_path, body))
    material = scene.evaluate(0).items[0].material
    assert material.clearcoat == 0.5 and material.clearcoat_roughness == pytest.approx(0.2)
    assert material.occlusion == 1.0 and material.textures["occlusion"].channel == "g"
    assert [w.line for w in scene.warnings] == [f"/Mat/Surface: shader-input: {CLEARCOAT_NOTE}"]
    assert Material().occlusion == 1.0 and Material().clearcoat == 0.0 and Material().clearcoat_roughness == 0.01


def test_texture_defaults(tmp_path):
    write_image(tmp_path / "tex" / "albedo.png", 2, 2)
    body = TEXTURED.replace('token inputs:sourceColorSpace = "sRGB"', "").replace('token inputs:wrapS = "clamp"', "")
    body = body.replace("float4 inputs:scale = (2, 2, 2, 1)", "").replace("float4 inputs:bias = (0.1, 0, 0, 0)", "")
    texture = open_scene(write(tmp_path, body)).evaluate(0).items[0].material.textures["diffuseColor"]
    assert texture.color_space == "auto" and texture.wrap_s == "repeat"  # the schema's useMetadata reads as repeat
    assert texture.scale == (1, 1, 1, 1) and texture.bias == (0, 0, 0, 0)


def test_texture_over_the_size_limit_is_refused(tmp_path):
    texture = write_image(tmp_path / "tex" / "albedo.png", 8, 4)
    path = write(tmp_path, TEXTURED)
    assert open_scene(path, max_texture_size=8).warnings == []
    with pytest.raises(InvalidScene) as caught:
        open_scene(path, max_texture_size=4)
    assert caught.value.message == f"texture {texture} is 8x4, over the limit of 4 texels a side"


def test_texture_size_is_read_from_the_header_alone(tmp_path):
    write_png_header(tmp_path / "tex" / "albedo.png", 9000, 9000)  # a 243 MB image in a 68-byte file
    with pytest.raises(InvalidScene, match="is 9000x9000, over the limit of 8192 texels a side"):
        open_scene(write(tmp_path, TEXTURED))


def test_float_texture_header_is_checked_too(tmp_path):
    body = TEXTURED.replace("./tex/albedo.png", "./tex/albedo.exr")
    write_image(tmp_path / "tex" / "albedo.exr", 16, 16, "half")
    with pytest.raises(InvalidScene, match=r"albedo\.exr is 16x16"):
        open_scene(write(tmp_path, body), max_texture_size=15)


def test_missing_texture_is_a_problem_and_renders_without_it(tmp_path):
    scene = open_scene(write(tmp_path, TEXTURED))
    material = scene.evaluate(0).items[0].material
    assert material.textures == {} and material.emissive == (1, 2, 3)
    missing = str(tmp_path / "tex" / "albedo.png")
    assert f"/Mat/Tex: asset: texture {missing} not found; rendered without it" in [w.line for w in scene.warnings]


def test_texture_outside_the_asset_root_is_refused(tmp_path):
    write_image(tmp_path / "tex" / "albedo.png", 2, 2)
    (tmp_path / "scene").mkdir()
    path = write(tmp_path / "scene", TEXTURED.replace("./tex/albedo.png", "../tex/albedo.png"))
    with pytest.raises(InvalidScene, match="albedo.png is outside the scene folder"):
        open_scene(path, asset_root=str(tmp_path / "scene"))


def test_binding_is_inherited_and_metallic_makes_a_gprim_reflective(tmp_path):
    path = write(tmp_path, """
def Xform "Group" (
    prepend apiSchemas = ["MaterialBindingAPI"]
)
{
    rel material:binding = </Chrome>
    def Sphere "Ball"
    {
    }
}
def Material "Chrome"
{
    token outputs:surface.connect = </Chrome/Surface.outputs:surface>
    def Shader "Surface"
    {
        uniform token info:id = "UsdPreviewSurface"
        float inputs:metallic = 1
        float inputs:roughness = 0.05
        token outputs:surface
    }
}
""")
    item = open_scene(path).evaluate(0).items[0]
    assert item.material.path == "/Chrome" and item.material.metallic == 1 and item.reflective
    assert item.material.diffuse == (0.18, 0.18, 0.18)  # UsdPreviewSurface's default


def test_material_without_preview_surface_gets_defaults_and_a_problem(tmp_path):
    path = write(tmp_path, 'def Sphere "Ball" (\n    prepend apiSchemas = ["MaterialBindingAPI"]\n)\n{\n    rel material:binding = </Empty>\n}\n'
                 'def Material "Empty"\n{\n}\n')
    scene = open_scene(path)
    assert scene.evaluate(0).items[0].material.roughness == 0.5
    assert "/Empty: shader: no surface shader is not UsdPreviewSurface; default material used" in [w.line for w in scene.warnings]


# -- lights ----------------------------------------------------------------------------------------

LIGHTS = """
def SphereLight "Bulb"
{
    color3f inputs:color = (1, 0.5, 0.25)
    float inputs:intensity = 4
    float inputs:exposure = 1
    float inputs:radius = 0.5
}
def SphereLight "BigBulb"
{
    float inputs:intensity = 8
    bool inputs:normalize = 1
    float inputs:radius = 0.5
    double3 xformOp:translate = (0, 3, 0)
    float3 xformOp:scale = (2, 2, 2)
    uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:scale"]
}
def RectLight "Panel"
{
    float inputs:intensity = 12
    bool inputs:normalize = 1
    float inputs:width = 2
    float inputs:height = 3
}
def DistantLight "Sun"
{
    float inputs:intensity = 3
    float inputs:exposure = -1
    bool inputs:normalize = 1
    float inputs:angle = 1
    float xformOp:rotateX = -90
    uniform token[] xformOpOrder = ["xformOp:rotateX"]
}
def SphereLight "Off"
{
    token visibility = "invisible"
}
def DiskLight "Disk"
{
}
"""


def test_light_radiance_exposure_and_normalize(tmp_path):
    scene = open_scene(write(tmp_path, LIGHTS))
    lights = {light.path: light for light in scene.evaluate(0).lights}
    assert list(lights) == ["/Bulb", "/BigBulb", "/Panel", "/Sun"]
    assert lights["/Bulb"].type == "sphere" and lights["/Bulb"].radiance == pytest.approx((8, 4, 2))
    # normalize: divided by the world area 4πr², r = 0.5 · 2
    big = lights["/BigBulb"]
    assert big.radius == pytest.approx(1) and big.radiance == pytest.approx((8 / (4 * math.pi),) * 3)
    assert big.position == pytest.approx((0, 3, 0))
    panel = lights["/Panel"]
    assert (panel.width, panel.height) == (2, 3) and panel.radiance == pytest.approx((2, 2, 2))
    sun = lights["/Sun"]
    assert sun.type == "distant" and sun.radiance == pytest.approx((1.5,) * 3)  # normalize leaves irradiance alone
    assert sun.direction == pytest.approx((0, -1, 0), abs=1e-6) and sun.angle == 1
    assert "/Disk: light: DiskLight lights are not rendered" in [w.line for w in scene.warnings]
    assert scene.info()["lights"] == [{"path": p, "type": lights[p].type} for p in lights]


def test_dome_light_is_the_sky_first_one_wins(tmp_path):
    texture = write_image(tmp_path / "sky.exr", 8, 4, "half")
    path = write(tmp_path, """
def DomeLight "Sky"
{
    color3f inputs:color = (0.5, 1, 1)
    float inputs:intensity = 2
    float inputs:exposure = 1
    asset inputs:texture:file = @./sky.exr@
    float xformOp:rotateY = 90
    uniform token[] xformOpOrder = ["xformOp:rotateY"]
}
def DomeLight "Second"
{
}
""")
    scene = open_scene(path)
    sky = scene.evaluate(0).sky
    assert sky.path == "/Sky" and sky.radiance == pytest.approx((2, 4, 4)) and sky.texture_file == texture
    # rotateY(90°) sends local +X to world -Z; world_to_local undoes it
    assert np.allclose(sky.world_to_local @ [0, 0, -1], [1, 0, 0], atol=1e-6)
    assert "/Second: light: a second DomeLight; /Sky is the sky" in [w.line for w in scene.warnings]
    assert scene.info()["lights"] == [{"path": "/Sky", "type": "dome"}]


def test_dome_light_without_texture_is_a_constant_sky(tmp_path):
    sky = open_scene(write(tmp_path, 'def DomeLight "Sky"\n{\nfloat inputs:intensity = 0.25\n}\n')).evaluate(0).sky
    assert sky.texture_file is None and sky.radiance == pytest.approx((0.25,) * 3)


# -- cameras ---------------------------------------------------------------------------------------


def test_camera_values_and_traversal_order(tmp_path):
    path = write(tmp_path, """
def Camera "Zoom"
{
    float focalLength = 35
    float horizontalAperture = 36
    float verticalAperture = 24
    float horizontalApertureOffset = 1
    float verticalApertureOffset = 2
    float2 clippingRange = (0.1, 500)
    token projection = "orthographic"
    double3 xformOp:translate.timeSamples = {0: (0, 1, 5), 10: (0, 1, 15)}
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
def Camera "Plain"
{
}
""")
    cameras = open_scene(path).evaluate(5).cameras
    assert list(cameras) == ["/Zoom", "/Plain"]
    zoom = cameras["/Zoom"]
    assert (zoom.focal_length, zoom.horizontal_aperture, zoom.vertical_aperture) == (35, 36, 24)
    assert (zoom.horizontal_offset, zoom.vertical_offset) == (1, 2) and zoom.projection == "orthographic"
    assert zoom.near == pytest.approx(0.1) and zoom.far == 500
    assert np.allclose(zoom.world[:3, 3], (0, 1, 10))
    plain = cameras["/Plain"]
    assert plain.focal_length == 50 and plain.projection == "perspective" and (plain.near, plain.far) == (1, 1000000)


def test_texture_of_a_gprim_hidden_at_the_start_is_checked_at_open(tmp_path):
    write_image(tmp_path / "tex" / "albedo.png", 8, 8)
    body = TEXTURED.replace('rel material:binding = </Mat>', 'rel material:binding = </Mat>\n    token visibility.timeSamples = {0: "invisible", 5: "inherited"}')
    with pytest.raises(InvalidScene, match="is 8x8, over the limit of 4"):
        open_scene(write(tmp_path, body), max_texture_size=4)


def test_texture_inside_a_usdz_package_is_copied_out(tmp_path):
    write_image(tmp_path / "tex" / "albedo.png", 8, 4)
    write(tmp_path, TEXTURED)
    assert UsdUtils.CreateNewUsdzPackage(Sdf.AssetPath(str(tmp_path / "scene.usda")), str(tmp_path / "pkg.usdz"))
    (tmp_path / "tex" / "albedo.png").unlink()  # only the packaged copy is left
    scene = open_scene(str(tmp_path / "pkg.usdz"), asset_root=str(tmp_path))
    texture = scene.evaluate(0).items[0].material.textures["diffuseColor"]
    image = oiio.ImageInput.open(texture.file)
    assert (image.spec().width, image.spec().height) == (8, 4)
    image.close()
    assert scene.problems == [] and scene.warnings == []
    with pytest.raises(InvalidScene, match=r"pkg\.usdz\[tex/albedo\.png\] is 8x4"):
        open_scene(str(tmp_path / "pkg.usdz"), max_texture_size=4)


@pytest.mark.parametrize(
    "dome, local_of_render_down_z, local_of_render_up",
    [
        ("DomeLight", (0, 1, 0), (0, 0, 1)),  # the pole is the dome's local +Y: stage +Y, render -Z
        ("DomeLight_1", (0, 0, -1), (0, 1, 0)),  # poleAxis "scene": the pole follows the stage's +Z up
    ],
)
def test_dome_pole_in_a_z_up_stage(tmp_path, dome, local_of_render_down_z, local_of_render_up):
    path = tmp_path / "scene.usda"
    path.write_text(f'#usda 1.0\n(\nupAxis = "Z"\n)\ndef {dome} "Sky"\n{{\n}}\n')
    sky = open_scene(str(path)).evaluate(0).sky
    assert np.allclose(sky.world_to_local @ [0, 0, -1], local_of_render_down_z, atol=1e-6)
    assert np.allclose(sky.world_to_local @ [0, 1, 0], local_of_render_up, atol=1e-6)


def test_animated_material_inputs_are_read_at_the_time(tmp_path):
    body = TEXTURED.replace("color3f inputs:emissiveColor = (1, 2, 3)", "color3f inputs:emissiveColor.timeSamples = {0: (0, 0, 0), 10: (10, 0, 0)}")
    scene = open_scene(write(tmp_path, body))
    assert scene.evaluate(0).items[0].material.emissive == (0, 0, 0)
    assert scene.evaluate(4).items[0].material.emissive == pytest.approx((4, 0, 0))
    static = open_scene(write(tmp_path, TEXTURED, name="static.usda"))
    assert static.evaluate(0).items[0].material is static.evaluate(4).items[0].material


def test_texture_with_partial_alpha_keeps_its_rgb(tmp_path):
    from renderer.gpu_scene import load_texture_pixels

    path = str(tmp_path / "decal.png")
    rgba = np.zeros((2, 2, 4), np.float32)
    rgba[..., 0], rgba[..., 3] = 1.0, np.array([[1.0, 0.5], [0.2, 0.0]])
    out = oiio.ImageOutput.create(path)
    out.open(path, oiio.ImageSpec(2, 2, 4, "uint8"))
    out.write_image(rgba)
    out.close()
    pixels = load_texture_pixels(path, "raw")
    assert np.allclose(pixels[..., 0], 1.0)  # unassociated: red stays red where alpha < 1 (even at 0)
    assert np.allclose(pixels[..., 3], np.round(rgba[..., 3] * 255) / 255)
