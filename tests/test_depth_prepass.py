"""FramePass.depth_prepass: the opaque draws' depth first, then shading with depth test <= and no
depth writes gives the same pixels as shading with the depth test < alone (invariant clip
positions in both programs), with and without probe reflections. The one tolerance: a sample
two opaque surfaces reach at the same depth goes to the first drawn with <, to the last with the
pre-pass; at most MAX_TIED_PIXELS pixels of a frame may differ so."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import SCENES, save_failure_images
from renderer.options import RenderOptions

MAX_TIED_PIXELS = 4


@pytest.mark.parametrize("scene, reflections, tied", [("stress", "none", 0), ("reflections_showcase", "parallax", MAX_TIED_PIXELS)])
def test_depth_prepass_frames_equal_plain_ones(engine, scene, reflections, tied):
    options = RenderOptions(width=192, height=108, reflections=reflections, time=6.0, probe_size=32,
                            strategy="multipass")
    path = str(SCENES / f"{scene}.usda")
    plain = engine.render(path, options)
    engine.frame_pass.depth_prepass = True
    try:
        prepassed = engine.render(path, options)
    finally:
        engine.frame_pass.depth_prepass = False
    assert "shade.depth" in prepassed.stats["parts_ms"] and "shade.depth" not in plain.stats["parts_ms"]
    differing = int(np.count_nonzero(np.any(prepassed.image != plain.image, axis=-1)))
    if differing > tied:
        save_failure_images(f"depth_prepass_{scene}", prepassed.image, plain.image)
        pytest.fail(f"{differing} pixels differ (at most {tied})")
    assert engine.render(path, options).image.tobytes() == plain.image.tobytes()  # the state was restored
