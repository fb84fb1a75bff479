"""A contact sheet of the USD corpus (../shared/usd-corpus): for each entry file its README names
(folders left out), our frame beside the asset's reference screenshot, one row each, and the
Markdown table that README.md carries, with each entry's load time (open, evaluate, upload:
the first frame's `load` phase) and the median frame_ms of --repeat frames after it.

    python bench/corpus_sheet.py --out DIR [--corpus ../shared/usd-corpus] [--width 320] [--repeat 3]

writes DIR/corpus_sheet.png and prints the table."""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from renderer.encode import png_from_pixels, to_srgb8  # noqa: E402
from renderer.engine import RenderEngine  # noqa: E402
from renderer.options import RenderOptions  # noqa: E402
from test_usd_corpus import corpus_entries, reference_picture  # noqa: E402


def fitted(path: Path, width: int, height: int) -> np.ndarray:
    """An image file as 8-bit RGB, scaled to fit width x height, centred on black."""
    source = oiio.ImageBuf(str(path))
    if source.has_error:
        return np.zeros((height, width, 3), np.uint8)
    spec = source.spec()
    scale = min(width / spec.width, height / spec.height)
    size = (max(1, int(spec.width * scale)), max(1, int(spec.height * scale)))
    resized = oiio.ImageBufAlgo.resize(source, roi=oiio.ROI(0, size[0], 0, size[1], 0, 1, 0, spec.nchannels))
    pixels = resized.get_pixels(oiio.UINT8)[..., :3]
    if pixels.shape[2] == 1:
        pixels = np.repeat(pixels, 3, axis=2)
    cell = np.zeros((height, width, 3), np.uint8)
    top, left = (height - size[1]) // 2, (width - size[0]) // 2
    cell[top:top + size[1], left:left + size[0]] = pixels
    return cell


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="folder for corpus_sheet.png")
    parser.add_argument("--corpus", default=str(ROOT.parent / "shared" / "usd-corpus"))
    parser.add_argument("--width", type=int, default=320, help="width of each picture (16:9)")
    parser.add_argument("--repeat", type=int, default=3, help="frames timed after the first (median)")
    args = parser.parse_args()
    corpus = Path(args.corpus).resolve()
    width, height = args.width, args.width * 9 // 16
    engine = RenderEngine()
    rows, table = [], ["| entry | row | reference | load ms | frame ms |", "| --- | --- | --- | ---: | ---: |"]
    named = [e for e in corpus_entries() if "/schemaTests/" not in e and "/foundation/" not in e]
    options = RenderOptions(width=width, height=height, reflections="sky")
    for entry in named:
        result = engine.render(str(corpus / entry), options)
        load_ms = result.stats["phases_ms"]["load"]
        frame_ms = statistics.median(engine.render(str(corpus / entry), options).stats["frame_ms"] for _ in range(args.repeat))
        engine.evict(str(corpus / entry))
        ours = to_srgb8(result.image, alpha=False)
        reference = reference_picture(corpus, entry)
        rows.append(np.concatenate([ours, fitted(reference, width, height) if reference else np.zeros_like(ours)], axis=1))
        table.append(f"| `{entry}` | {len(rows)} | {f'`{reference.relative_to(corpus)}`' if reference else 'none'} "
                     f"| {load_ms:.0f} | {frame_ms:.0f} |")
    Path(args.out).mkdir(parents=True, exist_ok=True)
    (Path(args.out) / "corpus_sheet.png").write_bytes(png_from_pixels(np.concatenate(rows, axis=0)))
    print("\n".join(table))


if __name__ == "__main__":
    main()
