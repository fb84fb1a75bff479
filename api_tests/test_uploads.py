"""Whole-asset uploads: lone layers and .zip archives of an asset folder, unpacked into the scene's
own folder. An archive that could write outside it, link out of it, overwrite or shadow a name, or
unpack to far more than it weighs is refused with nothing left on disk; every asset path must name a
file inside the folder."""

from __future__ import annotations

import io
import os
import stat
import subprocess
import sys
import uuid
import zipfile

import numpy as np
import OpenImageIO as oiio
import pytest

from .support import REPO_ROOT, SCENES_DIR, decode

ROOT_LAYER = """#usda 1.0
(
    defaultPrim = "World"
    upAxis = "Y"
)
# {tag}
def Xform "World"
{{
    def Camera "Camera"
    {{
        double3 xformOp:translate = (0, 0, 3)
        uniform token[] xformOpOrder = ["xformOp:translate"]
    }}
    def DistantLight "Sun"
    {{
        float inputs:intensity = 2
        bool inputs:normalize = 1
    }}
    def Xform "Part" (prepend references = @{part}@)
    {{
    }}
}}
"""

PART_LAYER = """#usda 1.0
(
    defaultPrim = "Part"
)
def Xform "Part"
{{
    def Mesh "Quad" (prepend apiSchemas = ["MaterialBindingAPI"])
    {{
        point3f[] points = [(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)]
        int[] faceVertexCounts = [4]
        int[] faceVertexIndices = [0, 1, 2, 3]
        texCoord2f[] primvars:st = [(0, 0), (1, 0), (1, 1), (0, 1)] (interpolation = "vertex")
        rel material:binding = </Part/Look>
    }}
    def Material "Look"
    {{
        token outputs:surface.connect = </Part/Look/Surface.outputs:surface>
        def Shader "Surface"
        {{
            uniform token info:id = "UsdPreviewSurface"
            color3f inputs:diffuseColor.connect = </Part/Look/Texture.outputs:rgb>
            float inputs:roughness = 0.8
            token outputs:surface
        }}
        def Shader "Reader"
        {{
            uniform token info:id = "UsdPrimvarReader_float2"
            string inputs:varname = "st"
            float2 outputs:result
        }}
        def Shader "Texture"
        {{
            uniform token info:id = "UsdUVTexture"
            asset inputs:file = @{texture}@
            float2 inputs:st.connect = </Part/Look/Reader.outputs:result>
            float3 outputs:rgb
        }}
    }}
}}
"""


def checker_png() -> bytes:
    pixels = np.zeros((8, 8, 3), np.uint8)
    pixels[(np.indices((8, 8)).sum(axis=0) % 2) == 0] = (230, 40, 20)
    output = io.BytesIO()
    path = f"/tmp/checker-{uuid.uuid4().hex}.png"
    image = oiio.ImageOutput.create(path)
    image.open(path, oiio.ImageSpec(8, 8, 3, "uint8"))
    image.write_image(pixels)
    image.close()
    with open(path, "rb") as source:
        output.write(source.read())
    os.remove(path)
    return output.getvalue()


def asset_files(part: str = "./parts/part.usda", texture: str = "../textures/checker.png") -> dict[str, bytes]:
    """A root layer referencing a second layer in a subfolder, which binds a texture in another."""
    return {"asset/root.usda": ROOT_LAYER.format(tag=uuid.uuid4().hex, part=part).encode(),
            "asset/parts/part.usda": PART_LAYER.format(texture=texture).encode(),
            "asset/textures/checker.png": checker_png()}


def archive(members: dict[str, bytes], modes: dict[str, int] | None = None, level: int = zipfile.ZIP_DEFLATED) -> bytes:
    output = io.BytesIO()
    with zipfile.ZipFile(output, "w", level) as opened:
        for name, data in members.items():
            info = zipfile.ZipInfo(name)
            info.compress_type = level
            if modes and name in modes:
                info.external_attr = modes[name] << 16
            opened.writestr(info, data)
    return output.getvalue()


def upload(api, content: bytes, filename: str, **fields: str):
    return api.post("/v1/scenes", files={"file": (filename, content, "application/octet-stream")}, data=fields)


def uploads_on_disk(api) -> list[str]:
    """Everything under the server's data/uploads (a local server's), staging folders included."""
    if api.server is None:
        pytest.skip("needs a local server to look at its data folder")
    return sorted(os.listdir(api.server.folder / "data" / "uploads"))


def assert_refused(api, answer, status: int, *words: str) -> None:
    assert answer.status_code == status, answer.text
    body = answer.json()
    text = body["detail"] + " ".join(body.get("problems") or [])
    for word in words:
        assert word in text, text
    assert api.get("/healthz").status_code == 200


def test_a_zipped_asset_renders_the_pixels_of_the_same_asset_opened_from_disk(api, tmp_path):
    files = asset_files()
    answer = upload(api, archive(files), "asset.zip")
    assert answer.status_code == 201, answer.text
    scene_id = answer.json()["id"]
    assert answer.json()["warnings"] == [], answer.json()["warnings"]
    options = {"width": 32, "height": 32, "reflections": "none"}
    frame = api.render(scene_id, format="png", **options)
    assert frame.status_code == 200, frame.text

    for name, data in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_bytes(data)
    out = tmp_path / "cli.png"
    result = subprocess.run([sys.executable, "-m", "renderer", "render", str(tmp_path / "asset/root.usda"),
                             "--width", "32", "--height", "32", "--reflections", "none", "--out", str(out)],
                            capture_output=True, text=True, cwd=REPO_ROOT, timeout=240,
                            env=dict(os.environ, EGL_PLATFORM="surfaceless"))
    assert result.returncode == 0, result.stderr
    served, local = decode(frame.content, ".png").pixels, decode(out.read_bytes(), ".png").pixels
    assert np.array_equal(served[..., :3], local[..., :3])  # the CLI writes RGB, the service RGBA
    # the lit checker is drawn (display values 0-1): red (sRGB 230, 40, 20 texels) and, bilinear
    # between its red and black texels, in stripes (the texture's own, not its mean colour)
    red = served[..., 0]
    assert red.mean() > 3 * served[..., 1].mean(), served.mean(axis=(0, 1))
    assert np.percentile(red, 95) - np.percentile(red, 5) > 0.25, np.percentile(red, [5, 95])
    assert api.delete(f"/v1/scenes/{scene_id}").status_code == 204


def test_a_zip_names_its_root_when_it_has_several_top_level_layers(api):
    files = {name.removeprefix("asset/"): data for name, data in asset_files().items()}
    files["other.usda"] = b"#usda 1.0\n"
    several = upload(api, archive(files), "two.zip")
    assert_refused(api, several, 400, "root.usda", "other.usda")
    named = upload(api, archive(files), "two.zip", root="root.usda")
    assert named.status_code == 201, named.text
    api.delete(f"/v1/scenes/{named.json()['id']}")


def test_a_usd_upload(api):
    text = (SCENES_DIR / "mirror_room.usda").read_text() + f"\n# {uuid.uuid4().hex}\n"
    answer = upload(api, text.encode(), "C:\\scenes\\room.usd")
    assert answer.status_code == 201, answer.text
    assert answer.json()["name"] == "room.usd"  # the base name as sent, shown by the viewer, never a path
    listed = {entry["id"]: entry for entry in api.get("/v1/scenes").json()["scenes"]}
    assert listed[answer.json()["id"]]["name"] == "room.usd"
    assert api.render(answer.json()["id"], width=16, height=16, reflections="none").status_code == 200
    api.delete(f"/v1/scenes/{answer.json()['id']}")


@pytest.mark.parametrize("part, texture, written, refusal", [
    ("./parts/gone.usda", "../textures/checker.png", "./parts/gone.usda", "not found"),
    ("./parts/part.usda", "TextureCoordinateTemplate.png", "TextureCoordinateTemplate.png", "not found"),
    ("../../../elsewhere/part.usda", "../textures/checker.png", "../../../elsewhere/part.usda", "is outside the scene folder"),
], ids=["missing payload", "missing bare-name texture", "outside the folder"])
def test_an_asset_path_that_names_no_file_in_the_folder_is_refused(api, part, texture, written, refusal):
    answer = upload(api, archive(asset_files(part, texture)), "asset.zip")
    assert_refused(api, answer, 422, f"{written} {refusal}")
    layer = "asset/root.usda" if written == part else "asset/parts/part.usda"
    assert layer in answer.json()["detail"], answer.json()["detail"]
    assert not answer.json()["detail"].endswith(" ."), answer.json()["detail"]
    assert not [name for name in uploads_on_disk(api) if name.startswith(".staging-")]


def with_reference(layer: bytes, name: str, path: str) -> bytes:
    """The root layer with one more prim, referencing `path`."""
    return layer.replace(b'def Xform "Part"', f'def Xform "{name}" (references = @{path}@)\n    {{\n    }}\n    def Xform "Part"'.encode())


def test_every_missing_asset_path_is_listed(api):
    files = asset_files(texture="gone.png")
    files["asset/root.usda"] = with_reference(files["asset/root.usda"], "Gone", "./nothing.usda")
    answer = upload(api, archive(files), "asset.zip")
    assert_refused(api, answer, 422, "gone.png not found", "./nothing.usda not found")
    assert len(answer.json()["problems"]) == 2, answer.json()["problems"]


def test_an_existing_asset_usd_cannot_compose_is_not_refused(api):
    files = asset_files()
    files["asset/looks.mtlx"] = b'<?xml version="1.0"?>\n<materialx version="1.38"></materialx>\n'
    files["asset/root.usda"] = with_reference(files["asset/root.usda"], "Mtlx", "./looks.mtlx")
    answer = upload(api, archive(files), "asset.zip")
    assert answer.status_code == 201, answer.text
    api.delete(f"/v1/scenes/{answer.json()['id']}")


def bomb() -> bytes:
    return archive({"root.usda": b"#usda 1.0\n", "zeros.bin": bytes(16 * 1024 * 1024)})


ATTACKS = {
    "zip-slip": (lambda: archive({"root.usda": b"#usda 1.0\n", "../../escaped.usda": b"#usda 1.0\n"}), 400, "plain relative name"),
    "absolute path": (lambda: archive({"root.usda": b"#usda 1.0\n", "/tmp/absolute.usda": b"#usda 1.0\n"}), 400, "plain relative name"),
    "drive letter": (lambda: archive({"root.usda": b"#usda 1.0\n", "C:/windows.usda": b"#usda 1.0\n"}), 400, "plain relative name"),
    "symlink entry": (lambda: archive({"root.usda": b"#usda 1.0\n", "link.png": b"/etc/passwd"},
                                      modes={"link.png": stat.S_IFLNK | 0o777}), 400, "link"),
    "duplicate names": (lambda: duplicated(), 400, "appears twice"),
    "case collision": (lambda: archive({"root.usda": b"#usda 1.0\n", "Tex.png": b"a", "tex.png": b"b"}), 400, "case"),
    "too many entries": (lambda: archive({"root.usda": b"#usda 1.0\n", **{f"f{n}.txt": b"" for n in range(1001)}}), 413, "entries"),
    "bomb by ratio": (bomb, 413, "times its compressed size"),
    "not a zip": (lambda: b"PK\x03\x04 not really", 400, "not a readable .zip"),
}


def duplicated() -> bytes:
    output = io.BytesIO()
    with zipfile.ZipFile(output, "w") as opened:
        opened.writestr("root.usda", b"#usda 1.0\n")
        with pytest.warns(UserWarning):
            opened.writestr("root.usda", b"#usda 1.0\n# again\n")
    return output.getvalue()


@pytest.mark.parametrize("attack", ATTACKS, ids=list(ATTACKS))
def test_an_archive_attack_is_refused_and_leaves_nothing(api, attack):
    make, status, words = ATTACKS[attack]
    before = uploads_on_disk(api)
    answer = upload(api, make(), "asset.zip")
    assert_refused(api, answer, status, words)
    assert uploads_on_disk(api) == before
    assert not (api.server.folder / "escaped.usda").exists()


def test_an_archive_too_large_unpacked_is_refused(api):
    # entries of a MiB each, under the ratio check, 40 MiB in all: over 8 times the 4 MiB upload limit
    stored = archive({"root.usda": b"#usda 1.0\n", **{f"chunk{n}.bin": bytes(1024 * 1024) for n in range(40)}})
    before = uploads_on_disk(api)
    answer = upload(api, stored, "asset.zip")
    assert_refused(api, answer, 413, "unpacks to more than")
    assert uploads_on_disk(api) == before


MTLX_ROOT = """#usda 1.0
(
    defaultPrim = "World"
    upAxis = "Y"
)
# {tag}
def Xform "World"
{{
    def Camera "Camera"
    {{
        double3 xformOp:translate = (0, 0, 3)
        uniform token[] xformOpOrder = ["xformOp:translate"]
    }}
    def DistantLight "Sun"
    {{
        float inputs:intensity = 2
        bool inputs:normalize = 1
    }}
    def Mesh "Quad" (prepend apiSchemas = ["MaterialBindingAPI"])
    {{
        point3f[] points = [(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)]
        int[] faceVertexCounts = [4]
        int[] faceVertexIndices = [0, 1, 2, 3]
        texCoord2f[] primvars:st = [(0, 0), (1, 0), (1, 1), (0, 1)] (interpolation = "vertex")
        rel material:binding = </World/Looks/Checker>
    }}
    def Scope "Looks" (prepend references = @{document}@</MaterialX/Materials>)
    {{
    }}
}}
"""

MTLX_DOCUMENT = """<?xml version="1.0"?>
<materialx version="1.39" colorspace="lin_rec709">
  <nodegraph name="checker_graph">
    <image name="checker" type="color3">
      <input name="file" type="filename" value="../textures/checker.png" colorspace="srgb_texture" />
    </image>
    <output name="base_color" type="color3" nodename="checker" />
  </nodegraph>
  <standard_surface name="checker_surface" type="surfaceshader">
    <input name="base_color" type="color3" nodegraph="checker_graph" output="base_color" />
    <input name="specular_roughness" type="float" value="0.8" />
  </standard_surface>
  <surfacematerial name="Checker" type="material">
    <input name="surfaceshader" type="surfaceshader" nodename="checker_surface" />
  </surfacematerial>
</materialx>
"""


def test_a_zip_whose_layer_references_a_materialx_document_renders_its_material(api):
    """The document (usd-core cannot read it) is translated for the stage; its texture is drawn."""
    files = {"asset/root.usda": MTLX_ROOT.format(tag=uuid.uuid4().hex, document="./looks/looks.mtlx").encode(),
             "asset/looks/looks.mtlx": MTLX_DOCUMENT.encode(), "asset/textures/checker.png": checker_png()}
    answer = upload(api, archive(files), "materialx.zip")
    assert answer.status_code == 201, answer.text
    assert answer.json()["warnings"] == [], answer.json()["warnings"]
    frame = api.render(answer.json()["id"], format="exr", width=32, height=32, reflections="none")
    assert frame.status_code == 200, frame.text
    pixels = decode(frame.content, ".exr").pixels[..., :3]
    red = pixels[(pixels[..., 0] > 2 * pixels[..., 1]) & (pixels[..., 0] > 0.05)]
    assert len(red) > 0.2 * 32 * 32, "the checker's red texels are not drawn"  # the default grey has none
    assert api.delete(f"/v1/scenes/{answer.json()['id']}").status_code == 204

    files.pop("asset/looks/looks.mtlx")
    missing = upload(api, archive(files), "materialx.zip")
    assert_refused(api, missing, 422, "./looks/looks.mtlx not found")
