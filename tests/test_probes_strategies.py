"""SPEC §5: the `gs`, `instanced` and `multipass` captures produce the same pixels, bit-equal RGBA16F,
in frames (parallax reflections, one and two bounces) and in bakes."""

from __future__ import annotations

import numpy as np
import OpenImageIO as oiio
import pytest

from conftest import SCENES, save_failure_images
from renderer.options import BakeOptions, RenderOptions

STRATEGIES = ("gs", "instanced", "multipass")
FACES = ("px", "nx", "py", "ny", "pz", "nz")


def assert_bit_equal(images: dict[str, np.ndarray], label: str) -> None:
    reference = images["multipass"]
    assert np.isfinite(reference).all()
    for strategy in ("gs", "instanced"):
        if not np.array_equal(images[strategy], reference):
            save_failure_images(f"strategies_{label}_{strategy}", images[strategy], reference)
            differing = int(np.count_nonzero(np.any(images[strategy] != reference, axis=-1)))
            pytest.fail(f"{label}: {strategy} differs from multipass in {differing} pixels")


@pytest.mark.parametrize("scene, time, bounces, probe_size", [
    ("reflections_showcase", 12.0, 1, 40),
    ("reflections_showcase", 30.0, 2, 32),
    ("stress", 6.0, 1, 48),
])
def test_strategies_give_bit_equal_frames(engine, scene, time, bounces, probe_size):
    images = {}
    for strategy in STRATEGIES:
        options = RenderOptions(time=time, width=192, height=108, reflections="parallax", bounces=bounces,
                                probe_size=probe_size, strategy=strategy)
        result = engine.render(str(SCENES / f"{scene}.usda"), options)
        assert result.stats["strategy"] == strategy
        assert result.stats["captured_faces"], "no probe was captured"
        images[strategy] = result.image
    # the reflections are really there: the reflective pixels differ from a frame without them
    plain = engine.render(str(SCENES / f"{scene}.usda"), RenderOptions(time=time, width=192, height=108,
                                                                        reflections="none", strategy="multipass"))
    assert np.abs(images["multipass"] - plain.image).max() > 0.05
    assert_bit_equal(images, f"{scene}_t{time:g}_b{bounces}")


@pytest.mark.parametrize("scene, probe, position", [
    ("stress", "/World/StressProbe", None),
    ("reflections_showcase", None, (0.0, 1.5, 0.0)),
])
def test_strategies_give_bit_equal_bakes(engine, tmp_path, scene, probe, position):
    faces = {}
    for strategy in STRATEGIES:
        folder = tmp_path / strategy
        manifest = engine.bake(str(SCENES / f"{scene}.usda"),
                               BakeOptions(probe=probe, position=position, time=6.0, size=48, strategy=strategy), folder)
        assert manifest["options"]["strategy_used"] == strategy
        stack = []
        for name in FACES:
            image = oiio.ImageBuf(str(folder / f"{name}.exr"))
            assert image.spec().format == oiio.HALF
            stack.append(image.get_pixels(oiio.FLOAT))
        faces[strategy] = np.concatenate(stack, axis=0)
    assert faces["multipass"][..., 3].mean() > 0.3, "the bake saw almost no geometry"
    assert_bit_equal(faces, f"bake_{scene}")
