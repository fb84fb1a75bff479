"""Coverage-guided fuzzing of the scene loader with atheris (libFuzzer), for a bounded time.

    .venv/bin/python bench/fuzz_loader.py [--seconds 120] [--runs N] [--corpus DIR]

Each input is written to a file in a scratch folder (its first byte picks .usda, .usdc or .usdz, the
rest is the content) and opened as an upload would be: renderer.scene.stage.open_scene confined to
that folder, with a texture and triangle limit, then evaluated at its start, far outside its range
and at a negative time, and asked for its info. A RenderError is the loader refusing bad input, as it
should; any other exception is a finding: atheris stops, prints it and writes the input to
test-artifacts/fuzz_loader/. The corpus starts from the bundled scenes and the crate file (in a
temporary folder unless --corpus names one to keep). The loader's Python code is instrumented for
coverage; USD's C++ is not, so a crash inside USD kills the run with the input saved.
"""

from __future__ import annotations

import sys
from pathlib import Path

# bench/http.py would shadow the standard library's `http`: keep this folder off the path.
BENCH_DIR = Path(__file__).resolve().parent
sys.path[:] = [entry for entry in sys.path if Path(entry or ".").resolve() != BENCH_DIR]
REPO = BENCH_DIR.parent
sys.path.insert(0, str(REPO))

import argparse  # noqa: E402
import os  # noqa: E402
import shutil  # noqa: E402
import tempfile  # noqa: E402

import atheris  # noqa: E402

with atheris.instrument_imports(include=["renderer"]):
    from renderer.errors import RenderError
    from renderer.scene.stage import open_scene

EXTENSIONS = (".usda", ".usdc", ".usdz")
SEEDS = sorted((REPO / "service" / "bundled_scenes").glob("*.usda")) + [REPO / "service" / "bundled_scenes" / "assets" / "stress_assets.usdc"]
ARTIFACTS = REPO / "test-artifacts" / "fuzz_loader"
MAX_INPUT_BYTES = 1 << 20
TIMEOUT_S = 30  # per input: a hang is a finding too
MAX_TRIANGLES = 500_000
MAX_TEXTURE_SIZE = 2048

SCRATCH = Path(tempfile.mkdtemp(prefix="fuzz-loader-"))


def load_once(data: bytes) -> None:
    if not data:
        return
    scene_file = SCRATCH / f"scene{EXTENSIONS[data[0] % len(EXTENSIONS)]}"
    scene_file.write_bytes(data[1:])
    try:
        scene = open_scene(str(scene_file), asset_root=str(SCRATCH), max_texture_size=MAX_TEXTURE_SIZE,
                           max_triangles=MAX_TRIANGLES)
        for time_code in (None, 1e12, -1e300):
            scene.evaluate(time_code)
        scene.info()
    except RenderError:
        pass


def seed_corpus(folder: Path) -> None:
    """Each seed file with the first byte that selects its own extension."""
    for seed in SEEDS:
        target = folder / f"seed-{seed.name}"
        if not target.exists():
            target.write_bytes(bytes([EXTENSIONS.index(seed.suffix)]) + seed.read_bytes())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=int, default=120, help="total fuzzing time")
    parser.add_argument("--runs", type=int, default=-1, help="stop after this many inputs (default: time only)")
    parser.add_argument("--corpus", type=Path, help="corpus folder to keep and grow (default: a temporary one)")
    args = parser.parse_args()
    corpus = args.corpus or Path(tempfile.mkdtemp(prefix="fuzz-loader-corpus-"))
    corpus.mkdir(parents=True, exist_ok=True)
    seed_corpus(corpus)
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    libfuzzer = [sys.argv[0], str(corpus), f"-max_total_time={args.seconds}", f"-runs={args.runs}",
                 f"-max_len={MAX_INPUT_BYTES}", f"-timeout={TIMEOUT_S}", "-rss_limit_mb=4096",
                 f"-artifact_prefix={ARTIFACTS}/", "-print_final_stats=1"]
    try:
        atheris.Setup(libfuzzer, load_once)
        atheris.Fuzz()
    finally:
        shutil.rmtree(SCRATCH, ignore_errors=True)
        if args.corpus is None:
            shutil.rmtree(corpus, ignore_errors=True)
    return 0


if __name__ == "__main__":
    os.environ.setdefault("EGL_PLATFORM", "surfaceless")
    sys.exit(main())
