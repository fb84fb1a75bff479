"""Frames with and without a depth pre-pass (FramePass.depth_prepass), interleaved in one run.

    .venv/bin/python bench/depth_prepass.py [--width 1280 --height 720 --repeat 5]

The stress scene at time 6 with reflections none and probes (gs, 128^2): median shade ms, its
shade.depth and shade.opaque parts, the ratio of the pre-pass frame's shade to the plain one, and
whether the two images are bit-equal. The machine is shared: read the ratios.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
from pathlib import Path

os.environ.setdefault("EGL_PLATFORM", "surfaceless")
REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402

from renderer.engine import RenderEngine  # noqa: E402
from renderer.options import RenderOptions  # noqa: E402

STRESS = str(REPO / "service" / "bundled_scenes" / "stress.usda")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--width", type=int, default=1280)
    parser.add_argument("--height", type=int, default=720)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    engine = RenderEngine()
    print(f"stress.usda {args.width}x{args.height}, 4x MSAA, medians of {args.repeat} interleaved frames "
          f"({engine.gl_renderer})")
    for reflections in ("none", "probes"):
        options = RenderOptions(width=args.width, height=args.height, reflections=reflections, time=6.0,
                                strategy="gs", probe_size=128)
        stats: dict[bool, list[dict]] = {False: [], True: []}
        images: dict[bool, np.ndarray] = {}
        for k in range(args.repeat + 1):  # the first of each: compilation
            for prepass in (False, True):
                engine.frame_pass.depth_prepass = prepass
                result = engine.render(STRESS, options)
                images[prepass] = result.image
                if k:
                    stats[prepass].append(result.stats)
        engine.frame_pass.depth_prepass = False
        shade = {}
        for prepass, runs in stats.items():
            shade[prepass] = statistics.median(s["phases_ms"]["shade"] for s in runs)
            depth = statistics.median(s["parts_ms"].get("shade.depth", 0.0) for s in runs)
            opaque = statistics.median(s["parts_ms"]["shade.opaque"] for s in runs)
            print(f"  {reflections:6s} {'pre-pass' if prepass else 'plain':8s} shade {shade[prepass]:7.1f} ms "
                  f"(shade.depth {depth:6.1f}, shade.opaque {opaque:6.1f})")
        print(f"  {reflections:6s} pre-pass / plain {shade[True] / shade[False]:.2f}x, "
              f"bit-equal: {np.array_equal(images[True], images[False])}")
    engine.close()


if __name__ == "__main__":
    main()
