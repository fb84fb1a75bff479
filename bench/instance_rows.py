"""What the mesh passes' instance rows cost a frame: whether sharing one upload of world and
normal matrices between passes could pay.

    .venv/bin/python bench/instance_rows.py [--width 1280 --height 720 --repeat 5] [--probe-size 256]

Renders the bundled stress scene at time 6 with reflections none and probes (strategy gs), one
warm-up frame each, then --repeat interleaved frames, timing every InstanceRows.upload (one per
pass that draws: the frame, the shadow map when it is redrawn, each capture) around the call.
Prints per mode the median frame wall_ms, the uploads a frame, the rows they wrote and their
median total ms, and that total's share of the frame.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("EGL_PLATFORM", "surfaceless")
REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from renderer.engine import RenderEngine  # noqa: E402
from renderer.options import RenderOptions  # noqa: E402
from renderer.shading.instances import InstanceRows  # noqa: E402

STRESS = REPO / "service" / "bundled_scenes" / "stress.usda"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--width", type=int, default=1280)
    parser.add_argument("--height", type=int, default=720)
    parser.add_argument("--repeat", type=int, default=5, help="interleaved frames per mode (median)")
    parser.add_argument("--probe-size", type=int, default=256)
    args = parser.parse_args()
    if args.repeat < 1:
        parser.error("--repeat must be positive")
    uploads: list[tuple[float, int]] = []  # (ms, rows) of each upload
    upload = InstanceRows.upload

    def timed(self, items):
        start = time.perf_counter()
        upload(self, items)
        uploads.append(((time.perf_counter() - start) * 1e3, len(items)))

    InstanceRows.upload = timed  # type: ignore[method-assign]
    engine = RenderEngine()
    modes = ("none", "probes")
    options = {mode: RenderOptions(width=args.width, height=args.height, reflections=mode, time=6.0,
                                   probe_size=args.probe_size, strategy="gs") for mode in modes}
    samples: dict[str, list[tuple[float, int, int, float]]] = {mode: [] for mode in modes}
    for mode in modes:
        engine.render(str(STRESS), options[mode])
    for _ in range(args.repeat):
        for mode in modes:
            uploads.clear()
            wall = engine.render(str(STRESS), options[mode]).stats["wall_ms"]
            samples[mode].append((wall, len(uploads), sum(rows for _, rows in uploads), sum(ms for ms, _ in uploads)))
    print(f"$ .venv/bin/python bench/instance_rows.py --width {args.width} --height {args.height} --repeat {args.repeat} "
          f"--probe-size {args.probe_size}")
    print(f"{engine.gl_renderer}; stress.usda at time 6, {args.width}x{args.height}, strategy gs, medians of {args.repeat}")
    print("| reflections | frame wall ms | uploads a frame | rows | upload ms | share of the frame |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    for mode in modes:
        wall, count, rows, ms = (statistics.median(s[k] for s in samples[mode]) for k in range(4))
        print(f"| {mode} | {wall:.1f} | {count:g} | {rows:g} | {ms:.2f} | {ms / wall:.2%} |")


if __name__ == "__main__":
    main()
