"""Image encoding: linear radiance -> 8-bit sRGB PNG or OpenEXR (half/float, RGBA, header
attributes, MIP levels), atomic file writes, and the files of a probe bake (SPEC §4).

Arrays are (H, W, C) float, row 0 = the first (top) row of the file. EXR keeps linear radiance;
PNG applies exposure and a tone map, then the sRGB curve.

PNG encoder: a minimal PNG writer on zlib (filter Sub on every row, zlib level 1), chosen with
bench/encode.py. Measured on this 2-core machine (RGBA8, time and size as ratios to
OpenImageIO's PNG writer at its default level): zlib level 1 took 0.17-0.24 of the time for
1.5-1.7x the bytes, the same size as OIIO at its level 1, which took 0.5-0.8; levels 2-3 were
within noise of level 1 in time, level 6 took 0.3-0.5 for 0.97x the bytes.
"""

from __future__ import annotations

import os
import struct
import tempfile
import time
import uuid
import zlib
from contextlib import contextmanager

import numpy as np
import OpenImageIO as oiio

from .cubemap.faces import FACE_NAMES
from .cubemap.layouts import check_faces, to_cross, to_cube, to_latlong
from .errors import BadOption
from .options import BAKE_FORMATS, BAKE_TONEMAP, LAYOUTS, TONEMAPS

PIXEL_TYPES = ("half", "float")
EXR_COMPRESSIONS = ("none", "zip", "zips", "rle", "piz", "pxr24", "b44", "b44a", "dwaa", "dwab")
ENVMAPS = {"cube": "CubeFace Environment", "latlong": "LatLong Environment"}  # OpenEXR envmap via OIIO
PNG_ZLIB_LEVEL = 1
EXR_TILE = 64  # tile size of MIP-mapped EXR files, texels
HALF_MAX = 65504.0  # largest finite half float


# ---------------------------------------------------------------------------- tone and sRGB


def _aces_narkowicz_in_place(x: np.ndarray) -> None:
    """Krzysztof Narkowicz's fit of the ACES RRT+ODT (2016), without his 0.6 pre-scale:
    f(x) = x(2.51x + 0.03) / (x(2.43x + 0.59) + 0.14), clamped to [0, 1]; x >= 0 float32."""
    denominator = x * np.float32(2.43)
    denominator += np.float32(0.59)
    denominator *= x
    denominator += np.float32(0.14)
    numerator = x * np.float32(2.51)
    numerator += np.float32(0.03)
    x *= numerator
    with np.errstate(invalid="ignore"):
        x /= denominator
    np.fmin(x, np.float32(1.0), out=x)  # fmin: an infinite input (inf/inf = NaN) maps to 1


def _reinhard_in_place(x: np.ndarray) -> None:
    """x / (1 + x) for x >= 0."""
    x /= x + np.float32(1.0)


_TONEMAP_CURVES = {"none": lambda x: None, "aces": _aces_narkowicz_in_place, "reinhard": _reinhard_in_place}


def _tonemapped_rgb(linear: np.ndarray, exposure_ev: float, tonemap: str) -> np.ndarray:
    """A new float32 (H, W, 3) array: max(0, RGB * 2^exposure_ev) through the tone map (NaN -> 0)."""
    if tonemap not in _TONEMAP_CURVES:
        raise BadOption(f"tonemap must be one of {', '.join(TONEMAPS)} (got {tonemap!r})")
    rgb = np.multiply(linear[..., :3], np.float32(2.0**exposure_ev), dtype=np.float32)
    np.fmax(rgb, np.float32(0.0), out=rgb)
    _TONEMAP_CURVES[tonemap](rgb)
    return rgb


def apply_exposure_tonemap(linear, exposure_ev: float = 0.0, tonemap: str = "aces") -> np.ndarray:
    """max(0, RGB * 2^exposure_ev) through the tone map (none | aces | reinhard); channels after
    the third (alpha) pass unchanged. Returns float32 of the input's shape."""
    a = np.asarray(linear)
    result = a.astype(np.float32, copy=True)
    result[..., :3] = _tonemapped_rgb(a, exposure_ev, tonemap)
    return result


def linear_to_srgb(linear) -> np.ndarray:
    """The sRGB OETF on values clamped to [0, 1]: 12.92 v for v <= 0.0031308, else
    1.055 v^(1/2.4) - 0.055."""
    v = np.clip(np.asarray(linear, np.float64), 0.0, 1.0)
    return np.where(v <= 0.0031308, 12.92 * v, 1.055 * np.power(v, 1.0 / 2.4) - 0.055)


# linear value quantised to 16 bits -> sRGB code; within 0.05 of a code of the exact curve
_SRGB8_STEPS = 65535
_SRGB8_TABLE = np.round(255.0 * linear_to_srgb(np.arange(_SRGB8_STEPS + 1) / _SRGB8_STEPS)).astype(np.uint8)


def to_srgb8(linear_rgba, exposure_ev: float = 0.0, tonemap: str = "aces", alpha: bool = True) -> np.ndarray:
    """8-bit display pixels (H, W, 3 or 4) uint8: tone-mapped sRGB colour, linear alpha
    (255 where the image has none)."""
    a = _check_image(linear_rgba)
    rgb = _tonemapped_rgb(a, exposure_ev, tonemap)
    np.fmin(rgb, np.float32(1.0), out=rgb)
    rgb *= np.float32(_SRGB8_STEPS)
    rgb += np.float32(0.5)
    codes = np.take(_SRGB8_TABLE, rgb.astype(np.uint16))
    if not alpha:
        return codes
    pixels = np.empty(a.shape[:2] + (4,), np.uint8)
    pixels[..., :3] = codes
    if a.shape[2] < 4:
        pixels[..., 3] = 255
    else:
        pixels[..., 3] = np.clip(a[..., 3], 0.0, 1.0) * 255.0 + 0.5
    return pixels


# ---------------------------------------------------------------------------- PNG


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


def png_from_pixels(pixels: np.ndarray, level: int = PNG_ZLIB_LEVEL) -> bytes:
    """A PNG file of 8-bit pixels (H, W, 3 or 4) uint8: colour type 2 or 6, one IDAT of every
    row with the Sub filter (byte minus the same byte of the pixel to its left, mod 256)."""
    if pixels.dtype != np.uint8 or pixels.ndim != 3 or pixels.shape[2] not in (3, 4):
        raise BadOption(f"PNG pixels must be (H, W, 3 or 4) uint8 (got {pixels.dtype} {pixels.shape})")
    height, width, channels = pixels.shape
    rows = pixels.reshape(height, width * channels)
    filtered = np.empty((height, width * channels + 1), np.uint8)
    filtered[:, 0] = 1  # filter type Sub
    filtered[:, 1 : channels + 1] = rows[:, :channels]
    np.subtract(rows[:, channels:], rows[:, :-channels], out=filtered[:, channels + 1 :])
    header = struct.pack(">IIBBBBB", width, height, 8, 6 if channels == 4 else 2, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + _png_chunk(b"IHDR", header)
        + _png_chunk(b"IDAT", zlib.compress(filtered.tobytes(), level))
        + _png_chunk(b"IEND", b"")
    )


def encode_png(linear_rgba, exposure: float = 0.0, tonemap: str = "aces", alpha: bool = True) -> bytes:
    """PNG bytes of linear radiance (H, W, 3 or 4): exposure (EV), tone map, sRGB, 8 bits."""
    return png_from_pixels(to_srgb8(linear_rgba, exposure, tonemap, alpha))


def write_png(path, linear_rgba, exposure: float = 0.0, tonemap: str = "aces", alpha: bool = True) -> None:
    """encode_png into a file, atomically."""
    data = encode_png(linear_rgba, exposure, tonemap, alpha)
    with atomic_target(path) as temporary:
        with open(temporary, "xb") as f:
            f.write(data)


# ---------------------------------------------------------------------------- EXR


def _check_image(image) -> np.ndarray:
    a = np.asarray(image)
    if a.ndim != 3 or a.shape[2] not in (3, 4) or a.shape[0] < 1 or a.shape[1] < 1:
        raise BadOption(f"an image must be (H, W, 3 or 4) (got shape {a.shape})")
    return a


def _set_attribute(spec: oiio.ImageSpec, name: str, value) -> None:
    """str -> string, int -> int, float -> float, 3 numbers -> vector, 16 numbers -> matrix."""
    if isinstance(value, str):
        spec.attribute(name, value)
    elif isinstance(value, bool) or value is None:
        raise BadOption(f"EXR attribute {name} must be a string or number (got {value!r})")
    elif isinstance(value, (int, np.integer)):
        spec.attribute(name, int(value))
    elif isinstance(value, (float, np.floating)):
        spec.attribute(name, float(value))
    else:
        numbers = tuple(float(v) for v in np.asarray(value, np.float64).reshape(-1))
        kinds = {3: "vector", 16: "matrix"}
        if len(numbers) not in kinds:
            raise BadOption(f"EXR attribute {name} must be a string, a number, 3 or 16 numbers (got {value!r})")
        spec.attribute(name, oiio.TypeDesc(kinds[len(numbers)]), numbers)


def exr_level_shapes(height: int, width: int) -> list[tuple[int, int]]:
    """OpenEXR's MIPMAP_LEVELS with ROUND_DOWN: level l is max(1, H >> l) x max(1, W >> l),
    down to 1 x 1."""
    shapes = [(height, width)]
    while shapes[-1] != (1, 1):
        h, w = shapes[-1]
        shapes.append((max(1, h // 2), max(1, w // 2)))
    return shapes


def _area_average(image: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Box-filter an image down to `shape` (each output texel the mean of its block of input)."""
    for axis, size in enumerate(shape):
        starts = (np.arange(size) * image.shape[axis]) // size
        counts = np.diff(np.append(starts, image.shape[axis]))
        sums = np.add.reduceat(image, starts, axis=axis)
        image = sums / counts.reshape((-1, 1, 1) if axis == 0 else (1, -1, 1))
    return image


def _exr_levels(image: np.ndarray, mips) -> list[np.ndarray]:
    """All OpenEXR MIP levels: level 0, the given levels 1.. (each of OpenEXR's size), then box
    filtered levels down to 1 x 1."""
    shapes = exr_level_shapes(*image.shape[:2])
    levels = [image] + [_check_image(m) for m in mips]
    if len(levels) > len(shapes):
        raise BadOption(f"an image of {image.shape[1]}x{image.shape[0]} has only {len(shapes)} MIP levels (got {len(levels)})")
    for level, (m, shape) in enumerate(zip(levels, shapes)):
        if m.shape[:2] != shape or m.shape[2] != image.shape[2]:
            raise BadOption(f"MIP level {level} must be {shape[1]}x{shape[0]} with {image.shape[2]} channels (got shape {m.shape})")
    while len(levels) < len(shapes):
        levels.append(_area_average(np.asarray(levels[-1], np.float64), shapes[len(levels)]))
    return levels


@contextmanager
def atomic_target(path):
    """A fresh temporary path in the target's folder, with the target's extension (writers pick
    the format from it), moved onto the target with os.replace when the block succeeds and
    removed when it fails."""
    path = os.fspath(path)
    folder, name = os.path.split(os.path.abspath(path))
    temporary = os.path.join(folder, f".{name}.{uuid.uuid4().hex[:12]}{os.path.splitext(name)[1]}")
    try:
        yield temporary
        os.replace(temporary, path)
    except BaseException:
        if os.path.exists(temporary):
            os.unlink(temporary)
        raise


def write_exr(path, linear_rgba, attributes: dict | None = None, pixel_type: str = "half", compression: str = "zip",
              envmap: str | None = None, mips=()) -> None:
    """An OpenEXR file of linear pixels (H, W, 3 or 4) -> channels R, G, B(, A), written atomically.

    attributes: header name -> str | int | float | 3 numbers | 16 numbers. envmap: "cube" or
    "latlong" writes OpenEXR's `envmap` header attribute. Half files clamp values to +-65504 (the
    largest finite half) rather than store infinities. mips: MIP levels 1, 2, ... in OpenEXR's
    sizes (exr_level_shapes); when given, the file is tiled and MIP-mapped and the levels past
    the last given one are box filtered down to 1 x 1.
    """
    image = _check_image(linear_rgba)
    if pixel_type not in PIXEL_TYPES:
        raise BadOption(f"pixel type must be one of {', '.join(PIXEL_TYPES)} (got {pixel_type!r})")
    if compression not in EXR_COMPRESSIONS:
        raise BadOption(f"EXR compression must be one of {', '.join(EXR_COMPRESSIONS)} (got {compression!r})")
    if envmap is not None and envmap not in ENVMAPS:
        raise BadOption(f"envmap must be one of {', '.join(ENVMAPS)} (got {envmap!r})")
    levels = _exr_levels(image, mips) if len(mips) else [image]
    mipmapped = len(levels) > 1
    with atomic_target(path) as temporary:
        out = oiio.ImageOutput.create(temporary)
        if out is None:
            raise OSError(f"cannot create an EXR writer: {oiio.geterror()}")
        for level, pixels in enumerate(levels):
            spec = oiio.ImageSpec(pixels.shape[1], pixels.shape[0], pixels.shape[2], pixel_type)
            spec.channelnames = ("R", "G", "B", "A")[: pixels.shape[2]]
            if pixels.shape[2] == 4:
                spec.alpha_channel = 3
            spec.attribute("compression", compression)
            if envmap is not None:
                spec.attribute("textureformat", ENVMAPS[envmap])
            if mipmapped:  # OIIO writes MIP levels into tiled files of a texture format only
                spec.tile_width = spec.tile_height = EXR_TILE
                if envmap is None:
                    spec.attribute("textureformat", "Plain Texture")
            for name, value in (attributes or {}).items():
                _set_attribute(spec, name, value)
            mode = "create" if level == 0 else "appendmiplevel"
            values = np.ascontiguousarray(pixels, np.float32)
            if pixel_type == "half":  # beyond the largest half a value would be stored as infinity
                values = np.clip(values, -HALF_MAX, HALF_MAX)
            if not out.open(temporary, spec, mode) or not out.write_image(values):
                message = out.geterror()
                out.close()
                raise OSError(f"cannot write {path}: {message}")
        if not out.close():
            raise OSError(f"cannot write {path}: {out.geterror()}")


def encode_exr(linear_rgba, attributes: dict | None = None, pixel_type: str = "half", compression: str = "zip",
               envmap: str | None = None) -> bytes:
    """write_exr into memory (through a temporary file: OpenImageIO's Python API has no memory
    output)."""
    with tempfile.TemporaryDirectory(prefix="encode-exr-") as folder:
        path = os.path.join(folder, "image.exr")
        write_exr(path, linear_rgba, attributes, pixel_type, compression, envmap)
        with open(path, "rb") as f:
            return f.read()


def write_hdr(path, linear_rgb) -> None:
    """A Radiance RGBE (.hdr) file of linear RGB (H, W, 3 or 4; alpha dropped), row 0 on top, written
    atomically by OpenImageIO (8-bit mantissas with a shared exponent: about 1 % precision)."""
    image = np.ascontiguousarray(_check_image(linear_rgb)[..., :3], np.float32)
    with atomic_target(path) as temporary:
        out = oiio.ImageOutput.create(temporary)
        if out is None:
            raise OSError(f"cannot create an HDR writer: {oiio.geterror()}")
        spec = oiio.ImageSpec(image.shape[1], image.shape[0], 3, "float")
        if not out.open(temporary, spec) or not out.write_image(image):
            message = out.geterror()
            out.close()
            raise OSError(f"cannot write {path}: {message}")
        if not out.close():
            raise OSError(f"cannot write {path}: {out.geterror()}")


def write_text(path, text: str) -> None:
    """A UTF-8 text file, written atomically."""
    with atomic_target(path) as temporary:
        with open(temporary, "x", encoding="utf-8") as f:
            f.write(text)


def read_image(path, miplevel: int = 0) -> tuple[np.ndarray, dict]:
    """(pixels (H, W, C) float32, header attributes) of any image OpenImageIO reads, values as
    stored (PNG colour is not premultiplied on reading). The EXR envmap attribute appears as
    attributes["envmap"] = "cube" | "latlong"."""
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)
    inp = oiio.ImageInput.open(os.fspath(path), config)
    if inp is None:
        raise OSError(f"cannot read {path}: {oiio.geterror()}")
    try:
        if not inp.seek_subimage(0, miplevel):
            raise OSError(f"{path} has no MIP level {miplevel}")
        spec = inp.spec()
        pixels = inp.read_image(0, miplevel, 0, spec.nchannels, "float")
        if pixels is None:
            raise OSError(f"cannot read {path}: {inp.geterror()}")
        attributes = {a.name: a.value for a in spec.extra_attribs}
    finally:
        inp.close()
    textureformat = attributes.get("textureformat")
    envmap = {v: k for k, v in ENVMAPS.items()}.get(textureformat) if isinstance(textureformat, str) else None
    if envmap is not None:
        attributes["envmap"] = envmap
    return np.asarray(pixels, np.float32).reshape(spec.height, spec.width, spec.nchannels), attributes


# ---------------------------------------------------------------------------- bake files


def _layout_levels(make_layout, faces_mips: list[np.ndarray]) -> tuple[np.ndarray, list[np.ndarray]]:
    """A layout's level 0 and its further levels when every one has OpenEXR's MIP size
    (power-of-two faces); otherwise no further levels."""
    images = [make_layout(level) for level in faces_mips]
    shapes = exr_level_shapes(*images[0].shape[:2])
    fits = len(images) <= len(shapes) and all(image.shape[:2] == shape for image, shape in zip(images, shapes))
    return images[0], images[1:] if fits else []


def opaque(faces: np.ndarray) -> np.ndarray:
    """RGB with alpha 1: an LDR or engine file is a complete environment (coverage stays in the EXR faces)."""
    return np.concatenate([faces[..., :3], np.ones_like(faces[..., :1])], axis=-1)


def write_bake(out_dir, faces_mips, layout: str = "faces", fmt: str = "exr", pixel_type: str = "half",
               attributes: dict | None = None, exposure: float = 0.0, tonemap: str = BAKE_TONEMAP) -> list[str]:
    """Write a baked cubemap's files into out_dir; return their names in writing order.

    faces_mips: (6, n, n, 4) linear RGBA arrays, level 0 first (the GGX mip chain, if any).
    Always written: px.exr ... nz.exr and px_mip1.exr ... for every further level. fmt png adds
    px.png ... (and px_mip1.png ...); then the layout: `cube` -> cube.exr, `latlong` -> latlong.exr,
    `cross` -> cross.exr or cross.png. The single-file EXR layouts carry the mip chain as EXR MIP
    levels when each level has OpenEXR's size for it (power-of-two faces); otherwise only level 0.
    PNG files hold sRGB-encoded radiance after exposure, clamped (tonemap `none` unless asked), alpha
    255 on the faces (coverage stays in the EXR files), 0 in the cross's unused cells.
    attributes go into every EXR header (with `envmap` on cube.exr and latlong.exr).
    """
    if layout not in LAYOUTS:
        raise BadOption(f"layout must be one of {', '.join(LAYOUTS)} (got {layout!r})")
    if fmt not in BAKE_FORMATS:
        raise BadOption(f"format must be one of {', '.join(BAKE_FORMATS)} (got {fmt!r})")
    if fmt == "png" and layout in ("cube", "latlong"):
        raise BadOption(f"layout {layout} is EXR only")
    if not faces_mips:
        raise BadOption("a bake needs at least one level of faces")
    levels = [check_faces(level) for level in faces_mips]
    os.makedirs(out_dir, exist_ok=True)
    names: list[str] = []

    def emit(name: str, write, *args, **kwargs) -> None:
        write(os.path.join(out_dir, name), *args, **kwargs)
        names.append(name)

    def level_suffix(m: int) -> str:
        return f"_mip{m}" if m else ""

    for m, faces in enumerate(levels):
        for f, face_name in enumerate(FACE_NAMES):
            emit(f"{face_name}{level_suffix(m)}.exr", write_exr, faces[f], attributes, pixel_type)

    if fmt == "png":
        opaque_levels = [opaque(level) for level in levels]
        for m, faces in enumerate(opaque_levels):
            for f, face_name in enumerate(FACE_NAMES):
                emit(f"{face_name}{level_suffix(m)}.png", write_png, faces[f], exposure, tonemap)
        if layout == "cross":
            emit("cross.png", write_png, to_cross(opaque_levels[0]), exposure, tonemap)
        return names

    single_file = {"cube": (to_cube, "cube"), "latlong": (to_latlong, "latlong"), "cross": (to_cross, None)}
    if layout in single_file:
        make_layout, envmap = single_file[layout]
        image, mips = _layout_levels(make_layout, levels)
        emit(f"{layout}.exr", write_exr, image, attributes, pixel_type, envmap=envmap, mips=mips)
    return names


# ---------------------------------------------------------------------------- frames


def encode_frame(image: np.ndarray, stats: dict, fmt: str, exposure: float = 0.0, tonemap: str = "aces",
                 attributes: dict | None = None, alpha: bool = True) -> bytes:
    """A rendered frame's file bytes, the one path every caller takes: PNG (exposure, tone map,
    sRGB, alpha or not) or EXR (linear half RGBA with `attributes`); its time, ms, is written
    into stats["phases_ms"]["encode"]."""
    start = time.perf_counter()
    if fmt == "png":
        data = encode_png(image, exposure, tonemap, alpha)
    elif fmt == "exr":
        data = encode_exr(image, attributes, pixel_type="half")
    else:
        raise BadOption(f"frame format must be png or exr (got {fmt!r})")
    stats.setdefault("phases_ms", {})["encode"] = (time.perf_counter() - start) * 1e3
    return data
