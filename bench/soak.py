"""Soak: leaks over many requests and many engines, with the figures printed.

    .venv/bin/python bench/soak.py [--requests 2000] [--engines 200]

1. A local server (one worker, 64×64 frames at most) takes --requests mixed requests (the mix of
   api_tests/test_soak.py: frames, bakes, uploads, listings, stats); after a warm-up quarter, the
   worker's resident memory and GL objects and both processes' descriptors are sampled every tenth
   of the run, and their growth over the run after warm-up is printed.
2. --engines RenderEngines are created, exercised (frames with probes, a bake with mips) and closed
   in this process; the GL objects each leaves on its context (tests/test_engine_lifecycle.py's
   count) and the growth of this process's resident memory after the first two are printed.
Exit status 1 when a growth passes the tests' limits (10 % over the run, 50 MB over the engines).
"""

from __future__ import annotations

import sys
from pathlib import Path

# bench/http.py would shadow the standard library's `http` (httpx imports it): keep this folder off the path.
BENCH_DIR = Path(__file__).resolve().parent
sys.path[:] = [entry for entry in sys.path if Path(entry or ".").resolve() != BENCH_DIR]
REPO = BENCH_DIR.parent
sys.path[:0] = [str(REPO), str(REPO / "tests")]

import argparse  # noqa: E402
import os  # noqa: E402
import tempfile  # noqa: E402

os.environ.setdefault("EGL_PLATFORM", "surfaceless")

from api_tests.support import LocalServer  # noqa: E402
from api_tests.test_soak import MAX_GROWTH, WARM_UP_FRACTION, mixed_request, snapshot  # noqa: E402
from test_engine_lifecycle import MAX_RSS_GROWTH, close_counting, exercise, left_over, resident_bytes  # noqa: E402


def soak_server(requests: int) -> bool:
    with tempfile.TemporaryDirectory(prefix="soak-") as folder:
        server = LocalServer({"workers": 1, "max_width": 64, "max_height": 64, "max_probe_size": 16}, Path(folder)).start()
        try:
            warm_up = max(16, int(requests * WARM_UP_FRACTION))
            failures = sum(mixed_request(server, index) not in (200, 201) for index in range(warm_up))
            samples = [snapshot(server)]
            step = max(1, (requests - warm_up) // 10)
            for index in range(warm_up, requests):
                failures += mixed_request(server, index) not in (200, 201)
                if (index - warm_up + 1) % step == 0:
                    samples.append(snapshot(server))
        finally:
            server.stop()
    first, last = samples[0], samples[-1]
    print(f"server soak: {requests} requests ({warm_up} warm-up), {failures} not 200/201")
    ok = failures == 0
    for name in first:
        series = " ".join(str(sample[name]) for sample in samples)
        growth = (last[name] - first[name]) / first[name]
        ok &= growth < MAX_GROWTH
        print(f"  {name:11s} {growth:+7.2%}   {series}")
    return ok


def soak_engines(engines: int) -> bool:
    from renderer.engine import RenderEngine
    from renderer.gl.context import count_live_gl_objects, create_gl_context

    bare_context = create_gl_context()
    bare = count_live_gl_objects()
    bare_context.release()
    resident = []
    leaks = 0
    with tempfile.TemporaryDirectory(prefix="soak-engines-") as folder:
        for index in range(engines):
            engine = RenderEngine()
            engine.warm_up()
            exercise(engine, Path(folder) / str(index))
            leaks += sum(left_over(close_counting(engine), bare).values())
            resident.append(resident_bytes())
    growth = max(resident[2:], default=resident[-1]) - resident[1]
    print(f"engine soak: {engines} engines created, exercised and closed; GL objects left on their contexts: {leaks}")
    print(f"  resident memory after engine 2: {resident[1] / 2**20:.1f} MB, peak after: "
          f"{max(resident[2:], default=resident[-1]) / 2**20:.1f} MB, growth {growth / 2**20:+.1f} MB")
    return leaks == 0 and growth < MAX_RSS_GROWTH


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--requests", type=int, default=2000)
    parser.add_argument("--engines", type=int, default=200)
    args = parser.parse_args()
    ok = soak_server(args.requests)
    ok &= soak_engines(args.engines)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
