"""The GGX mip chain holds what SPEC §3 says: every level of at least 8 texels a side of the
engine's prefilter of a synthetic cube map matches the dense numpy quadrature of
tests/ggx_reference.py (>= 40 dB after a sigma = 1 texel blur on both) at a fitted roughness
within 3 % of m / (M - 1), and every level of a fine checker (detail only, where a prefilter
that ignores the source's mips aliases) >= 40 dB; planted mistakes fail the check at 64^2."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from ggx_reference import (
    PREFILTER_MISTAKES,
    LevelReference,
    chain_references,
    checker_source,
    level_scores,
    planted_prefilter,
    prefiltered_levels,
    synthetic_source,
)
from renderer.capture.prefilter import Prefilter

pytestmark = pytest.mark.gl

MIN_PSNR = 40.0  # dB
ROUGHNESS_TOLERANCE = 0.03  # |fitted / nominal - 1|
SIZES = (32, 64, 128)


SOURCES = {"synthetic": synthetic_source, "checker": checker_source}
CHECKER_SIZE = 64


@cache
def references(source: str, size: int) -> list[LevelReference]:
    return chain_references(SOURCES[source](size))


def failures(chain: list[np.ndarray], refs: list[LevelReference], fit: bool = True) -> list[str]:
    """The levels below MIN_PSNR or (with `fit`) fitted more than ROUGHNESS_TOLERANCE off."""
    return [f"level {m}: {db:.1f} dB" + (f", fitted roughness x{ratio:.3f}" if fit else "")
            for m, db, ratio in level_scores(chain, refs) if db < MIN_PSNR or (fit and abs(ratio - 1.0) > ROUGHNESS_TOLERANCE)]


def check(ctx, prefilter: Prefilter) -> list[str]:
    """Every failure of `prefilter` at CHECKER_SIZE: the synthetic map's levels (PSNR and fitted
    roughness) and the checker's (PSNR only: it has no roughness to fit)."""
    return [f"{source}: {problem}" for source in SOURCES
            for problem in failures(prefiltered_levels(ctx, prefilter, SOURCES[source](CHECKER_SIZE)),
                                    references(source, CHECKER_SIZE), fit=source == "synthetic")]


@pytest.mark.parametrize("size", SIZES)
def test_every_level_matches_the_ggx_convolution(engine, size):
    chain = prefiltered_levels(engine.ctx, engine.prefilter, synthetic_source(size))
    # level 0 is the capture itself, copied texel for texel (the source as uploaded: half floats)
    np.testing.assert_array_equal(chain[0], synthetic_source(size).astype(np.float16).astype(np.float64))
    assert not (problems := failures(chain, references("synthetic", size))), problems


def test_levels_of_a_fine_checker_do_not_alias(engine):
    assert not (problems := check(engine.ctx, engine.prefilter)), problems


@pytest.mark.parametrize("mistake", PREFILTER_MISTAKES)
def test_the_check_rejects_a_planted_mistake(engine, monkeypatch, mistake):
    prefilter = planted_prefilter(engine.ctx, monkeypatch, mistake)
    try:
        problems = check(engine.ctx, prefilter)
    finally:
        prefilter.release()
        monkeypatch.undo()
    print(f"\n{mistake}: {problems}")
    assert problems, f"{mistake}: every level still passes"
