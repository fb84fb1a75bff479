"""Bit-identical outputs: SHA-256 of the half-float pixels of a fixed set of frames and bakes (every
bundled scene at two times; every reflection mode; every capture strategy; bakes with and without
mips) against tests/goldens/output_hashes.json. A change to the code that must not change pixels
(a refactor, a speed-up that claims equality) keeps this test passing unchanged; a change that means
to change pixels rewrites the file with `pytest --update-hashes tests/test_output_hashes.py` and says
why in its commit.

The hashes hold for the GL renderer they were recorded on (the file names it): on another driver the
test is skipped, saying so."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from renderer.encode import read_image
from renderer.options import BakeOptions, RenderOptions
from tests.conftest import SCENES

pytestmark = pytest.mark.gl
HASHES = Path(__file__).resolve().parent / "goldens" / "output_hashes.json"
SCENE_NAMES = ("cubemap_markers", "mirror_room", "reflections_showcase", "stress")
TIMES = (0.0, 6.0)
STRATEGY_NAMES = ("gs", "instanced", "multipass")
REFLECTION_MODES = ("none", "sky", "probes", "parallax")
FACES = ("px", "nx", "py", "ny", "pz", "nz")


def half_sha256(pixels: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(pixels, np.float16).tobytes()).hexdigest()


def cases() -> list[tuple[str, str, float, str, str, bool]]:
    """(kind, scene, time, reflections, strategy, mips): every mode with multipass, every strategy
    with parallax; bakes in every strategy, multipass also with mips."""
    listed = []
    for scene in SCENE_NAMES:
        for time in TIMES:
            listed += [("frame", scene, time, mode, "multipass", False) for mode in REFLECTION_MODES]
            listed += [("frame", scene, time, "parallax", strategy, False) for strategy in ("gs", "instanced")]
            listed += [("bake", scene, time, "parallax", strategy, False) for strategy in STRATEGY_NAMES]
            listed.append(("bake", scene, time, "parallax", "multipass", True))
    return listed


def case_id(case) -> str:
    kind, scene, time, mode, strategy, mips = case
    return f"{kind}-{scene}-t{time:g}-{mode}-{strategy}" + ("-mips" if mips else "")


def output_hash(engine, case, folder: Path) -> str:
    kind, scene, time, mode, strategy, mips = case
    path = str(SCENES / f"{scene}.usda")
    render = RenderOptions(time=time, width=96, height=54, reflections=mode, strategy=strategy, probe_size=32)
    if kind == "frame":
        return half_sha256(engine.render(path, render).image)
    options = BakeOptions(position=(0.0, 1.0, 0.0), time=time, size=16, strategy=strategy, mips=mips, render=render)
    engine.bake(path, options, folder)
    digest = hashlib.sha256()
    for face in FACES:
        levels = sorted(folder.glob(f"{face}*.exr"))
        assert levels, f"the bake wrote no {face} face"
        for level in levels:
            digest.update(half_sha256(read_image(level)[0]).encode())
    return digest.hexdigest()


@pytest.fixture(scope="module")
def recorded(engine, request):
    updating = request.config.getoption("--update-hashes")
    if updating:
        table = {"gl_renderer": engine.gl_renderer, "hashes": {}}
    else:
        assert HASHES.is_file(), f"no {HASHES.name}: run pytest --update-hashes {__file__}"
        table = json.loads(HASHES.read_text())
        if table["gl_renderer"] != engine.gl_renderer:
            pytest.skip(f"hashes recorded on {table['gl_renderer']!r}, this is {engine.gl_renderer!r}")
    yield table
    if updating:
        HASHES.write_text(json.dumps(table, indent=1, sort_keys=True) + "\n")


@pytest.mark.parametrize("case", cases(), ids=case_id)
def test_output_is_bit_identical_to_the_recorded_hash(engine, recorded, case, tmp_path, request):
    digest = output_hash(engine, case, tmp_path)
    if request.config.getoption("--update-hashes"):
        recorded["hashes"][case_id(case)] = digest
        return
    assert case_id(case) in recorded["hashes"], f"no recorded hash for {case_id(case)}"
    assert digest == recorded["hashes"][case_id(case)], f"{case_id(case)}: the pixels changed"
