"""The cost of MaterialX at scene open: the corpus' TextureCoordinateTest opened with its
UsdPreviewSurface materials and with its referenced .mtlx document (translated into a layer and
its standard_surface networks evaluated), interleaved, median of K opens each; and the one-time
load of MaterialX's standard libraries, once per process.

    .venv/bin/python bench/materialx.py [--repeat K] [--corpus ../shared/usd-corpus]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from renderer.scene import open_scene  # noqa: E402
from renderer.scene.materialx import standard_library  # noqa: E402

ENTRY = "test_assets/TextureCoordinateTest/TextureCoordinateTest"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=15)
    parser.add_argument("--corpus", type=Path, default=ROOT.parent / "shared" / "usd-corpus")
    args = parser.parse_args()
    print(f"$ .venv/bin/python bench/materialx.py --repeat {args.repeat}")
    start = time.perf_counter()
    standard_library()
    print(f"standard libraries loaded once: {(time.perf_counter() - start) * 1000:.0f} ms")
    variants = {"UsdPreviewSurface": f"{ENTRY}.usda", "MaterialX (.mtlx)": f"{ENTRY}MaterialX.usda"}
    times: dict[str, list[float]] = {name: [] for name in variants}
    for _ in range(args.repeat):
        for name, entry in variants.items():
            start = time.perf_counter()
            scene = open_scene(str(args.corpus / entry))
            times[name].append((time.perf_counter() - start) * 1000)
            del scene  # the translated layer goes with it: every open translates the document again
    base = statistics.median(times["UsdPreviewSurface"])
    print("| materials | open ms (median) | ratio |\n|---|---|---|")
    for name, values in times.items():
        print(f"| {name} | {statistics.median(values):.1f} | {statistics.median(values) / base:.2f} |")


if __name__ == "__main__":
    main()
