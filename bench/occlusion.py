"""Frames with and without occlusion culling (FramePass.occlusion_culling), interleaved in one run.

    .venv/bin/python bench/occlusion.py [--width 1280 --height 720 --repeat 5]

Scenes: the wall scene of tests/usd_builders.py (wall_scene) with a 16 x 10 grid of 2304-triangle
spheres behind the wall, seen from /Front (everything but the wall hidden) and from /Back
(everything visible); the bundled stress scene at time 6. Each culled frame follows a culled
frame of the same view (its history). Prints median wall ms of each, culled / full, the culled
frame's draws_occluded and triangles_drawn, and whether the two images are bit-equal. The machine
is shared: read the ratios.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("EGL_PLATFORM", "surfaceless")
REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402

from renderer.engine import RenderEngine  # noqa: E402
from renderer.options import RenderOptions  # noqa: E402
from tests.usd_builders import wall_scene  # noqa: E402

STRESS = str(REPO / "service" / "bundled_scenes" / "stress.usda")


def compare(engine: RenderEngine, scene: str, options: RenderOptions, repeat: int, label: str) -> None:
    frames: dict[bool, list[float]] = {True: [], False: []}
    images, stats = {}, {}
    for culled in (True, False):  # compilation, and the culled view's first history
        engine.frame_pass.occlusion_culling = culled
        engine.render(scene, options)
    for _ in range(repeat):
        for culled in (True, False):
            engine.frame_pass.occlusion_culling = culled
            start = time.perf_counter()
            result = engine.render(scene, options)
            frames[culled].append((time.perf_counter() - start) * 1e3)
            images[culled], stats[culled] = result.image, result.stats
    on, off = statistics.median(frames[True]), statistics.median(frames[False])
    print(f"  {label:22s} full {off:7.1f} ms, culled {on:7.1f} ms, culled / full {on / off:.2f}, "
          f"occluded {stats[True]['draws_occluded']} draws, triangles {stats[False]['triangles_drawn']} -> "
          f"{stats[True]['triangles_drawn']}, bit-equal {np.array_equal(images[True], images[False])}")
    engine.frame_pass.occlusion_culling = True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--width", type=int, default=1280)
    parser.add_argument("--height", type=int, default=720)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    engine = RenderEngine()
    print(f"{args.width}x{args.height}, 4x MSAA, reflections none, medians of {args.repeat} interleaved frames "
          f"({engine.gl_renderer})")
    with tempfile.TemporaryDirectory() as folder:
        wall = Path(folder) / "wall.usda"
        wall_scene(wall, columns=16, rows=10, sphere_rings=24, sphere_segments=48)
        for camera in ("/Front", "/Back"):
            compare(engine, str(wall), RenderOptions(width=args.width, height=args.height, camera=camera,
                                                     reflections="none"), args.repeat, f"wall {camera}")
    compare(engine, STRESS, RenderOptions(width=args.width, height=args.height, time=6.0, reflections="none"),
            args.repeat, "stress")
    engine.close()


if __name__ == "__main__":
    main()
