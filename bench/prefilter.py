"""GGX prefilter accuracy and cost, side by side in one process on the running GL driver.

    .venv/bin/python bench/prefilter.py [--sizes 32,64,128] [--timing-sizes 128,256,512] [--repeat 5]
                                        [--variants 32:1,64:0]

Per variant SAMPLES:LOD_BIAS (renderer/capture/prefilter.py's SAMPLE_COUNT and LOD_BIAS; the first is
the original prefilter, the second today's): accuracy, per face size, of the engine's Prefilter of
tests/ggx_reference.py's synthetic cube map, every level of at least 8 texels a side against that
file's dense numpy quadrature (PSNR in dB after a sigma = 1 texel blur on both; the fitted roughness
as a ratio to the level's nominal m / (M - 1)); cost, per face size, the median ms (ctx.finish()
included) of one probe's prefilter, variants interleaved.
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

from ggx_reference import chain_references, level_scores, prefiltered_levels, synthetic_source  # noqa: E402
from renderer.capture.prefilter import Prefilter  # noqa: E402
from renderer.gl.context import create_gl_context  # noqa: E402
from renderer.gl.framebuffer import CubeTarget  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="32,64,128")
    parser.add_argument("--timing-sizes", default="128,256,512")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--variants", default="32:1,64:0")
    args = parser.parse_args()
    print("$ .venv/bin/python bench/prefilter.py " + shlex.join(sys.argv[1:]))
    ctx = create_gl_context()
    variants = {v: Prefilter(ctx, int(v.split(":")[0]), float(v.split(":")[1])) for v in args.variants.split(",")}
    print("\n| face size | samples:bias | level | roughness | PSNR dB | fitted / nominal roughness |\n|---|---|---|---|---|---|")
    for size in (int(s) for s in args.sizes.split(",")):
        references = chain_references(synthetic_source(size))
        for name, prefilter in variants.items():
            chain = prefiltered_levels(ctx, prefilter, synthetic_source(size))
            for (level, db, ratio), ref in zip(level_scores(chain, references), references, strict=True):
                print(f"| {size} | {name} | {level} | {ref.roughness:.3f} | {db:.1f} | {ratio:.3f} |")
    print("\n| face size | " + " | ".join(f"{v} ms" for v in variants) + " |")
    print("|---" * (len(variants) + 1) + "|")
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
        print(f"| {size} | " + " | ".join(f"{statistics.median(t[1:]):.1f}" for t in times.values()) + " |")
        chain.release()
        source.release()


if __name__ == "__main__":
    main()
