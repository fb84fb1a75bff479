"""HTTP overhead of the service, measured beside the in-process engine in one run.

    .venv/bin/python bench/http.py [--url URL] [--requests 16] [--concurrency 1,2,4]

For a 640×360 PNG frame of mirror_room and a 128² face bake of its room probe: latency p50, p95, p99
and throughput over HTTP at each concurrency, beside the same work on a RenderEngine in this process
(render + PNG encode; bake into a temporary folder). `overhead` is the HTTP p50 over the engine's
p50; `worker p50` is the Server-Timing worker time, so `p50 − worker p50` is what the server, the
queue and the pipe to the worker add. Engine calls and single-client requests alternate, so drift on a
shared machine hits both alike; concurrency above 1 is HTTP only (compare its req/s with `engine
req/s`, the engine's rate times the server's workers). Without --url a local server is started
(PROBE_* settings from the environment, one worker by default).
"""

from __future__ import annotations

import sys
from pathlib import Path

# This file is named http.py: keep its folder off the path so `import http` finds the standard library.
BENCH_DIR = Path(__file__).resolve().parent
sys.path[:] = [entry for entry in sys.path if Path(entry or ".").resolve() != BENCH_DIR]
REPO = BENCH_DIR.parent
sys.path.insert(0, str(REPO))

import argparse  # noqa: E402
import os  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from concurrent.futures import ThreadPoolExecutor  # noqa: E402

import httpx  # noqa: E402

os.environ.setdefault("EGL_PLATFORM", "surfaceless")

FRAME = {"scene": "mirror_room", "width": 640, "height": 360, "format": "png"}
BAKE = {"scene": "mirror_room", "probe": "/World/RoomProbe", "size": 128, "layout": "faces"}


def percentile(values: list[float], fraction: float) -> float:
    ordered = sorted(values)
    position = fraction * (len(ordered) - 1)
    low = int(position)
    high = min(low + 1, len(ordered) - 1)
    return ordered[low] + (ordered[high] - ordered[low]) * (position - low)


def worker_ms(answer: httpx.Response) -> float:
    for entry in answer.headers.get("server-timing", "").split(", "):
        name, _, duration = entry.partition(";dur=")
        if name == "worker":
            return float(duration.split(";")[0])
    return float("nan")


def post(http: httpx.Client, path: str, body: dict, expect: int) -> tuple[float, float]:
    """One request: (latency ms, Server-Timing worker ms)."""
    started = time.perf_counter()
    answer = http.post(path, json=body)
    elapsed = (time.perf_counter() - started) * 1000.0
    if answer.status_code != expect:
        raise SystemExit(f"{path}: {answer.status_code} {answer.text[:200]}")
    return elapsed, worker_ms(answer)


def summary(samples: list[tuple[float, float]], wall_s: float) -> dict:
    latencies = [latency for latency, _ in samples]
    return {"p50": percentile(latencies, 0.5), "p95": percentile(latencies, 0.95), "p99": percentile(latencies, 0.99),
            "worker_p50": statistics.median(worker for _, worker in samples), "throughput": len(samples) / wall_s}


def measure_concurrent(url: str, path: str, body: dict, requests: int, concurrency: int, expect: int) -> dict:
    """`requests` requests spread over `concurrency` clients, each on its own connection."""

    def client(count: int) -> list[tuple[float, float]]:
        with httpx.Client(base_url=url, timeout=600) as http:
            return [post(http, path, body, expect) for _ in range(count)]

    shares = [requests // concurrency + (1 if k < requests % concurrency else 0) for k in range(concurrency)]
    started = time.perf_counter()
    with ThreadPoolExecutor(concurrency) as pool:
        samples = [sample for part in pool.map(client, shares) for sample in part]
    return summary(samples, time.perf_counter() - started)


class InProcess:
    """The frame and the bake on a RenderEngine in this process."""

    def __init__(self, scenes_dir: Path):
        from renderer.encode import encode_png
        from renderer.engine import RenderEngine
        from renderer.options import BakeOptions, RenderOptions

        self.engine = RenderEngine()
        self.encode_png = encode_png
        self.scenes_dir = str(scenes_dir)
        self.scene = str(scenes_dir / f"{FRAME['scene']}.usda")
        self.frame_options = RenderOptions(width=FRAME["width"], height=FRAME["height"]).validate()
        self.bake_options = BakeOptions(probe=BAKE["probe"], size=BAKE["size"], layout=BAKE["layout"]).validate()

    def frame(self) -> None:
        result = self.engine.render(self.scene, self.frame_options, asset_root=self.scenes_dir)
        self.encode_png(result.image, exposure=self.frame_options.exposure, tonemap=self.frame_options.tonemap)

    def bake(self) -> None:
        with tempfile.TemporaryDirectory() as folder:
            self.engine.bake(self.scene, self.bake_options, Path(folder), asset_root=self.scenes_dir)


def measure_side_by_side(url: str, work, path: str, body: dict, requests: int, expect: int) -> tuple[list[float], dict]:
    """Engine calls and single-client HTTP requests alternate, after one warm-up of each."""
    engine_ms, samples = [], []
    http_s = 0.0
    with httpx.Client(base_url=url, timeout=600) as http:
        work()
        post(http, path, body, expect)
        for _ in range(requests):
            started = time.perf_counter()
            work()
            engine_ms.append((time.perf_counter() - started) * 1000.0)
            started = time.perf_counter()
            samples.append(post(http, path, body, expect))
            http_s += time.perf_counter() - started
    return engine_ms, summary(samples, http_s)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--url", help="a running server (default: start a local one)")
    parser.add_argument("--requests", type=int, default=16, help="requests per row")
    parser.add_argument("--concurrency", default="1,2,4", help="comma-separated client counts")
    args = parser.parse_args()
    levels = sorted({1} | {int(level) for level in args.concurrency.split(",")})

    server = None
    url = args.url
    if url is None:
        from api_tests.support import LocalServer

        settings = {"workers": os.environ.get("PROBE_WORKERS", 1), "queue_size": max(levels) * 2}
        server = LocalServer(settings, Path(tempfile.mkdtemp(prefix="bench-http-"))).start()
        url = server.url
    works = (("frame 640×360", "frame", "/v1/render", FRAME, 200), ("bake 6×128²", "bake", "/v1/bakes", BAKE, 201))
    rows, engine_p50 = [], {}
    try:
        ready = httpx.get(url + "/readyz", timeout=30).json()
        in_process = InProcess(REPO / "service" / "bundled_scenes")
        for name, method, path, body, expect in works:
            engine_ms, single = measure_side_by_side(url, getattr(in_process, method), path, body, args.requests, expect)
            engine_p50[name] = statistics.median(engine_ms)
            for level in levels:
                row = single if level == 1 else measure_concurrent(url, path, body, args.requests, level, expect)
                rows.append((name, level, row))
        in_process.engine.close()
    finally:
        if server is not None:
            server.stop()

    workers = len(ready["workers"])
    print(f"server: {url}, {workers} worker(s), {ready['gl_renderer']}; {args.requests} requests per row")
    header = (f"{'work':<15} {'clients':>7} {'p50 ms':>8} {'p95 ms':>8} {'p99 ms':>8} {'req/s':>7} "
              f"{'worker p50':>10} {'engine p50':>10} {'overhead':>8} {'engine req/s':>12}")
    print(header)
    print("-" * len(header))
    for name, level, row in rows:
        print(f"{name:<15} {level:>7} {row['p50']:>8.1f} {row['p95']:>8.1f} {row['p99']:>8.1f} {row['throughput']:>7.2f} "
              f"{row['worker_p50']:>10.1f} {engine_p50[name]:>10.1f} {row['p50'] / engine_p50[name]:>7.2f}× "
              f"{1000.0 * workers / engine_p50[name]:>12.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
