"""Round trips of the engine presets (SPEC §4): each preset file read back with its engine's own
lookup (written out here from the engines' sources, not from cubemap/presets.py) gives the raw bake's
radiance per direction: EXR within half precision, .hdr within about 1 %, PNG within 1/255 after
encoding; lightprobe.json is the raw SH9 in three.js' order."""

from __future__ import annotations

import json
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from renderer.cubemap.faces import FACE_NAMES, direction_to_face_texel, face_directions
from renderer.cubemap.layouts import sample_cubemap
from renderer.cubemap.presets import filament_level_count, filament_level_roughness
from renderer.cubemap.sh import radiance_sh9, sh_irradiance
from renderer.encode import read_image, to_srgb8, write_bake
from renderer.engine_files import write_preset
from renderer.errors import BadOption
from renderer.ktx1 import unpack_r11g11b10
from renderer.ktx2 import missing_encoder, write_ktx2_cube

N = 16
REPO_ROOT = Path(__file__).resolve().parents[1]
EXPOSURE = -1.0


@pytest.fixture(scope="module")
def faces() -> np.ndarray:
    """Smooth, direction-dependent radiance (each texel a different colour) with coverage 1."""
    d = face_directions(N)
    rgb = np.stack([2.0 + 1.5 * d[..., 0], 1.0 + 0.8 * d[..., 1] * d[..., 2], 0.5 + 0.4 * d[..., 2] ** 2], axis=-1)
    return np.concatenate([rgb, np.ones_like(rgb[..., :1])], axis=-1).astype(np.float32)


def bake(folder, faces, preset: str) -> list[str]:
    names = write_bake(folder, [faces], "faces", "png", exposure=EXPOSURE)
    return names + write_preset(folder, [faces], preset, radiance_sh9(faces), exposure=EXPOSURE)


def raw_faces(folder) -> np.ndarray:
    return np.stack([read_image(folder / f"{f}.exr")[0] for f in ("px", "nx", "py", "ny", "pz", "nz")])


def three_cube_lookup(images: np.ndarray, d) -> np.ndarray:
    """three.js: textureCube(envMap, vec3(flipEnvMap * d.x, d.yz)) with flipEnvMap = -1, nearest texel."""
    face, s, t = direction_to_face_texel(np.asarray(d) * np.array([-1.0, 1.0, 1.0]))
    n = images.shape[1]
    return images[face, np.minimum((t * n).astype(int), n - 1), np.minimum((s * n).astype(int), n - 1)]


def three_latlong_directions(h: int, w: int) -> np.ndarray:
    """Inverse of three.js' equirectUv (u = atan(z, x)/2pi + 1/2, v = asin(y)/pi + 1/2) at texel
    centres, v = 1 on the file's top row."""
    u = (np.arange(w) + 0.5) / w
    v = 1.0 - (np.arange(h) + 0.5) / h
    longitude, latitude = np.meshgrid(2 * np.pi * (u - 0.5), np.pi * (v - 0.5), indexing="xy")
    return np.stack([np.cos(latitude) * np.cos(longitude), np.sin(latitude), np.cos(latitude) * np.sin(longitude)], -1)


def blender_latlong_directions(h: int, w: int) -> np.ndarray:
    """Blender's equirectangular_to_direction (phi = pi (1 - 2u), theta = pi (1 - v)) at texel centres,
    v = 1 on the top row, then the USD importer's +90 degrees about X undone: stage d = (b_x, b_z, -b_y)."""
    u = (np.arange(w) + 0.5) / w
    v = 1.0 - (np.arange(h) + 0.5) / h
    phi, theta = np.meshgrid(np.pi * (1 - 2 * u), np.pi * (1 - v), indexing="xy")
    b = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], -1)
    return np.stack([b[..., 0], b[..., 2], -b[..., 1]], -1)


def assert_rgbe_close(actual, expected) -> None:
    """Radiance RGBE: 8-bit mantissas under the pixel's shared exponent, so within 1 % of the pixel's
    largest channel (2^-7 of it, truncated)."""
    error = np.abs(np.asarray(actual)[..., :3] - expected)
    assert np.all(error <= 0.01 * expected.max(axis=-1, keepdims=True)), error.max()


def test_three_faces_round_trip(tmp_path, faces):
    names = bake(tmp_path, faces, "three")
    raw = raw_faces(tmp_path)
    dirs = face_directions(N)  # every raw texel's direction
    hdr = np.stack([read_image(tmp_path / f"three_{f}.hdr")[0] for f in ("px", "nx", "py", "ny", "pz", "nz")])
    assert_rgbe_close(three_cube_lookup(hdr, dirs), raw[..., :3])
    png = np.stack([read_image(tmp_path / f"three_{f}.png")[0] for f in ("px", "nx", "py", "ny", "pz", "nz")])
    expected = np.stack([to_srgb8(face, EXPOSURE, "none") for face in raw])[..., :3] / 255.0
    np.testing.assert_allclose(three_cube_lookup(png, dirs)[..., :3], expected, atol=1 / 255 + 1e-6)
    assert {"README.txt", "lightprobe.json", "three_latlong.exr", "three_latlong.hdr"} <= set(names)


@pytest.mark.parametrize("preset, directions", [("three", three_latlong_directions), ("blender", blender_latlong_directions)])
def test_latlong_round_trip(tmp_path, faces, preset, directions):
    bake(tmp_path, faces, preset)
    expected = sample_cubemap(raw_faces(tmp_path), directions(2 * N, 4 * N))[..., :3]
    exr, attributes = read_image(tmp_path / f"{preset}_latlong.exr")
    assert exr.shape == (2 * N, 4 * N, 4) and attributes["envmap"] == "latlong"
    np.testing.assert_allclose(exr[..., :3], expected, rtol=2**-10, atol=1e-3)  # half precision
    assert_rgbe_close(read_image(tmp_path / f"{preset}_latlong.hdr")[0], expected)


def test_three_light_probe_is_the_raw_sh9_in_three_order(tmp_path, faces):
    bake(tmp_path, faces, "three")
    probe = json.loads((tmp_path / "lightprobe.json").read_text())
    sh9 = radiance_sh9(faces)
    assert probe["intensity"] == 1.0
    np.testing.assert_allclose(np.reshape(probe["sh"], (9, 3)), sh9)
    # three.js shGetIrradianceAt (lights_pars_begin), with its constants, at a few normals
    c = np.reshape(probe["sh"], (9, 3))
    n = np.array([[1, 0, 0], [0, -1, 0], [0.6, 0, 0.8]], np.float64)
    x, y, z = n[:, :1], n[:, 1:2], n[:, 2:]
    three = (c[0] * 0.886227 + c[1] * 2 * 0.511664 * y + c[2] * 2 * 0.511664 * z + c[3] * 2 * 0.511664 * x
             + c[4] * 2 * 0.429043 * x * y + c[5] * 2 * 0.429043 * y * z + c[6] * (0.743125 * z * z - 0.247708)
             + c[7] * 2 * 0.429043 * x * z + c[8] * 0.429043 * (x * x - y * y))
    np.testing.assert_allclose(three, sh_irradiance(sh9, n), rtol=1e-4)


def bilinear_latlong(image: np.ndarray, u, v_top) -> np.ndarray:
    """GL's bilinear filter of a lat-long file at (u, v_top), v_top = 0 on the top row: u wraps, rows clamp."""
    h, w = image.shape[:2]
    x, y = np.asarray(u) * w - 0.5, np.clip(np.asarray(v_top) * h - 0.5, 0, h - 1)
    x0, y0 = np.floor(x).astype(int), np.minimum(np.floor(y).astype(int), h - 2)
    fx, fy = (x - x0)[..., None], (y - y0)[..., None]
    at = lambda yy, xx: image[yy, xx % w]  # noqa: E731
    top = at(y0, x0) * (1 - fx) + at(y0, x0 + 1) * fx
    bottom = at(y0 + 1, x0) * (1 - fx) + at(y0 + 1, x0 + 1) * fx
    return top * (1 - fy) + bottom * fy


def godot_lookup(image, d):
    """Godot 4 sky.glsl: panorama_coords = (atan(n.x, -n.z), acos(n.y)), x wrapped to [0, 2pi), / (2pi, pi);
    Godot's axes are the stage's."""
    u = np.mod(np.arctan2(d[..., 0], -d[..., 2]), 2 * np.pi) / (2 * np.pi)
    return bilinear_latlong(image, u, np.arccos(np.clip(d[..., 1], -1, 1)) / np.pi)


def unity_lookup(image, d):
    """Unity Skybox-Panoramic.shader ToRadialCoords: (0.5, 1) - (atan2(z, x) / 2pi, acos(y) / pi), v = 0 on
    the bottom row, of the Unity direction (x, y, -z) (USD importer: the forward axis inverted)."""
    w = d * np.array([1.0, 1.0, -1.0])
    u = 0.5 - np.arctan2(w[..., 2], w[..., 0]) / (2 * np.pi)
    v = 1.0 - np.arccos(np.clip(w[..., 1], -1, 1)) / np.pi
    return bilinear_latlong(image, np.mod(u, 1.0), 1.0 - v)


def unreal_lookup(image, d):
    """Unreal TextureCompressorModule DirectionToLongLat: ((1 + atan2(X, -Z) / pi) / 2, acos(Y) / pi) of
    the cube direction, which TransformSideToWorldSpace gives as (w_x, w_z, w_y) of the UE direction w;
    w = (x, z, y) of the stage direction (UsdToUnreal::ConvertVector, Y-up stage)."""
    w = d[..., [0, 2, 1]]
    cube = w[..., [0, 2, 1]]
    u = (1 + np.arctan2(cube[..., 0], -cube[..., 2]) / np.pi) / 2
    return bilinear_latlong(image, np.mod(u, 1.0), np.arccos(np.clip(cube[..., 1], -1, 1)) / np.pi)


def random_directions(count: int) -> np.ndarray:
    d = np.random.default_rng(7).normal(size=(count, 3))
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


@pytest.mark.parametrize("preset, lookup", [("godot", godot_lookup), ("unity", unity_lookup), ("unreal", unreal_lookup)])
def test_engine_latlong_lookup_gives_the_raw_radiance(tmp_path, faces, preset, lookup):
    """Each engine's documented lookup (written out above from its shader or importer source) of
    PRESET_latlong.exr along 2000 stage directions gives the raw cube's radiance (two bilinear
    resamplings of a smooth field that varies 7:1: 2 %, measured up to 1.2 % near the poles); .hdr
    within RGBE's 1 % more. A wrong axis or mirror is off by tens of per cent."""
    names = bake(tmp_path, faces, preset)
    assert {f"{preset}_latlong.exr", f"{preset}_latlong.hdr", "README.txt"} <= set(names)
    d = random_directions(2000)
    expected = sample_cubemap(raw_faces(tmp_path), d)[..., :3]
    exr, attributes = read_image(tmp_path / f"{preset}_latlong.exr")
    assert exr.shape == (2 * N, 4 * N, 4) and attributes["envmap"] == "latlong"
    np.testing.assert_allclose(lookup(exr, d)[..., :3], expected, rtol=0.02)
    hdr_error = np.abs(lookup(read_image(tmp_path / f"{preset}_latlong.hdr")[0], d)[..., :3] - expected)
    assert np.all(hdr_error <= 0.02 * expected + 0.01 * expected.max(axis=-1, keepdims=True)), hdr_error.max()


@pytest.mark.parametrize("preset, centre, quarter", [
    ("godot", (0, 0, 1), (1, 0, 0)),  # sky.glsl: +Z at u = 1/2, +X at u = 1/4
    ("unity", (1, 0, 0), (0, 0, -1)),  # ToRadialCoords: Unity +X at u = 1/2, Unity +Z (stage -Z) at u = 1/4
    ("unreal", (0, 0, -1), (-1, 0, 0)),  # DirectionToLongLat: UE -Y (stage -Z) at u = 1/2, UE -X at u = 1/4
])
def test_engine_latlong_landmarks(tmp_path, preset, centre, quarter):
    """A cube whose faces are six distinct colours: the file's centre and quarter columns on the horizon
    hold the faces each engine's documentation puts there."""
    colours = np.array([[1, 0, 0], [0, 1, 1], [0, 1, 0], [1, 0, 1], [0, 0, 1], [1, 1, 0]], np.float32)
    cube = np.concatenate([np.broadcast_to(colours[:, None, None], (6, N, N, 3)), np.ones((6, N, N, 1), np.float32)], -1)
    bake(tmp_path, cube, preset)
    exr = read_image(tmp_path / f"{preset}_latlong.exr")[0][..., :3]
    face_of = {tuple(v): FACE_NAMES.index(name) for v, name in zip(np.vstack([np.eye(3), -np.eye(3)])[[0, 3, 1, 4, 2, 5]], FACE_NAMES)}
    for column, axis in ((2 * N, centre), (N, quarter)):
        np.testing.assert_array_equal(exr[N, column], colours[face_of[tuple(float(a) for a in axis)]], err_msg=f"{preset} {axis}")


def rgbd_decode(pixels) -> np.ndarray:
    """Babylon.js fromRGBD: rgb = toLinearSpace(rgb) = rgb^2.2, then rgb / a."""
    p = np.asarray(pixels, np.float64)
    return p[..., :3] ** 2.2 / p[..., 3:]


def test_gltf_lights_image_based_holds_the_mip_chain_and_the_irradiance_sh(tmp_path, faces):
    """EXT_lights_image_based: specularImages[m] are mip m's faces px ... nz as the raw bake's, RGBD
    within 8-bit precision (2 %), down to 16 x 16; irradianceCoefficients evaluated with the real SH
    basis give the raw SH9's irradiance."""
    big = faces.repeat(2, axis=1).repeat(2, axis=2)  # 32 x 32, then 16 x 16 and 8 x 8
    chain = [big, faces, faces[:, ::2, ::2]]
    names = write_preset(tmp_path, chain, "gltf", radiance_sh9(big))
    asset = json.loads((tmp_path / "gltf_ibl.gltf").read_text())
    assert asset["asset"]["version"] == "2.0" and asset["extensionsUsed"] == ["EXT_lights_image_based"]
    assert asset["scenes"][asset["scene"]]["extensions"]["EXT_lights_image_based"] == {"light": 0}
    light = asset["extensions"]["EXT_lights_image_based"]["lights"][0]
    assert light["rotation"] == [0, 0, 0, 1] and light["intensity"] == 1 and light["specularImageSize"] == 2 * N
    assert len(light["specularImages"]) == 2, "the chain stops at 16 x 16"
    for m, level in enumerate(light["specularImages"]):
        for f, index in enumerate(level):
            uri = asset["images"][index]["uri"]
            assert uri in names and uri == f"gltf_specular_{m}_{FACE_NAMES[f]}.png"
            decoded = rgbd_decode(read_image(tmp_path / uri)[0])
            np.testing.assert_allclose(decoded, chain[m][f, ..., :3], rtol=0.02, atol=0.002)
    c = np.asarray(light["irradianceCoefficients"])
    n = random_directions(50)
    x, y, z = n[:, :1], n[:, 1:2], n[:, 2:]
    basis = [0.282095 + 0 * x, 0.488603 * y, 0.488603 * z, 0.488603 * x, 1.092548 * x * y, 1.092548 * y * z,
             0.315392 * (3 * z * z - 1), 1.092548 * x * z, 0.546274 * (x * x - y * y)]
    np.testing.assert_allclose(sum(b * c[k] for k, b in enumerate(basis)), sh_irradiance(radiance_sh9(big), n), rtol=1e-5)


def test_raw_writes_no_engine_files_and_bad_presets_are_refused(tmp_path, faces):
    assert write_preset(tmp_path, [faces], "raw", radiance_sh9(faces)) == []
    with pytest.raises(BadOption, match="preset must be one of raw, three, blender, godot, unity, unreal, filament, gltf "):
        write_preset(tmp_path, [faces], "maya", radiance_sh9(faces))


def test_bake_pngs_are_srgb_radiance_without_a_tone_map(tmp_path, faces):
    write_bake(tmp_path, [faces], "cross", "png", exposure=EXPOSURE)
    png = read_image(tmp_path / "px.png")[0][..., :3]
    linear = np.clip(faces[0, ..., :3] * 2.0**EXPOSURE, 0, 1)
    srgb = np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * linear ** (1 / 2.4) - 0.055)
    np.testing.assert_allclose(png, srgb, atol=0.5 / 255 + 1e-3)
    assert (tmp_path / "cross.png").is_file()


KTX2_IDENTIFIER = b"\xabKTX 20\xbb\r\n\x1a\n"
VK_FORMAT_ASTC_4X4_SFLOAT_BLOCK = 1000066000  # UASTC HDR 4x4 is stored as ASTC 4x4 HDR blocks
needs_ktx2_encoder = pytest.mark.skipif(missing_encoder() is not None, reason=f"{missing_encoder()}")


@needs_ktx2_encoder
def test_ktx2_cube_holds_every_level_of_the_chain_as_astc_hdr_blocks(tmp_path, faces):
    """The KTX 2.0 header and level index (KTX 2.0 spec, section 3): a cube (faceCount 6) of N x N with
    the three given levels, each 6 faces of ceil(n/4)^2 16-byte blocks, no supercompression. Its texels
    round trip through three.js' KTX2Loader in api_tests/test_engine_presets.py."""
    chain = [faces, faces[:, ::2, ::2], faces[:, ::4, ::4]]
    write_ktx2_cube(tmp_path / "cube.ktx2", chain)
    data = (tmp_path / "cube.ktx2").read_bytes()
    assert data[:12] == KTX2_IDENTIFIER
    vk_format, _, width, height, depth, layers, face_count, level_count, scheme = struct.unpack_from("<9I", data, 12)
    assert (vk_format, width, height, depth, layers, face_count, level_count, scheme) == (
        VK_FORMAT_ASTC_4X4_SFLOAT_BLOCK, N, N, 0, 0, 6, 3, 0)
    for m in range(3):
        offset, length, uncompressed = struct.unpack_from("<3Q", data, 80 + 24 * m)
        blocks = ((max(1, N >> m) + 3) // 4) ** 2
        assert length == uncompressed == 6 * blocks * 16 and offset + length <= len(data), m


@needs_ktx2_encoder
def test_ktx2_cube_refuses_a_chain_that_does_not_halve(tmp_path, faces):
    with pytest.raises(BadOption, match="KTX2 level 1 is 16 texels wide, not 8"):
        write_ktx2_cube(tmp_path / "cube.ktx2", [faces, faces])


def test_a_missing_ktx2_encoder_is_one_line_naming_it(tmp_path, faces, monkeypatch):
    monkeypatch.setenv("KTX2_NODE_MODULES", str(tmp_path / "absent"))
    with pytest.raises(BadOption, match=r"preset three needs the KTX2 encoder: npm package\(s\) ktx2-encoder, ktx-parse "
                                        r"not in .*absent \(npm ci; or set KTX2_NODE_MODULES\)"):
        bake(tmp_path, faces, "three")
    assert not (tmp_path / "three_px.png").exists()


def test_filament_files_are_cmgen_ktx1_cubes_and_prescaled_sh(tmp_path, faces):
    """KTX 1.1 header (identifier, endianness, GL_R11F_G11F_B10F, a cube of N x N), cmgen's chain (N down to
    16: 3 levels for 64), each level's imageSize and texels (R11F_G11F_B10F keeps 6 or 5 mantissa bits:
    within 2^-7 / 2^-6 relative) and sh.txt, whose sum F_k p_k(n) is the raw SH9's E(n)/pi to 1e-9."""
    big = faces.repeat(4, axis=1).repeat(4, axis=2)  # 64 x 64
    chain = [big, faces.repeat(2, axis=1).repeat(2, axis=2), faces]
    sh9 = radiance_sh9(big)
    names = write_preset(tmp_path, [big], "filament", sh9, filament_levels=chain)
    assert {"filament_ibl.ktx", "filament_skybox.ktx", "sh.txt", "README.txt"} <= set(names)
    for name, levels in (("filament_ibl.ktx", chain), ("filament_skybox.ktx", [big])):
        data = (tmp_path / name).read_bytes()
        assert data[:12] == b"\xabKTX 11\xbb\r\n\x1a\n"
        header = struct.unpack_from("<13I", data, 12)
        assert header[:12] == (0x04030201, 0x8C3A, 4, 0x1907, 0x8C3A, 0x1907, 64, 64, 0, 0, 6, len(levels)), header
        offset = 64 + header[12]
        for m, level in enumerate(levels):
            side = 64 >> m
            (image_size,) = struct.unpack_from("<I", data, offset)
            assert image_size == side * side * 4, (name, m)
            texels = np.frombuffer(data, "<u4", 6 * side * side, offset + 4).reshape(6, side, side)
            np.testing.assert_allclose(unpack_r11g11b10(texels), level[..., :3], rtol=2**-6, err_msg=f"{name} {m}")
            offset += 4 + 6 * image_size
        assert offset == len(data)
    coefficients = np.array([[float(v) for v in line[1:line.index(")")].split(",")]
                             for line in (tmp_path / "sh.txt").read_text().splitlines()])
    n = np.random.default_rng(3).normal(size=(50, 3))
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    x, y, z = n[:, :1], n[:, 1:2], n[:, 2:]
    polynomials = [1 + 0 * x, y, z, x, y * x, y * z, 3 * z * z - 1, z * x, x * x - y * y]  # Filament's shader
    np.testing.assert_allclose(sum(p * coefficients[k] for k, p in enumerate(polynomials)),
                               sh_irradiance(sh9, n) / np.pi, rtol=1e-9, atol=1e-12)


def test_filament_chain_follows_cmgen_levels_and_roughness():
    """cmgen: N down to 16 (to 1 when N <= 16); level m of L at perceptual roughness r with Filament's shader
    lod (L - 1) r (2 - r) = m."""
    assert [filament_level_count(n) for n in (8, 16, 32, 64, 256)] == [4, 5, 2, 3, 5]
    for levels in (3, 5):
        for m in range(levels):
            r = filament_level_roughness(m, levels)
            assert abs((levels - 1) * r * (2 - r) - m) < 1e-12, (levels, m)


def test_filament_preset_refuses_a_chain_of_the_wrong_length(tmp_path, faces):
    with pytest.raises(BadOption, match="the filament preset needs 5 prefiltered levels"):
        write_preset(tmp_path, [faces], "filament", radiance_sh9(faces), filament_levels=[faces])


def test_filament_ibl_levels_are_prefiltered_at_cmgens_roughness(tmp_path):
    """A real bake (cubemap_markers, 64 x 64): filament_ibl.ktx level 0 is the raw faces (R11F_G11F_B10F
    precision) and level 1 (32 x 32) is the GGX convolution of the raw level 0 at cmgen's roughness
    1 - sqrt(1/2) = 0.293 (tests/ggx_reference.py): measured 33.7 dB (peak = the reference's largest
    radiance), against 7.8 dB at the bake's own mapping m/(L - 1) = 0.5. Level 2 (16 x 16, roughness 1)
    is left to the prefilter's own accuracy tests (64 samples over small saturated markers: 16.9 dB)."""
    from ggx_reference import prefilter_reference

    scene = REPO_ROOT / "service" / "bundled_scenes" / "cubemap_markers.usda"
    subprocess.run([sys.executable, "-m", "renderer", "bake", str(scene), "--probe", "/World/MarkerProbe", "--size", "64",
                    "--preset", "filament", "--quiet", "--out", str(tmp_path)], check=True, cwd=REPO_ROOT)
    raw = raw_faces(tmp_path)[..., :3].astype(np.float64)
    data = (tmp_path / "filament_ibl.ktx").read_bytes()
    offset = 64 + struct.unpack_from("<I", data, 60)[0]
    levels = []
    for m in range(2):
        side = 64 >> m
        levels.append(unpack_r11g11b10(np.frombuffer(data, "<u4", 6 * side * side, offset + 4).reshape(6, side, side)))
        offset += 4 + 6 * side * side * 4
    np.testing.assert_allclose(levels[0], raw, rtol=2**-6, atol=1e-4)  # roughness 0 through the prefilter: ~1e-5 leaks

    def psnr(roughness: float) -> float:
        reference = prefilter_reference(raw, roughness, 32)[0]
        return float(10 * np.log10(reference.max() ** 2 / np.mean((levels[1] - reference) ** 2)))

    at_filament, at_linear = psnr(filament_level_roughness(1, 3)), psnr(0.5)
    print(f"filament_ibl.ktx level 1: {at_filament:.1f} dB at r = 0.293, {at_linear:.1f} dB at r = 0.5")
    assert at_filament >= 30.0 and at_filament >= at_linear + 15.0, (at_filament, at_linear)
