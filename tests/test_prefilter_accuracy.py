"""The GGX mip chain holds what SPEC §3 says: every level of at least 8 texels a side of the
engine's prefilter of a synthetic cube map matches the dense numpy quadrature of
tests/ggx_reference.py (>= 40 dB after a sigma = 1 texel blur on both) at a fitted roughness
within 3 % of m / (M - 1); planted mistakes fail the same check."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from ggx_reference import (
    PREFILTER_MISTAKES,
    LevelReference,
    chain_references,
    level_scores,
    planted_prefilter,
    prefiltered_levels,
    synthetic_source,
)

pytestmark = pytest.mark.gl

MIN_PSNR = 40.0  # dB
ROUGHNESS_TOLERANCE = 0.03  # |fitted / nominal - 1|
SIZES = (32, 64, 128)


@cache
def references(size: int) -> list[LevelReference]:
    return chain_references(synthetic_source(size))


def failures(chain: list[np.ndarray], refs: list[LevelReference]) -> list[str]:
    return [f"level {m}: {db:.1f} dB, fitted roughness x{ratio:.3f}" for m, db, ratio in level_scores(chain, refs)
            if db < MIN_PSNR or abs(ratio - 1.0) > ROUGHNESS_TOLERANCE]


@pytest.mark.parametrize("size", SIZES)
def test_every_level_matches_the_ggx_convolution(engine, size):
    chain = prefiltered_levels(engine.ctx, engine.prefilter, synthetic_source(size))
    # level 0 is the capture itself (read at texel centres; half-float rounding of the bilinear read)
    np.testing.assert_allclose(chain[0], synthetic_source(size), rtol=2e-3, atol=1e-4)
    assert not failures(chain, references(size))


# "source mips ignored" passes here (the synthetic map is smooth at every level's footprint); the
# checkered sphere of test_prefilter_sphere.py rejects it
@pytest.mark.parametrize("mistake", [m for m in PREFILTER_MISTAKES if m != "source mips ignored"])
def test_the_check_rejects_a_planted_mistake(engine, monkeypatch, mistake):
    size = 64
    prefilter = planted_prefilter(engine.ctx, monkeypatch, mistake)
    try:
        chain = prefiltered_levels(engine.ctx, prefilter, synthetic_source(size))
    finally:
        prefilter.release()
        monkeypatch.undo()
    assert failures(chain, references(size)), f"{mistake}: every level still passes"
