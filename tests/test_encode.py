"""PNG and EXR encoding, bake files and the manifest, read back with OpenImageIO and, for the
headers and the PNG stream, with small independent decoders written here."""

import json
import math
import os
import struct
import zlib

import numpy as np
import OpenImageIO as oiio
import pytest

from renderer.cubemap.faces import FACE_NAMES
from renderer.cubemap.layouts import to_cube, to_latlong
from renderer.encode import (
    apply_exposure_tonemap,
    encode_exr,
    encode_png,
    exr_level_shapes,
    linear_to_srgb,
    read_image,
    to_srgb8,
    write_bake,
    write_exr,
    write_png,
)
from renderer.errors import BadOption
from renderer.manifest import build_manifest, provenance, provenance_attributes, write_manifest


def exr_header(data: bytes) -> dict:
    """OpenEXR header attributes: name -> (type name, raw value bytes)."""
    assert data[:4] == b"\x76\x2f\x31\x01"
    pos, attributes = 8, {}
    while data[pos] != 0:
        fields = []
        for _ in range(2):
            end = data.index(b"\0", pos)
            fields.append(data[pos:end].decode())
            pos = end + 1
        (size,) = struct.unpack_from("<i", data, pos)
        attributes[fields[0]] = (fields[1], data[pos + 4 : pos + 4 + size])
        pos += 4 + size
    return attributes


def decode_png(data: bytes) -> np.ndarray:
    """PNG decoder for what encode_png writes (8-bit RGB/RGBA, filters None and Sub): checks
    the signature and every chunk's CRC."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, chunks = 8, {}
    while pos < len(data):
        (length,) = struct.unpack_from(">I", data, pos)
        kind, body = data[pos + 4 : pos + 8], data[pos + 8 : pos + 8 + length]
        (crc,) = struct.unpack_from(">I", data, pos + 8 + length)
        assert crc == zlib.crc32(kind + body) & 0xFFFFFFFF
        chunks.setdefault(kind, b"")
        chunks[kind] += body
        pos += 12 + length
    width, height, depth, colour, _, _, _ = struct.unpack(">IIBBBBB", chunks[b"IHDR"])
    assert depth == 8 and colour in (2, 6) and b"IEND" in chunks
    channels = 4 if colour == 6 else 3
    raw = np.frombuffer(zlib.decompress(chunks[b"IDAT"]), np.uint8).reshape(height, width * channels + 1)
    out = np.zeros((height, width * channels), np.uint8)
    for row in range(height):
        line = raw[row, 1:].copy()
        assert raw[row, 0] in (0, 1)
        if raw[row, 0] == 1:  # Sub: add the reconstructed byte one pixel to the left
            for k in range(channels, line.size):
                line[k] = (int(line[k]) + int(line[k - channels])) & 0xFF
        out[row] = line
    return out.reshape(height, width, channels)


def oiio_decode(path) -> np.ndarray:
    """8-bit pixels as stored: OpenImageIO would otherwise premultiply PNG colour by alpha."""
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)
    inp = oiio.ImageInput.open(str(path), config)
    assert inp is not None, oiio.geterror()
    pixels = inp.read_image("uint8")
    inp.close()
    return pixels


LINEAR_VALUES = np.array([0.0, 0.001, 0.0031308, 0.01, 0.05, 0.18, 0.5, 0.75, 1.0, 2.0])


def ramp_image():
    """(3, 10, 4): each row the linear values in one channel order, alpha a ramp."""
    image = np.zeros((3, LINEAR_VALUES.size, 4), np.float32)
    for row in range(3):
        image[row, :, 0] = LINEAR_VALUES
        image[row, :, 1] = LINEAR_VALUES[::-1]
        image[row, :, 2] = 0.18
        image[row, :, 3] = np.linspace(0, 1, LINEAR_VALUES.size)
    return image


def test_srgb_curve_and_tone_maps():
    np.testing.assert_allclose(linear_to_srgb([0.0, 0.0031308, 0.18, 1.0, 4.0, -1.0]),
                               [0.0, 0.0404500, 0.4613561, 1.0, 1.0, 0.0], atol=1e-6)
    pixel = np.array([[[1.0, 0.5, 0.0, 0.25]]])
    np.testing.assert_allclose(apply_exposure_tonemap(pixel, 0, "none"), pixel)
    np.testing.assert_allclose(apply_exposure_tonemap(pixel, 1, "reinhard")[0, 0], [2 / 3, 0.5, 0.0, 0.25], rtol=1e-6)
    aces_one = 1.0 * (2.51 + 0.03) / (1.0 * (2.43 + 0.59) + 0.14)  # Narkowicz at x = 1: 0.8038
    assert apply_exposure_tonemap(pixel, 0, "aces")[0, 0, 0] == pytest.approx(aces_one, rel=1e-6)
    assert apply_exposure_tonemap(np.full((1, 1, 3), 1e4), 0, "aces")[0, 0, 0] == 1.0
    with pytest.raises(BadOption, match="tonemap must be one of none, aces, reinhard"):
        apply_exposure_tonemap(pixel, 0, "filmic")


def test_png_round_trip_through_openimageio(tmp_path):
    image = ramp_image()
    path = tmp_path / "ramp.png"
    write_png(path, image, exposure=0.0, tonemap="none")
    decoded = oiio_decode(path).astype(float) / 255
    assert decoded.shape == (3, 10, 4)
    np.testing.assert_allclose(decoded[..., :3], linear_to_srgb(image[..., :3]), atol=1 / 255 + 1e-9)
    np.testing.assert_allclose(decoded[..., 3], image[..., 3], atol=0.5 / 255 + 1e-9)  # alpha stays linear

    write_png(path, image, exposure=1.0, tonemap="aces")
    x = image[..., :3] * 2.0
    aces = np.clip(x * (2.51 * x + 0.03) / (x * (2.43 * x + 0.59) + 0.14), 0, 1)
    np.testing.assert_allclose(oiio_decode(path)[..., :3] / 255, linear_to_srgb(aces), atol=1 / 255 + 1e-9)


def test_png_stream_decodes_exactly_with_an_independent_decoder():
    rng = np.random.default_rng(2)
    image = rng.random((7, 13, 4)).astype(np.float32) * 1.2
    for alpha in (True, False):
        data = encode_png(image, 0.0, "reinhard", alpha=alpha)
        np.testing.assert_array_equal(decode_png(data), to_srgb8(image, 0.0, "reinhard", alpha))
    one = encode_png(np.ones((1, 1, 3), np.float32), tonemap="none")
    np.testing.assert_array_equal(decode_png(one), [[[255, 255, 255, 255]]])


def test_exr_half_rgba_with_attributes(tmp_path):
    rng = np.random.default_rng(4)
    image = (rng.random((5, 7, 4)) * 100).astype(np.float32)
    attributes = {"probe:scene": "room", "probe:time": 12.5, "probe:camera": "/World/Cam", "probe:frame": 3,
                  "probe:position": (1.0, 2.0, 3.0), **provenance_attributes(provenance("llvmpipe (LLVM 15)"))}
    data = encode_exr(image, attributes)
    path = tmp_path / "frame.exr"
    path.write_bytes(data)
    inp = oiio.ImageInput.open(str(path))
    spec = inp.spec()
    assert spec.format == oiio.TypeDesc("half") and tuple(spec.channelnames) == ("R", "G", "B", "A")
    inp.close()
    pixels, read_attributes = read_image(path)
    np.testing.assert_allclose(pixels, image, rtol=1e-3)  # half: 11-bit mantissa
    assert read_attributes["probe:scene"] == "room" and read_attributes["probe:camera"] == "/World/Cam"
    assert read_attributes["probe:time"] == 12.5 and read_attributes["probe:frame"] == 3
    assert tuple(read_attributes["probe:position"]) == (1.0, 2.0, 3.0)
    assert read_attributes["provenance:gl_renderer"] == "llvmpipe (LLVM 15)"
    assert read_attributes["provenance:openimageio"] == oiio.__version__
    header = exr_header(data)
    assert header["probe:scene"] == ("string", b"room")
    assert header["compression"] == ("compression", b"\x03")  # ZIP_COMPRESSION
    assert "envmap" not in header and "envmap" not in read_attributes

    write_exr(path, image, pixel_type="float")
    np.testing.assert_array_equal(read_image(path)[0], image)

    bright = np.full((1, 2, 3), 1e6, np.float32)  # a sun's radiance, beyond half's range
    write_exr(path, bright)
    assert read_image(path)[0].max() == 65504.0
    write_exr(path, bright, pixel_type="float")
    assert read_image(path)[0].max() == 1e6


def test_exr_envmap_header_attribute():
    cube = encode_exr(np.zeros((12, 2, 4), np.float32), envmap="cube")
    latlong = encode_exr(np.zeros((4, 8, 3), np.float32), envmap="latlong")
    assert exr_header(cube)["envmap"] == ("envmap", b"\x01")  # Imf::ENVMAP_CUBE
    assert exr_header(latlong)["envmap"] == ("envmap", b"\x00")  # Imf::ENVMAP_LATLONG
    with pytest.raises(BadOption, match="envmap must be one of cube, latlong"):
        encode_exr(np.zeros((4, 8, 3)), envmap="sphere")


def test_files_are_written_atomically(tmp_path):
    path = tmp_path / "a.exr"
    write_exr(path, np.ones((2, 2, 4)))
    write_exr(path, np.full((2, 2, 4), 3.0))  # replaces
    assert read_image(path)[0][0, 0, 0] == 3.0
    with pytest.raises(BadOption, match="EXR attribute probe:bad"):
        write_exr(tmp_path / "b.exr", np.ones((2, 2, 4)), {"probe:bad": [1, 2]})
    with pytest.raises(BadOption, match="pixel type must be one of half, float"):
        write_exr(tmp_path / "c.exr", np.ones((2, 2, 4)), pixel_type="uint8")
    assert sorted(os.listdir(tmp_path)) == ["a.exr"]  # no temporary or partial files left


def test_exr_level_shapes_are_openexr_round_down():
    assert exr_level_shapes(48, 8) == [(48, 8), (24, 4), (12, 2), (6, 1), (3, 1), (1, 1)]
    assert exr_level_shapes(1, 1) == [(1, 1)]


def mip_chain(n, levels):
    rng = np.random.default_rng(n)
    return [rng.random((6, max(1, n >> m), max(1, n >> m), 4)).astype(np.float32) for m in range(levels)]


def test_bake_files_with_mips_as_exr_levels(tmp_path):
    mips = mip_chain(8, 4)  # faces 8, 4, 2, 1
    names = write_bake(tmp_path, mips, "cube", attributes={"probe:scene": "room"})
    face_files = [f"{f}{'' if m == 0 else f'_mip{m}'}.exr" for m in range(4) for f in FACE_NAMES]
    assert names == face_files + ["cube.exr"]
    assert sorted(os.listdir(tmp_path)) == sorted(names)
    level1, attributes = read_image(tmp_path / "px_mip1.exr")
    np.testing.assert_allclose(level1, mips[1][0], rtol=1e-3)
    assert attributes["probe:scene"] == "room"
    for m in range(4):
        np.testing.assert_allclose(read_image(tmp_path / "cube.exr", m)[0], to_cube(mips[m]), rtol=1e-3, atol=1e-6)
    # OpenEXR goes on past face size 1 (1x6 -> 1x3 -> 1x1): box filtered from level 3
    level3 = to_cube(mips[3]).astype(np.float64)
    np.testing.assert_allclose(read_image(tmp_path / "cube.exr", 4)[0], level3.reshape(3, 2, 1, 4).mean(axis=1), rtol=2e-3)
    np.testing.assert_allclose(read_image(tmp_path / "cube.exr", 5)[0], level3.mean(axis=0, keepdims=True), rtol=2e-3)

    names = write_bake(tmp_path / "ll", mips, "latlong", pixel_type="float")
    assert names[-1] == "latlong.exr"
    np.testing.assert_allclose(read_image(tmp_path / "ll" / "latlong.exr", 2)[0], to_latlong(mips[2]), rtol=1e-6)


def test_bake_with_non_power_of_two_faces_keeps_only_level_0_in_the_layout_file(tmp_path):
    mips = mip_chain(6, 3)  # faces 6, 3, 1: the cube's OpenEXR levels would be 6x36, 3x18, 1x9
    write_bake(tmp_path, mips, "cube")
    inp = oiio.ImageInput.open(str(tmp_path / "cube.exr"))
    assert not inp.seek_subimage(0, 1)
    inp.close()
    assert os.path.exists(tmp_path / "nz_mip2.exr")


def test_png_bakes(tmp_path):
    mips = mip_chain(4, 3)
    names = write_bake(tmp_path / "cross", mips, "cross", fmt="png", exposure=0.0, tonemap="none")
    png_faces = [f"{f}{'' if m == 0 else f'_mip{m}'}.png" for m in range(3) for f in FACE_NAMES]
    assert names[18:] == png_faces + ["cross.png"], "PNG asked for: PNG faces beside the cross"
    cross = oiio_decode(tmp_path / "cross" / "cross.png")
    assert cross.shape == (12, 16, 4)
    assert np.all(cross[4:8, :, 3] == 255) and np.all(cross[0:4, 0:4, 3] == 0) and np.all(cross[8:12, 8:16, 3] == 0)
    expected_px = np.round(255 * linear_to_srgb(mips[0][0][:, ::-1, :3]))  # px as a photograph, cell (1, 2)
    np.testing.assert_allclose(cross[4:8, 8:12, :3], expected_px, atol=1)

    names = write_bake(tmp_path / "faces", mips, "faces", fmt="png")
    assert names[18:] == png_faces
    with pytest.raises(BadOption, match="layout latlong is EXR only"):
        write_bake(tmp_path / "bad", mips, "latlong", fmt="png")
    with pytest.raises(BadOption, match="layout must be one of"):
        write_bake(tmp_path / "bad", mips, "sphere")


def test_manifest_has_every_spec_field(tmp_path):
    sh9 = np.arange(27, dtype=float).reshape(9, 3)
    manifest = build_manifest(
        scene="room", time_code=24.0, probe_path="/World/Probe", position=(1, 2, 3), face_size=256,
        layout="cube", pixel_type="half", sh9=sh9, files=["px.exr", "cube.exr", "manifest.json"],
        proxy_box=((-5, 0, -5), (5, 3, 5)), influence_box=((-6, -1, -6), (6, 4, 6)), box_transform=np.eye(4),
        stage_up_axis="Z", mip_count=9, phases_ms={"capture": 12.5}, options={"reflections": "parallax"},
        provenance_info=provenance("llvmpipe"), bake_id="b-1",
    )
    for field in ("schema_version", "id", "scene", "time_code", "probe", "position", "proxy_box", "influence_box",
                  "face_size", "layout", "face_order", "conventions", "up_axis", "pixel_type", "mips", "sh9",
                  "phases_ms", "options", "provenance", "files"):
        assert field in manifest, field
    assert manifest["face_order"] == ["px", "nx", "py", "ny", "pz", "nz"]
    assert manifest["conventions"] == {"faces": "gl-cubemap", "cube": "openexr-cube", "latlong": "openexr-latlong", "cross": "hcross"}
    assert manifest["up_axis"]["rotation"] == "(x, y, z) -> (x, z, -y)"
    assert [m["roughness"] for m in manifest["mips"]] == [m / 8 for m in range(9)]
    assert [m["size"] for m in manifest["mips"]] == [256, 128, 64, 32, 16, 8, 4, 2, 1]
    assert manifest["sh9"]["rgb"][8] == [24.0, 25.0, 26.0]
    assert manifest["proxy_box"] == {"min": [-5.0, 0.0, -5.0], "max": [5.0, 3.0, 5.0]}
    assert set(manifest["provenance"]) == {"renderer", "usd_core", "openimageio", "gl_renderer"}
    assert manifest["provenance"]["renderer"] == "0.1.0"
    assert write_manifest(tmp_path, manifest) == "manifest.json"
    assert json.loads((tmp_path / "manifest.json").read_text()) == manifest
    assert os.listdir(tmp_path) == ["manifest.json"]
    with pytest.raises(BadOption, match="SH9 coefficients must be 9 x 3"):
        build_manifest(scene="s", time_code=0, probe_path=None, position=(0, 0, 0), face_size=8, layout="faces",
                       pixel_type="half", sh9=np.zeros(9), files=[])
    with pytest.raises(BadOption, match="time code must be finite"):
        build_manifest(scene="s", time_code=math.nan, probe_path=None, position=(0, 0, 0), face_size=8,
                       layout="faces", pixel_type="half", sh9=sh9, files=[])
