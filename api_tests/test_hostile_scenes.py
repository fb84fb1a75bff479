"""Hostile scenes over HTTP: a corpus made here (truncated and byte-mutated copies of the bundled
scenes, .usda and .usdc alike, broken meshes, composition cycles, lying textures, a zip bomb,
absurd transforms and time codes, broken MaterialX documents) is uploaded and rendered. Every answer is a 4xx naming the
problem or a valid image: never a 500, never a hung worker; a worker the USD library crashes costs
only its request."""

from __future__ import annotations

import io
import lzma
import os
import random
import struct
import time
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest

from .support import SCENES_DIR, decode

HOSTILE_DIR = Path(__file__).resolve().parent / "hostile"

pytestmark = pytest.mark.server_control

# Small frames and probes and a short deadline keep every render cheap and bound every request.
SETTINGS = {"max_width": 64, "max_height": 64, "max_probe_size": 16, "deadline_s": 30,
            "max_upload_bytes": 4 * 1024 * 1024, "max_triangles": 2_000_000, "queue_size": 4}
FRAME = {"width": 32, "height": 24, "probe_size": 8}
REQUEST_TIMEOUT_S = 60.0
MUTATIONS_PER_FILE = int(os.environ.get("HOSTILE_MUTATIONS", "6"))  # `make fuzz` asks for more
TRUNCATIONS = (0.03, 0.3, 0.6, 0.97)
BOMB_BYTES = 64 * 1024 * 1024  # what a zip bomb member decompresses to: 1000 times its packed size


@dataclass(frozen=True)
class Case:
    name: str
    filename: str
    data: bytes
    upload_statuses: frozenset = frozenset({200, 201, 400, 413, 422})
    mentions: str | None = None  # expected in the detail or problems of any refusal, upload or render


def usda(body: str, metadata: str = "") -> bytes:
    return f'#usda 1.0\n(\n    upAxis = "Y"\n{metadata}\n)\n{body}\n'.encode()


def usdz(members: dict[str, bytes], compressed: tuple[str, ...] = ()) -> bytes:
    """A zip with the root layer first; members named in `compressed` are deflated (USDZ forbids it)."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data, zipfile.ZIP_DEFLATED if name in compressed else zipfile.ZIP_STORED)
    return buffer.getvalue()


def png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def png_header(width: int, height: int, padding: int = 0) -> bytes:
    """A well-formed PNG whose header claims width × height (8-bit RGB) but whose pixel data is one
    byte: reading the header is fine, decoding the pixels would fail (or take width·height·3 bytes).
    `padding` bytes of text make the file large enough for OpenImageIO to believe its header (it
    calls a 2.5 GB claim from a tiny file malicious and refuses to open it)."""
    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    text = png_chunk(b"tEXt", b"Comment\0" + b"x" * padding) if padding else b""
    return (b"\x89PNG\r\n\x1a\n" + png_chunk(b"IHDR", header) + text + png_chunk(b"IDAT", zlib.compress(b"\0"))
            + png_chunk(b"IEND", b""))


def textured(texture: str) -> str:
    return f"""
def Mesh "Quad" (prepend apiSchemas = ["MaterialBindingAPI"])
{{
    int[] faceVertexCounts = [4]
    int[] faceVertexIndices = [0, 1, 2, 3]
    point3f[] points = [(-1, 0, 1), (1, 0, 1), (1, 0, -1), (-1, 0, -1)]
    texCoord2f[] primvars:st = [(0, 0), (1, 0), (1, 1), (0, 1)] (interpolation = "vertex")
    rel material:binding = </Look>
}}
def Material "Look"
{{
    token outputs:surface.connect = </Look/Surface.outputs:surface>
    def Shader "Surface"
    {{
        uniform token info:id = "UsdPreviewSurface"
        color3f inputs:diffuseColor.connect = </Look/Texture.outputs:rgb>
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
        float2 inputs:st.connect = </Look/Reader.outputs:result>
        float3 outputs:rgb
    }}
}}
"""


def mesh(points: str, counts: str, indices: str, name: str = "Bad") -> str:
    return (f'def Mesh "{name}"\n{{\n    int[] faceVertexCounts = [{counts}]\n    int[] faceVertexIndices = [{indices}]\n'
            f'    point3f[] points = [{points}]\n}}\n')


QUAD = "(-1, 0, 1), (1, 0, 1), (1, 0, -1), (-1, 0, -1)"
GOOD_MESH = mesh(QUAD, "4", "0, 1, 2, 3", name="Good")


def xformed(op: str) -> str:
    return f'def Xform "Odd"\n{{\n    {op}\n    def Sphere "Ball"\n    {{\n    }}\n}}\n' + GOOD_MESH


MTLX_BOUND = ('def "Looks" (references = @./looks.mtlx@</MaterialX/Materials>)\n{\n}\n'
              + mesh(QUAD, "4", "0, 1, 2, 3", name="Good").replace("{\n", '(prepend apiSchemas = ["MaterialBindingAPI"])\n{\n'
                                                                   '    rel material:binding = </Looks/M>\n', 1))
MTLX_SURFACE = ('<standard_surface name="s" type="surfaceshader">{inputs}</standard_surface>'
                '<surfacematerial name="M" type="material"><input name="surfaceshader" type="surfaceshader" '
                'nodename="s" /></surfacematerial>')


def mtlx(body: str) -> bytes:
    return f'<?xml version="1.0"?>\n<materialx version="1.39" xmlns:xi="http://www.w3.org/2001/XInclude">{body}</materialx>\n'.encode()


def mtlx_asset(document: bytes, **others: bytes) -> bytes:
    """A zip of a layer whose quad is bound to the material M of looks.mtlx beside it."""
    return usdz({"scene.usda": usda(MTLX_BOUND), "looks.mtlx": document, **others})


def fuzzed_crate() -> bytes:
    """The input bench/fuzz_loader.py found: the crate file with two bytes swapped and a stretch of
    its value data replaced (kept as that stretch, xz-compressed). USD reads the values only when
    asked, and raised from the middle of a frame."""
    data = bytearray((SCENES_DIR / "assets" / "stress_assets.usdc").read_bytes())
    data[19026], data[19027] = data[19027], data[19026]
    stretch = lzma.decompress((HOSTILE_DIR / "crate_values_510280.xz").read_bytes())
    data[510280:510280 + len(stretch)] = stretch
    return bytes(data)


def crafted_cases() -> list[Case]:
    refused = frozenset({422})
    cases = [
        Case("counts exceed indices", "counts.usda", usda(mesh(QUAD, "4, 4", "0, 1, 2, 3") + GOOD_MESH)),
        Case("indices out of range", "range.usda", usda(mesh(QUAD, "4", "0, 1, 2, 99") + GOOD_MESH)),
        Case("negative indices", "negative.usda", usda(mesh(QUAD, "4", "0, -1, 2, 3") + GOOD_MESH)),
        Case("negative counts", "negcount.usda", usda(mesh(QUAD, "-4, 8", "0, 1, 2, 3") + GOOD_MESH)),
        Case("a billion-corner face", "huge_count.usda", usda(mesh(QUAD, "1000000000", "0, 1, 2, 3"))),
        Case("NaN points", "nan.usda", usda(mesh("(nan, 0, 1), (1, 0, 1), (1, 0, -1), (-1, 0, -1)", "4", "0, 1, 2, 3")
                                            + GOOD_MESH)),
        Case("1e30 points", "far.usda", usda(mesh("(-1e30, 0, 1e30), (1e30, 0, 1e30), (1e30, 0, -1e30), (-1e30, 0, -1e30)",
                                                  "4", "0, 1, 2, 3"))),
        Case("inf points", "inf.usda", usda(mesh("(inf, 0, 1), (1, -inf, 1), (1, 0, -1), (-1, 0, -1)", "4", "0, 1, 2, 3"))),
        Case("empty mesh", "empty.usda", usda('def Mesh "Empty"\n{\n}\n' + mesh("", "", "", name="NoPoints"))),
        Case("empty stage", "nothing.usda", usda("")),
        Case("sublayer includes itself", "self.usda", usda(GOOD_MESH, '    subLayers = [@./self.usda@]')),
        Case("reference cycle", "cycle.usda", usda('def Xform "A" (references = </B>)\n{\n}\n'
                                                   'def Xform "B" (references = </A>)\n{\n}\n' + GOOD_MESH)),
        Case("reference to itself", "selfref.usda", usda('def Xform "A" (references = @./selfref.usda@</A>)\n{\n}\n' + GOOD_MESH)),
        Case("missing sublayer outside the folder", "passwd.usda",
             usda(GOOD_MESH, '    subLayers = [@../../../etc/passwd.usda@]'), refused, "outside the scene folder"),
        Case("missing reference outside the folder", "escape.usda",
             usda('def Xform "A" (references = @../../nowhere/x.usda@</X>)\n{\n}\n'), refused, "outside the scene folder"),
        Case("absolute payload path", "payload.usda",
             usda('def Xform "A" (payload = @/nonexistent/abs.usda@</X>)\n{\n}\n'), refused, "outside the scene folder"),
        Case("texture that is not an image", "notimage.usdz",
             usdz({"scene.usda": usda(textured("./tex.png")), "tex.png": b"this is not a PNG file\n" * 40})),
        Case("texture claiming 30000x30000", "claims.usdz",
             usdz({"scene.usda": usda(textured("./big.png")), "big.png": png_header(30000, 30000, padding=1 << 20)}),
             refused, "30000x30000"),
        Case("tiny texture claiming 30000x30000", "claims_tiny.usdz",
             usdz({"scene.usda": usda(textured("./big.png")), "big.png": png_header(30000, 30000)}),
             frozenset({201, 422})),
        Case("zip bomb texture", "bomb.usdz",
             usdz({"scene.usda": usda(textured("./bomb.png")), "bomb.png": png_header(64, 64) + bytes(BOMB_BYTES)},
                  compressed=("bomb.png",))),
        Case("zip bomb layer", "bomb_layer.usdz",
             usdz({"scene.usda": usda(GOOD_MESH) + b"#" * BOMB_BYTES}, compressed=("scene.usda",)),
             frozenset({201, 422})),
        Case("not a zip", "notzip.usdz", b"PK\x03\x04" + bytes(200)),
        Case("scale 1e30", "scale.usda", usda(xformed('double3 xformOp:scale = (1e30, 1e30, 1e30)\n'
                                                      '    uniform token[] xformOpOrder = ["xformOp:scale"]'))),
        Case("zero scale", "zero.usda", usda(xformed('double3 xformOp:scale = (0, 0, 0)\n'
                                                     '    uniform token[] xformOpOrder = ["xformOp:scale"]'))),
        Case("NaN matrix", "nanmatrix.usda", usda(xformed(
            'matrix4d xformOp:transform = ((nan, 0, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0), (0, 0, 0, 1))\n'
            '    uniform token[] xformOpOrder = ["xformOp:transform"]'))),
        Case("translate 1e38", "translate.usda", usda(xformed('double3 xformOp:translate = (1e38, -1e38, 1e38)\n'
                                                              '    uniform token[] xformOpOrder = ["xformOp:translate"]'))),
        Case("probe under a zero scale", "probe.usda", usda(
            'def Xform "Flat"\n{\n    double3 xformOp:scale = (1, 0, 1)\n    uniform token[] xformOpOrder = ["xformOp:scale"]\n'
            '    def Xform "Probe"\n    {\n        uniform float3 probe:boxMin = (-1, -1, -1)\n'
            '        uniform float3 probe:boxMax = (1, 1, 1)\n        uniform int probe:resolution = 8\n    }\n}\n' + GOOD_MESH)),
        Case("lights with degenerate transforms", "lights.usda", usda(
            'def DistantLight "Sun"\n{\n    matrix4d xformOp:transform = ((0, 0, 0, 0), (0, 0, 0, 0), (0, 0, 0, 0), (0, 0, 0, 1))\n'
            '    uniform token[] xformOpOrder = ["xformOp:transform"]\n}\n'
            'def SphereLight "Bulb"\n{\n    float inputs:radius = -1\n    float inputs:intensity = 1e38\n'
            '    double3 xformOp:translate = (nan, 1, 0)\n    uniform token[] xformOpOrder = ["xformOp:translate"]\n}\n'
            'def RectLight "Panel"\n{\n    float inputs:width = 0\n    float inputs:height = -5\n    float inputs:exposure = 1000\n}\n'
            + GOOD_MESH)),
        Case("point instancer with absurd instances", "instancer.usda", usda(
            'def PointInstancer "Many"\n{\n    rel prototypes = </Many/Proto>\n    int[] protoIndices = [0, 0, 0]\n'
            '    point3f[] positions = [(nan, 0, 0), (1e30, 0, 0), (0, 0, 0)]\n    float3[] scales = [(1, 1, 1), (1, 1, 1), (0, 0, 0)]\n'
            '    def Sphere "Proto"\n    {\n    }\n}\n')),
        Case("time samples far outside the range", "times.usda", usda(
            'def Xform "Mover"\n{\n    double3 xformOp:translate.timeSamples = {-1e300: (0, 0, 0), 1e300: (5, 0, 0)}\n'
            '    uniform token[] xformOpOrder = ["xformOp:translate"]\n    def Sphere "Ball"\n    {\n    }\n}\n',
            "    startTimeCode = 0\n    endTimeCode = 10")),
        Case("absurd camera", "camera.usda", usda(
            'def Camera "Cam"\n{\n    float focalLength = 0\n    float horizontalAperture = 0\n'
            '    float2 clippingRange = (100, 0.001)\n}\n' + GOOD_MESH)),
        Case("material inputs of unknown and wrong types (fuzzer find)", "inputs.usda", usda(
            'def Sphere "Ball" (prepend apiSchemas = ["MaterialBindingAPI"])\n{\n    rel material:binding = </Look>\n}\n'
            'def Material "Look"\n{\n    token outputs:surface.connect = </Look/Surface.outputs:surface>\n'
            '    def Shader "Surface"\n    {\n        uniform token info:id = "UsdPreviewSurface"\n'
            '        color6f inputs:diffuseColor = (1, 0, 0)\n        string inputs:metallic = "shiny"\n'
            '        float inputs:roughness = nan\n        float3 inputs:emissiveColor = (inf, 0, 0)\n'
            '        token outputs:surface\n    }\n}\n')),
        Case("text that is not UTF-8", "latin1.usda", usda(
            'def Xform "Tagged" (doc = "caf\xe9")\n{\n    string note = "na\xefve"\n    token kind = "\xff\xfe"\n'
            '    asset custom:file = @./\xe9t\xe9.png@\n}\n', '    doc = "r\xe9sum\xe9"').decode().encode("latin-1")),
        Case("MaterialX document that is not XML", "mtlx_garbage.zip", mtlx_asset(b"<materialx><<<" + bytes(300))),
        Case("MaterialX document including itself", "mtlx_self.zip",
             mtlx_asset(mtlx('<xi:include href="looks.mtlx" />' + MTLX_SURFACE.format(inputs="")))),
        Case("MaterialX include outside the folder", "mtlx_escape.zip",
             mtlx_asset(mtlx('<xi:include href="../../../etc/passwd" />' + MTLX_SURFACE.format(inputs="")))),
        Case("MaterialX values of the wrong type and a node cycle", "mtlx_values.zip", mtlx_asset(mtlx(
            '<nodegraph name="g"><multiply name="a" type="color3"><input name="in1" type="color3" nodename="b" />'
            '</multiply><add name="b" type="color3"><input name="in1" type="color3" nodename="a" /></add>'
            '<output name="out" type="color3" nodename="a" /></nodegraph>'
            + MTLX_SURFACE.format(inputs='<input name="base" type="float" value="much" /><input name="base_color" '
                                         'type="color3" nodegraph="g" output="out" /><input name="metalness" '
                                         'type="float" value="1e999" /><input name="opacity" type="color3" value="1, 2" />')))),
        Case("MaterialX image of a texture that is not an image", "mtlx_image.zip", mtlx_asset(mtlx(
            '<image name="i" type="color3"><input name="file" type="filename" value="tex.png" /></image>'
            + MTLX_SURFACE.format(inputs='<input name="base_color" type="color3" nodename="i" />')),
            **{"tex.png": b"not a PNG\n" * 40})),
        Case("binary garbage", "garbage.usdc", bytes(random.Random(7).getrandbits(8) for _ in range(4096))),
        Case("crate magic, no body", "magic.usdc", b"PXR-USDC" + bytes(80)),
        Case("crate with corrupt values (fuzzer find)", "fuzzed.usdc", fuzzed_crate(), mentions="unpacking a value"),
    ]
    return cases


def mutated_cases() -> list[Case]:
    """Truncated and byte-mutated copies of every bundled .usda and the crate file, seeded."""
    sources = sorted(SCENES_DIR.glob("*.usda")) + [SCENES_DIR / "assets" / "stress_assets.usdc"]
    cases = []
    for source in sources:
        original = source.read_bytes()
        for fraction in TRUNCATIONS:
            cases.append(Case(f"{source.name} cut at {fraction:.0%}", source.name, original[:max(1, int(len(original) * fraction))]))
        generator = random.Random(source.name)
        for index in range(MUTATIONS_PER_FILE):
            data = bytearray(original)
            for _ in range(generator.randint(1, 24)):
                data[generator.randrange(len(data))] = generator.randrange(256)
            cases.append(Case(f"{source.name} mutation {index}", source.name, bytes(data)))
    return cases


ALL_CASES = crafted_cases() + mutated_cases()


@pytest.fixture(scope="module")
def server(start_server):
    return start_server(**SETTINGS)


def assert_refusal(answer: httpx.Response, mentions: str | None = None) -> dict:
    """A 4xx in the API's error shape whose detail names the problem."""
    assert 400 <= answer.status_code < 500 and answer.status_code != 408, answer.text
    assert answer.headers["content-type"] == "application/json", answer.text
    body = answer.json()
    assert isinstance(body["detail"], str) and body["detail"] and "\n" not in body["detail"]
    if answer.status_code == 422:
        assert body.get("problems"), f"a 422 without problems: {body}"
    if mentions:
        assert mentions in body["detail"] or any(mentions in problem for problem in body.get("problems", [])), body
    return body


def healthy_render(server) -> None:
    answer = httpx.post(server.url + "/v1/render", json={"scene": "mirror_room", **FRAME}, timeout=REQUEST_TIMEOUT_S)
    assert answer.status_code == 200, answer.text


def check_answer(server, answer: httpx.Response, mentions: str | None = None) -> None:
    """An image of the requested size, a 4xx naming the problem, or 503 worker_died after which the
    next request succeeds."""
    if answer.status_code == 200:
        image = decode(answer.content, ".png")
        assert image.size == (FRAME["width"], FRAME["height"])
    elif answer.status_code == 503:
        assert answer.json()["error"] == "worker_died", answer.text
        healthy_render(server)
    else:
        assert_refusal(answer, mentions)


@pytest.mark.parametrize("case", ALL_CASES, ids=[case.name for case in ALL_CASES])
def test_hostile_scene_is_refused_or_rendered(server, case):
    upload = httpx.post(server.url + "/v1/scenes", files={"file": (case.filename, case.data)}, timeout=REQUEST_TIMEOUT_S)
    assert upload.status_code in case.upload_statuses, f"{upload.status_code}: {upload.text[:400]}"
    if upload.status_code >= 400:
        assert_refusal(upload, case.mentions)
        return
    scene_id = upload.json()["id"]
    for time_code in (None, 1e12, -1e300):
        body = {"scene": scene_id, **FRAME, **({"time": time_code} if time_code is not None else {})}
        check_answer(server, httpx.post(server.url + "/v1/render", json=body, timeout=REQUEST_TIMEOUT_S), case.mentions)
    check_answer(server, httpx.get(f"{server.url}/v1/scenes/{scene_id}/frame.png",
                                   params={**FRAME, "reflections": "probes"}, timeout=REQUEST_TIMEOUT_S))
    bake = httpx.post(server.url + "/v1/bakes", json={"scene": scene_id, "position": [0, 1, 0], "size": 8},
                      timeout=REQUEST_TIMEOUT_S)
    assert bake.status_code == 201 or 400 <= bake.status_code < 500, bake.text
    assert httpx.delete(f"{server.url}/v1/scenes/{scene_id}", timeout=10).status_code == 204


def test_the_server_still_renders_after_the_corpus(server):
    healthy_render(server)
    workers = httpx.get(server.url + "/readyz", timeout=10).json()["workers"]
    assert all(worker["state"] == "ready" for worker in workers)


def test_thousands_of_usd_errors_answer_promptly_with_a_bounded_list(server):
    """USD raises one error per bad element, each quoting the rest of the line (found by the loader
    fuzzer: a mangled file took 17 s, 11 of them splitting 6450 errors); the answer keeps the first."""
    body = 'def Mesh "M"\n{\n    int[] faceVertexIndices = [' + ", ".join(["(1, 2)"] * 4000) + "]\n}\n"
    started = time.monotonic()
    upload = httpx.post(server.url + "/v1/scenes", files={"file": ("nested.usda", usda(body))}, timeout=REQUEST_TIMEOUT_S)
    elapsed = time.monotonic() - started
    problems = assert_refusal(upload, "Tuple nesting too deep")["problems"]
    assert upload.status_code == 422 and len(problems) <= 20 and max(map(len, problems)) <= 500, len(problems)
    assert elapsed < 15, f"{elapsed:.1f} s"
