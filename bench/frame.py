"""Frame time per phase of the bundled scenes, measured in one process, side by side.

    .venv/bin/python bench/frame.py [--width 1280 --height 720 --repeat 5]

For each scene and reflection mode: the median over --repeat frames (after one warm-up frame) of
frame_ms and of each phase, and the ratio of each mode's frame time to `none` on the same scene.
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

from renderer.engine import RenderEngine  # noqa: E402
from renderer.options import RenderOptions  # noqa: E402

PHASES = ("animate", "capture", "shade", "readback")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--width", type=int, default=1280)
    parser.add_argument("--height", type=int, default=720)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--scenes", default="reflections_showcase,stress")
    parser.add_argument("--modes", default="none,sky,parallax")
    args = parser.parse_args()
    engine = RenderEngine()
    print(f"GL_RENDERER: {engine.gl_renderer}")
    print(f"command: .venv/bin/python bench/frame.py --width {args.width} --height {args.height} --repeat {args.repeat}\n")
    print("| scene | reflections | strategy | frame ms | " + " | ".join(f"{p} ms" for p in PHASES) + " | ratio to none |")
    print("|---|---|---|---|" + "---|" * len(PHASES) + "---|")
    for scene in args.scenes.split(","):
        path = str(REPO / "scenes" / f"{scene}.usda")
        baseline = None
        for mode in args.modes.split(","):
            options = RenderOptions(width=args.width, height=args.height, reflections=mode, time=6.0)
            engine.render(path, options)
            runs = [engine.render(path, options).stats for _ in range(args.repeat)]
            frame = statistics.median(r["frame_ms"] for r in runs)
            phases = [statistics.median(r["phases_ms"][p] for r in runs) for p in PHASES]
            baseline = baseline or frame
            print(f"| {scene} | {mode} | {runs[-1]['strategy']} | {frame:.1f} | "
                  + " | ".join(f"{v:.1f}" for v in phases) + f" | {frame / baseline:.2f} |")
    engine.close()


if __name__ == "__main__":
    main()
