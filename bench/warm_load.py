"""First and second load of a scene in new processes, through the scene cache (renderer/scene/cache.py).

    .venv/bin/python bench/warm_load.py [--scene service/bundled_scenes/stress.usda] [--repeat 5]

Each run starts a process that loads the scene into a RenderEngine and syncs its first frame's
buffers (engine.load + GpuScene.sync: what a frame or bake pays before drawing), timed inside the
process: `none` without a cache, `first` into an empty cache folder, `second` a new process on the
folder `first` filled. The three alternate, --repeat times; medians and ratios are printed. The
machine is shared: read the ratios.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def load_once(scene: str, cache_dir: str | None) -> dict:
    os.environ.setdefault("EGL_PLATFORM", "surfaceless")
    sys.path.insert(0, str(REPO))
    from renderer.engine import RenderEngine

    engine = RenderEngine(cache_dir=cache_dir)
    start = time.perf_counter()
    loaded = engine.load(scene)
    loaded.gpu.sync(loaded.stage.evaluate(None))
    engine.ctx.finish()
    ms = (time.perf_counter() - start) * 1e3
    hits = engine.cache.hits if engine.cache is not None else 0
    engine.close()
    return {"ms": ms, "hits": hits}


def run(scene: str, cache_dir: str | None) -> dict:
    command = [sys.executable, __file__, "--child", scene] + ([cache_dir] if cache_dir else [])
    answer = subprocess.run(command, check=True, capture_output=True, text=True, timeout=600)
    return json.loads(answer.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scene", default=str(REPO / "service" / "bundled_scenes" / "stress.usda"))
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(load_once(args.child[0], args.child[1] if len(args.child) > 1 else None)))
        return
    runs: dict[str, list[float]] = {"none": [], "first": [], "second": []}
    for _ in range(args.repeat):
        runs["none"].append(run(args.scene, None)["ms"])
        with tempfile.TemporaryDirectory() as folder:
            runs["first"].append(run(args.scene, folder)["ms"])
            second = run(args.scene, folder)
            assert second["hits"] > 0, "the second process found nothing in the cache"
            runs["second"].append(second["ms"])
    median = {name: statistics.median(values) for name, values in runs.items()}
    print(f"{Path(args.scene).name}: load + first buffers, medians of {args.repeat} interleaved new processes")
    for name, ms in median.items():
        print(f"  {name:7s} {ms:8.1f} ms")
    print(f"  second / none  {median['second'] / median['none']:.2f}x (target <= 0.25)")
    print(f"  second / first {median['second'] / median['first']:.2f}x")


if __name__ == "__main__":
    main()
