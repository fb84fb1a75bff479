"""KTX 1.1 containers (the Khronos KTX File Format Specification 1.1, which Filament's `cmgen` writes and
its Ktx1Reader / web runtime's `Ktx1Bundle` read), written here: no maintained KTX1 writer is on PyPI or
npm (KTX-Software's `pyktx` needs an installed libktx, which Debian 12 does not package; `ktx-parse` is
KTX2 only).

Layout: the 12-byte identifier, 13 little-endian uint32 (endianness 0x04030201, glType, glTypeSize,
glFormat, glInternalFormat, glBaseInternalFormat, pixelWidth, pixelHeight, pixelDepth,
numberOfArrayElements, numberOfFaces, numberOfMipmapLevels, bytesOfKeyValueData), the key/value pairs
(uint32 keyAndValueByteSize, key NUL value, padded to 4 bytes), then per level its uint32 imageSize
(one face's bytes, for a cube) and the faces +X -X +Y -Y +Z -Z, each padded to 4 bytes.

Texels are GL_R11F_G11F_B10F (cmgen's format for KTX): unsigned floats with 5 exponent bits (bias 15, as
half floats) and 6, 6, 5 mantissa bits, packed r | g << 11 | b << 22 into one uint32.
"""

from __future__ import annotations

import struct

import numpy as np

from .encode import atomic_target
from .errors import BadOption

IDENTIFIER = b"\xabKTX 11\xbb\r\n\x1a\n"
ENDIANNESS = 0x04030201
GL_RGB = 0x1907
GL_R11F_G11F_B10F = 0x8C3A
# glType: the KTX spec's would be GL_UNSIGNED_INT_10F_11F_11F_REV (0x8C3B), but Filament's Ktx1Reader
# (toPixelDataType) takes only the value cmgen writes, GL_R11F_G11F_B10F, for these texels
R11G11B10_GL_TYPE = GL_R11F_G11F_B10F
R11G11B10_TYPE_SIZE = 4  # one packed uint32 per texel
R11F_MAX = 65024.0  # the largest finite 11-bit (and 10-bit) unsigned float: 2^15 (1 + 63/64)
B10F_MAX = 64512.0  # 2^15 (1 + 31/32)


def _unsigned_float_bits(values: np.ndarray, mantissa_bits: int, largest: float) -> np.ndarray:
    """Round-to-nearest unsigned floats of `mantissa_bits` (5 exponent bits, bias 15) of values >= 0,
    as uint32: the top bits of the half float (same exponent), negative and NaN to 0, above `largest`
    to `largest`."""
    v = np.nan_to_num(np.clip(values, 0.0, largest), nan=0.0)
    half = v.astype(np.float16).view(np.uint16).astype(np.uint32)
    drop = 10 - mantissa_bits
    bits = (half + (1 << (drop - 1))) >> drop  # round half up; a carry moves into the exponent, as it should
    return np.minimum(bits, (int(np.float16(largest).view(np.uint16)) >> drop))


def pack_r11g11b10(rgb) -> np.ndarray:
    """GL_R11F_G11F_B10F texels (..., ) uint32 of linear RGB (..., 3)."""
    a = np.asarray(rgb, np.float32)
    r = _unsigned_float_bits(a[..., 0], 6, R11F_MAX)
    g = _unsigned_float_bits(a[..., 1], 6, R11F_MAX)
    b = _unsigned_float_bits(a[..., 2], 5, B10F_MAX)
    return r | (g << 11) | (b << 22)


def unpack_r11g11b10(packed) -> np.ndarray:
    """Linear RGB (..., 3) float32 of GL_R11F_G11F_B10F texels (the inverse of pack_r11g11b10 up to rounding)."""
    p = np.asarray(packed, np.uint32)
    channels = [(p & 0x7FF) << 4, ((p >> 11) & 0x7FF) << 4, ((p >> 22) & 0x3FF) << 5]
    return np.stack([c.astype(np.uint16).view(np.float16).astype(np.float32) for c in channels], axis=-1)


def _padded(data: bytes) -> bytes:
    return data + b"\0" * (-len(data) % 4)


def ktx1_cube_bytes(levels, metadata: dict[str, str] | None = None) -> bytes:
    """A KTX1 cube of GL_R11F_G11F_B10F texels: levels[m] is mip m, (6, n, n, >=3) linear RGB in GL face
    order +X -X +Y -Y +Z -Z, row 0 first; each level half the one before. `metadata`: key/value pairs
    (UTF-8, values NUL-terminated as KTX 1.1 recommends)."""
    if not levels:
        raise BadOption("a KTX1 cube needs at least one level")
    size = int(np.asarray(levels[0]).shape[1])
    key_values = b""
    for key, value in (metadata or {}).items():
        pair = key.encode() + b"\0" + value.encode() + b"\0"
        key_values += _padded(struct.pack("<I", len(pair)) + pair)
    header = IDENTIFIER + struct.pack("<13I", ENDIANNESS, R11G11B10_GL_TYPE, R11G11B10_TYPE_SIZE, GL_RGB,
                                      GL_R11F_G11F_B10F, GL_RGB, size, size, 0, 0, 6, len(levels), len(key_values))
    body = [header, key_values]
    for m, level in enumerate(levels):
        faces = np.asarray(level)
        side = max(1, size >> m)
        if faces.shape[:3] != (6, side, side):
            raise BadOption(f"KTX1 level {m} must be 6 faces of {side} x {side} (got {faces.shape[:3]})")
        packed = [pack_r11g11b10(faces[f, ..., :3]).astype("<u4").tobytes() for f in range(6)]
        body.append(struct.pack("<I", len(packed[0])))
        body.extend(_padded(face) for face in packed)
    return b"".join(body)


def write_ktx1_cube(path, levels, metadata: dict[str, str] | None = None) -> None:
    """ktx1_cube_bytes written atomically to `path`."""
    with atomic_target(path) as temporary:
        with open(temporary, "xb") as f:
            f.write(ktx1_cube_bytes(levels, metadata))
