"""Several engines in one process: each runs on its own context whatever was made current last."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from renderer.engine import RenderEngine
from renderer.options import RenderOptions

pytestmark = pytest.mark.gl
ROOM = str(Path(__file__).resolve().parents[1] / "service" / "bundled_scenes" / "mirror_room.usda")


def test_an_engine_keeps_working_after_another_is_created_and_closed(engine):
    options = RenderOptions(width=64, height=36, probe_size=16)
    before = engine.render(ROOM, options).image
    other = RenderEngine()  # makes its own context current
    other_image = other.render(ROOM, options).image
    other.close()
    after = engine.render(ROOM, options).image
    assert np.array_equal(before, after)
    assert np.array_equal(before, other_image)
