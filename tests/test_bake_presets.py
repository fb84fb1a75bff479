"""Round trips of the engine presets (SPEC §4): each preset file read back with its engine's own
lookup (written out here from the engines' sources, not from cubemap/presets.py) gives the raw bake's
radiance per direction: EXR within half precision, .hdr within about 1 %, PNG within 1/255 after
encoding; lightprobe.json is the raw SH9 in three.js' order."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest

from renderer.cubemap.faces import direction_to_face_texel, face_directions
from renderer.cubemap.layouts import sample_cubemap
from renderer.cubemap.sh import radiance_sh9, sh_irradiance
from renderer.encode import read_image, to_srgb8, write_bake
from renderer.engine_files import write_preset
from renderer.errors import BadOption
from renderer.ktx2 import missing_encoder, write_ktx2_cube

N = 16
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


def test_raw_writes_no_engine_files_and_bad_presets_are_refused(tmp_path, faces):
    assert write_preset(tmp_path, [faces], "raw", radiance_sh9(faces)) == []
    with pytest.raises(BadOption, match="preset must be one of raw, three, blender"):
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
    monkeypatch.setenv("PROBE_NODE_MODULES", str(tmp_path / "absent"))
    with pytest.raises(BadOption, match=r"preset three needs the KTX2 encoder: npm package\(s\) ktx2-encoder, ktx-parse "
                                        r"not in .*absent \(npm ci; or set PROBE_NODE_MODULES\)"):
        bake(tmp_path, faces, "three")
    assert not (tmp_path / "three_px.png").exists()
