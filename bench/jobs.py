"""Batch job throughput: the local executor with 1 and 2 workers and the Ray executor with 1 and 2
actors, on the same 48-frame job, in one run.

    .venv/bin/python bench/jobs.py [--scene reflections_showcase] [--time 0:47:1] [--width 640 --height 360] [--repeat 2]

Each configuration renders the whole job into a fresh folder (frame_%04d.exr, half RGBA EXR), the four
interleaved, `--repeat` rounds (each keeps its fastest). Columns:
`wall fps` = frames / wall time of the job, worker start-up (a RenderEngine per worker, shader
compilation, the `auto` strategy measurement) included; `steady fps` = frames after each worker's
first / the time from each worker's first commit to its last, summed over workers as rates;
`item ms` = the median time a worker spent per item (render + EXR encode); `MB/frame` = the mean
encoded frame, the bytes a Ray actor ships to the driver per item. `ray / local` = the local
executor's wall time over the Ray executor's at the same worker count (1.0: no overhead).

Ray runs on a one-node cluster this script starts on 127.0.0.2 (tests/ray_cluster.py: 2 CPUs, a 200 MB
object store) and stops after; without Ray installed only the local rows are printed.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

# bench/ holds http.py: keep it off the path so Ray's `import http` finds the standard library.
BENCH_DIR = Path(__file__).resolve().parent
sys.path[:] = [entry for entry in sys.path if Path(entry or ".").resolve() != BENCH_DIR]
REPO = BENCH_DIR.parent
sys.path[:0] = [str(REPO), str(REPO / "tests")]
os.environ.setdefault("EGL_PLATFORM", "surfaceless")

from renderer.batch import BatchSpec, ItemStore, LocalExecutor, run_batch  # noqa: E402
from renderer.cli import parse_time_range  # noqa: E402
from renderer.options import RenderOptions  # noqa: E402


def measure(spec: BatchSpec, executor, folder: Path) -> dict:
    started = time.perf_counter()
    report = run_batch(spec, folder, executor)
    wall_s = time.perf_counter() - started
    if report.failed:
        raise SystemExit(f"{executor.name}: {len(report.failed)} items failed: {next(iter(report.failed.values()))}")
    records = list(ItemStore(folder).committed().values())
    by_worker: dict[str, list[float]] = {}
    for record in records:
        by_worker.setdefault(record["worker"], []).append(record["finished_unix"])
    # each worker's rate after its first item: (items − 1) / (last − first commit)
    steady = sum((len(t) - 1) / (max(t) - min(t)) for t in by_worker.values() if len(t) > 1 and max(t) > min(t))
    sizes = [(folder / record["files"][0]).stat().st_size for record in records]
    return {"wall_s": wall_s, "wall_fps": len(records) / wall_s, "steady_fps": steady,
            "item_ms": statistics.median(record["timings"]["item_ms"] for record in records),
            "mb_per_frame": statistics.mean(sizes) / 1e6, "workers_seen": len(by_worker)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scene", default="reflections_showcase")
    parser.add_argument("--time", default="0:47:1")
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=360)
    parser.add_argument("--repeat", type=int, default=2, help="rounds; each configuration keeps its fastest run")
    args = parser.parse_args()
    spec = BatchSpec("frames", str(REPO / "service" / "bundled_scenes" / f"{args.scene}.usda"), tuple(parse_time_range(args.time)),
                     RenderOptions(width=args.width, height=args.height))
    have_ray = importlib.util.find_spec("ray") is not None
    if not have_ray:
        print("ray is not installed: local rows only", file=sys.stderr)
    configurations = [(name, workers) for workers in (1, 2) for name in (("local", "ray") if have_ray else ("local",))]
    best: dict[tuple[str, int], dict] = {}
    cluster = None
    with tempfile.TemporaryDirectory(prefix="bench-jobs-") as root:
        try:
            if have_ray:
                from ray_cluster import LoopbackRayCluster

                cluster = LoopbackRayCluster([2]).start()
            for round_index in range(args.repeat):  # configurations interleaved: drift hits all alike
                for name, workers in configurations:
                    if name == "local":
                        executor = LocalExecutor(workers)
                    else:
                        from renderer.batch import RayExecutor

                        executor = RayExecutor(cluster.address, workers, node_ip=cluster.head_ip,
                                               token_file=cluster.token_file)
                    result = measure(spec, executor, Path(root) / f"{name}{workers}-{round_index}")
                    if (name, workers) not in best or result["wall_s"] < best[name, workers]["wall_s"]:
                        best[name, workers] = result
        finally:
            if cluster is not None:
                cluster.stop()
    print(f"python bench/jobs.py --scene {args.scene} --time {args.time} --width {args.width} --height {args.height} "
          f"--repeat {args.repeat}")
    print(f"{len(spec.times)} frames at {args.width}x{args.height}, {os.cpu_count()} CPUs, fastest of {args.repeat} runs each")
    print(f"{'executor':<9}{'workers':>8}{'wall s':>9}{'wall fps':>10}{'steady fps':>12}{'item ms':>9}{'MB/frame':>10}{'ray / local':>13}")
    for name, workers in configurations:
        result = best[name, workers]
        ratio = f"{best['local', workers]['wall_s'] / result['wall_s']:.2f}" if name == "ray" else ""
        print(f"{name:<9}{workers:>8}{result['wall_s']:>9.1f}{result['wall_fps']:>10.2f}{result['steady_fps']:>12.2f}"
              f"{result['item_ms']:>9.0f}{result['mb_per_frame']:>10.2f}{ratio:>13}")


if __name__ == "__main__":
    main()
