"""Golden images of the bundled scenes, compared with two numbers: the largest per-channel
difference of the display-encoded images (ACES + sRGB, 0..1) allowed per pixel, and the fraction of
pixels allowed over it. On failure result/expected/diff are written to test-artifacts/golden_<scene>/.
`pytest --update-goldens tests/test_goldens.py` rewrites tests/goldens/ from the current renderer."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from renderer.encode import apply_exposure_tonemap, linear_to_srgb, read_image, write_exr
from renderer.options import RenderOptions
from tests.conftest import save_failure_images

pytestmark = pytest.mark.gl
REPO = Path(__file__).resolve().parents[1]
GOLDENS = Path(__file__).resolve().parent / "goldens"
MAX_CHANNEL_DIFFERENCE = 0.04  # display units (one 8-bit step is 0.0039)
MAX_FRACTION_OVER = 0.005  # of pixels

CASES = {
    "reflections_showcase": RenderOptions(time=12.0, width=320, height=180, probe_size=64),
    "mirror_room": RenderOptions(width=320, height=180, probe_size=64),
    "mirror_room_bounces2": RenderOptions(width=320, height=180, probe_size=64, bounces=2, lighting="lights+probes"),
    "stress": RenderOptions(time=6.0, width=320, height=180, probe_size=64),
    "cubemap_markers": RenderOptions(width=320, height=180, probe_size=32),
}


def display(image: np.ndarray) -> np.ndarray:
    return linear_to_srgb(apply_exposure_tonemap(image[..., :3], 0.0, "aces"))


@pytest.mark.parametrize("case", sorted(CASES))
def test_bundled_scene_matches_its_golden(engine, case, request):
    options = CASES[case]
    scene = REPO / "service" / "bundled_scenes" / f"{case.removesuffix('_bounces2')}.usda"
    result = engine.render(str(scene), options).image
    golden_path = GOLDENS / f"{case}.exr"
    if request.config.getoption("--update-goldens"):
        GOLDENS.mkdir(exist_ok=True)
        write_exr(golden_path, result)
        pytest.skip(f"golden {golden_path.name} rewritten")
    assert golden_path.is_file(), f"no golden for {case}: run pytest --update-goldens {__file__}"
    expected, _ = read_image(golden_path)
    assert expected.shape == result.shape
    difference = np.abs(display(result) - display(expected)).max(axis=-1)
    fraction = float(np.mean(difference > MAX_CHANNEL_DIFFERENCE))
    if fraction > MAX_FRACTION_OVER:
        save_failure_images(f"golden_{case}", result, expected)
    assert fraction <= MAX_FRACTION_OVER, (
        f"{fraction:.2%} of pixels differ by more than {MAX_CHANNEL_DIFFERENCE} (largest {difference.max():.3f})")
