"""PNG encoders side by side: OpenImageIO's PNG writer against renderer.encode's zlib writer at
zlib levels 1..6, on 640x360 and 1280x720 RGBA8 frames of a synthetic rendered scene (sky
gradient, perspective checker floor, shaded spheres). Each output is decoded again with
OpenImageIO and must match its input exactly. Prints times and sizes as ratios to OIIO's
default; also the whole encode_png (tone map + sRGB + PNG) and the EXR writer for scale.

    .venv/bin/python bench/encode.py [--repeat K]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time

import numpy as np
import OpenImageIO as oiio

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from renderer.encode import encode_png, png_from_pixels, to_srgb8, write_exr  # noqa: E402


def synthetic_frame(height: int, width: int) -> np.ndarray:
    """Linear RGBA (H, W, 4) float32 that compresses like a rendered frame."""
    v, u = np.mgrid[0:height, 0:width].astype(np.float32)
    u, v = u / width, v / height
    image = np.ones((height, width, 4), np.float32)
    sky = v < 0.45
    image[..., 0] = np.where(sky, 0.3 + 0.4 * v, 0.0)
    image[..., 1] = np.where(sky, 0.5 + 0.3 * v, 0.0)
    image[..., 2] = np.where(sky, 0.9, 0.0)
    depth = 1.0 / np.maximum(v - 0.45, 1e-3)  # floor plane seen in perspective
    checker = (np.floor((u - 0.5) * depth * 4) + np.floor(depth * 2)) % 2
    fade = np.clip(1.5 - depth / 40, 0, 1)
    for c, tint in enumerate((0.8, 0.75, 0.7)):
        image[..., c] = np.where(sky, image[..., c], (0.2 + 0.6 * checker) * tint * fade)
    for cx, cy, r, colour in ((0.3, 0.55, 0.15, (1.0, 0.3, 0.2)), (0.7, 0.5, 0.2, (0.9, 0.9, 0.95))):
        dx, dy = (u - cx) * width / height / r, (v - cy) / r
        inside = dx * dx + dy * dy < 1
        nz = np.sqrt(np.clip(1 - dx * dx - dy * dy, 0, 1))
        shade = np.clip(0.2 + 0.8 * (0.7 * nz - 0.5 * dy + 0.3 * dx), 0, None)
        for c in range(3):
            image[..., c] = np.where(inside, colour[c] * shade, image[..., c])
    return image


def median_ms(run, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        run()
        times.append((time.perf_counter() - start) * 1000)
    return statistics.median(times)


def write_oiio_png(path: str, pixels: np.ndarray, level: int | None) -> None:
    spec = oiio.ImageSpec(pixels.shape[1], pixels.shape[0], pixels.shape[2], "uint8")
    if level is not None:
        spec.attribute("png:compressionLevel", level)
    out = oiio.ImageOutput.create(path)
    if not (out.open(path, spec) and out.write_image(pixels) and out.close()):
        raise RuntimeError(out.geterror())


def write_zlib_png(path: str, pixels: np.ndarray, level: int) -> None:
    with open(path, "wb") as f:
        f.write(png_from_pixels(pixels, level))


def decodes_to(path: str, pixels: np.ndarray) -> bool:
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)
    inp = oiio.ImageInput.open(path, config)
    decoded = inp.read_image("uint8")
    inp.close()
    return decoded is not None and np.array_equal(decoded, pixels)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()
    folder = tempfile.mkdtemp(prefix="bench-encode-")
    path = os.path.join(folder, "frame.png")
    candidates = [("oiio default", lambda p, px: write_oiio_png(p, px, None)), ("oiio level 1", lambda p, px: write_oiio_png(p, px, 1))]
    candidates += [(f"zlib level {level}", lambda p, px, level=level: write_zlib_png(p, px, level)) for level in range(1, 7)]
    print(f"PNG writers, RGBA8, median of {args.repeat}; ratios to 'oiio default' measured in this run")
    for height, width in ((360, 640), (720, 1280)):
        frame = synthetic_frame(height, width)
        pixels = to_srgb8(frame)
        print(f"\n{width}x{height}")
        print(f"  {'writer':<14}{'ms':>8}{'time ratio':>12}{'bytes':>10}{'size ratio':>12}  decodes")
        baseline = None
        for name, write in candidates:
            ms = median_ms(lambda: write(path, pixels), args.repeat)  # noqa: B023 (called before the loop moves on)
            size = os.path.getsize(path)
            baseline = baseline or (ms, size)
            print(f"  {name:<14}{ms:8.1f}{ms / baseline[0]:12.2f}{size:10d}{size / baseline[1]:12.2f}  {decodes_to(path, pixels)}")
        whole = median_ms(lambda: encode_png(frame), args.repeat)  # noqa: B023 (called before the loop moves on)
        exr = median_ms(lambda: write_exr(os.path.join(folder, "frame.exr"), frame), args.repeat)  # noqa: B023 (as above)
        print(f"  encode_png (ACES + sRGB + PNG): {whole:.1f} ms ({whole / baseline[0]:.2f} of oiio default); "
              f"EXR half zip write: {exr:.1f} ms ({exr / baseline[0]:.2f})")
    for name in os.listdir(folder):
        os.unlink(os.path.join(folder, name))
    os.rmdir(folder)


if __name__ == "__main__":
    main()
