"""GGX prefilter accuracy and cost, side by side in one process on the running GL driver.

    .venv/bin/python bench/prefilter.py [--sizes 32,64,128] [--checker-sizes 64] [--timing-sizes 128,256,512] [--repeat 5]
                                        [--variants 32:1,64:0,64:0:1,64/32:0]

Per variant SAMPLES[/NARROW]:LOD_BIAS[:SOURCE_LEVELS] (renderer/capture/prefilter.py's SAMPLE_COUNT,
NARROW_SAMPLE_COUNT (default SAMPLES: every level alike), LOD_BIAS and Prefilter's source_levels,
default all; the first is the original prefilter, the second 64 samples on every level, the third that
reading only the source's level 0, the fourth today's): accuracy, per face size, of the engine's Prefilter of
tests/ggx_reference.py's synthetic cube map, every level of at least 8 texels a side against that
file's dense numpy quadrature (PSNR in dB after a sigma = 1 texel blur on both; the fitted roughness
as a ratio to the level's nominal m / (M - 1)); the same PSNR for that file's fine checker (no
roughness to fit on it); cost, per face size, the median ms (ctx.finish() included) of one probe's
prefilter, variants interleaved, beside the worst level's accuracy where that size's was measured.
"""

from __future__ import annotations

import argparse
import shlex
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from ggx_reference import (  # noqa: E402
    chain_references,
    checker_source,
    level_scores,
    prefiltered_levels,
    synthetic_source,
)
from renderer.capture.prefilter import Prefilter  # noqa: E402
from renderer.gl.context import create_gl_context  # noqa: E402
from renderer.gl.framebuffer import CubeTarget  # noqa: E402


def prefilter_variant(ctx, variant: str) -> Prefilter:
    """SAMPLES[/NARROW]:LOD_BIAS[:SOURCE_LEVELS] as a Prefilter."""
    counts, bias, *levels = variant.split(":")
    samples, narrow = (counts + "/" + counts).split("/")[:2]
    return Prefilter(ctx, int(samples), float(bias), int(levels[0]) if levels else None, int(narrow))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="32,64,128")
    parser.add_argument("--checker-sizes", default="64")
    parser.add_argument("--timing-sizes", default="128,256,512")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--variants", default="32:1,64:0,64:0:1,64/32:0")
    args = parser.parse_args()
    print("$ .venv/bin/python bench/prefilter.py " + shlex.join(sys.argv[1:]))
    ctx = create_gl_context()
    variants = {v: prefilter_variant(ctx, v) for v in args.variants.split(",")}
    worst: dict[tuple[int, str], str] = {}  # (size, variant) -> "min dB / worst fit"
    print("\n| face size | variant | level | roughness | PSNR dB | fitted / nominal roughness |\n|---|---|---|---|---|---|")
    for size in (int(s) for s in args.sizes.split(",")):
        references = chain_references(synthetic_source(size))
        for name, prefilter in variants.items():
            chain = prefiltered_levels(ctx, prefilter, synthetic_source(size))
            scores = level_scores(chain, references)
            for (level, db, ratio), ref in zip(scores, references, strict=True):
                print(f"| {size} | {name} | {level} | {ref.roughness:.3f} | {db:.1f} | {ratio:.3f} |")
            ratio = max((r for _, _, r in scores), key=lambda r: abs(r - 1.0))
            worst[size, name] = f"{min(db for _, db, _ in scores):.1f} / {ratio:.3f}"
    print("\n| checker face size | level | roughness | " + " | ".join(f"{v} dB" for v in variants) + " |")
    print("|---" * (len(variants) + 3) + "|")
    for size in (int(s) for s in args.checker_sizes.split(",")):
        references = chain_references(checker_source(size))
        columns = [level_scores(prefiltered_levels(ctx, p, checker_source(size)), references) for p in variants.values()]
        for k, ref in enumerate(references):
            print(f"| {size} | {ref.level} | {ref.roughness:.3f} | " + " | ".join(f"{c[k][1]:.1f}" for c in columns) + " |")
    print("\n| face size | " + " | ".join(f"{v} ms | {v} min dB / worst fit" for v in variants) + " |")
    print("|---" * (2 * len(variants) + 1) + "|")
    for size in (int(s) for s in args.timing_sizes.split(",")):
        source = ctx.texture_cube((size, size), 4, synthetic_source(size).astype("f2").tobytes(), dtype="f2")
        chain = CubeTarget(ctx, size, "bench-prefilter", color_mips=True, with_depth=False)
        times: dict[str, list[float]] = {v: [] for v in variants}
        for _ in range(args.repeat + 1):  # the first round warms up
            for name, prefilter in variants.items():
                ctx.finish()
                start = time.perf_counter()
                prefilter.run(source, size, chain)
                ctx.finish()
                times[name].append(1e3 * (time.perf_counter() - start))
        print(f"| {size} | " + " | ".join(f"{statistics.median(t[1:]):.1f} | {worst.get((size, v), '—')}"
                                          for v, t in times.items()) + " |")
        chain.release()
        source.release()


if __name__ == "__main__":
    main()
