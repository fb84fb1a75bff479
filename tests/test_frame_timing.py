"""Every millisecond of a frame is in a named phase, and each split phase in its named parts: the
phases sum to wall_ms (its wall time) and the parts to their phase, within 5 %; frame_ms (SPEC
§5: without loading and compilation) is wall_ms less prepare."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import SCENES, save_failure_images
from renderer.gl.timing import RENDER_PHASES
from renderer.options import BakeOptions, RenderOptions

STRESS = str(SCENES / "stress.usda")
SPLIT = ("animate", "prepare", "capture", "shade")  # the phases timed in parts


def assert_parts_cover(stats: dict) -> None:
    phases, parts = stats["phases_ms"], stats["parts_ms"]
    assert set(phases) == set(RENDER_PHASES)
    named = sum(ms for name, ms in phases.items() if name != "load")
    assert named == pytest.approx(stats["wall_ms"], rel=0.05), (phases, stats["wall_ms"])
    assert stats["frame_ms"] == pytest.approx(stats["wall_ms"] - phases["prepare"], abs=0.01)
    for phase in SPLIT:
        of_phase = sum(ms for name, ms in parts.items() if name.startswith(f"{phase}."))
        # 5 %, or 1 ms for a phase of a few ms (the Python lines between its parts, a pause of the
        # garbage collector there)
        assert of_phase == pytest.approx(phases[phase], rel=0.05, abs=1.0), (phase, parts, phases[phase])


@pytest.mark.parametrize("reflections, expected_parts", [
    ("none", {"capture.shadow_maps", "shade.setup", "shade.opaque", "shade.sky", "shade.resolve"}),
    ("parallax", {"capture.shadow_maps", "capture.probe_faces", "capture.prefilter", "shade.opaque"}),
])
def test_named_parts_sum_to_the_frame(engine, reflections, expected_parts):
    options = RenderOptions(time=6.0, width=1280, height=720, reflections=reflections, probe_size=64,
                            strategy="multipass")
    for _ in range(2):  # the first frame compiles (prepare.programs), the second does not
        stats = engine.render(STRESS, options).stats
        assert_parts_cover(stats)
    assert expected_parts <= set(stats["parts_ms"])
    assert stats["gpu_ms"]["shade"] == pytest.approx(sum(ms for name, ms in stats["gpu_ms"].items()
                                                         if name.startswith("shade.")), abs=0.01)


def test_auto_is_measured_only_by_a_frame_that_captures(engine):
    """`auto` costs nothing to a frame without probe reflections; the first frame with them
    measures it, in prepare.strategy."""
    engine.evict(STRESS)
    plain = engine.render(STRESS, RenderOptions(width=64, height=36, reflections="none")).stats
    assert plain["strategy"] == "auto" and plain["auto_strategy_ms"] == {}
    reflected = engine.render(STRESS, RenderOptions(width=64, height=36, reflections="probes", probe_size=16)).stats
    assert reflected["strategy"] in ("gs", "instanced", "multipass")
    assert set(reflected["auto_strategy_ms"]) == {"gs", "instanced", "multipass"}
    assert reflected["parts_ms"]["prepare.strategy"] >= 0.5 * sum(reflected["auto_strategy_ms"].values())
    assert_parts_cover(reflected)


def test_shadow_map_is_drawn_again_only_when_something_moved(engine):
    """A held time code keeps the DistantLight's shadow map; a time where objects spin draws it
    again; the frames equal those of an engine state that drew it afresh."""
    options = RenderOptions(time=6.0, width=160, height=90, reflections="none")
    first = engine.render(STRESS, options)
    drawn = engine.shadow._drawn_key
    again = engine.render(STRESS, options)
    assert engine.shadow._drawn_key is drawn, "the map was drawn again for the same frame"
    moved = engine.render(STRESS, RenderOptions(time=9.0, width=160, height=90, reflections="none"))
    assert engine.shadow._drawn_key is not drawn and not np.array_equal(moved.image, first.image)
    engine.shadow._drawn_key = None  # forget the map: the next frame draws it
    fresh = engine.render(STRESS, options)
    if not np.array_equal(again.image, fresh.image):
        save_failure_images("shadow_map_kept", again.image, fresh.image)
        pytest.fail("a kept shadow map shades differently from a fresh one")
    back = engine.render(STRESS, options)
    assert np.array_equal(back.image, fresh.image)


def test_shadow_cubes_are_drawn_again_only_when_something_moved(engine):
    """The mirror room's SphereLight: a second frame keeps its shadow cube (whichever strategy
    drew it) and shades the same pixels as a cube drawn afresh."""
    room = str(SCENES / "mirror_room.usda")
    options = RenderOptions(width=96, height=54, reflections="none", strategy="multipass")
    first = engine.render(room, options)
    drawn = list(engine.point_shadows._drawn)
    assert drawn and all(key is not None for key in drawn)
    again = engine.render(room, RenderOptions(width=96, height=54, reflections="none", strategy="gs"))
    assert all(a is b for a, b in zip(engine.point_shadows._drawn, drawn)), "the cube was drawn again"
    engine.point_shadows._drawn = [None] * len(drawn)  # forget the cubes: the next frame draws them
    fresh = engine.render(room, options)
    assert np.array_equal(again.image, fresh.image) and np.array_equal(first.image, fresh.image)


def test_a_bakes_capture_is_named_in_parts(engine, tmp_path):
    """A bake's manifest gives its capture in the parts frames use (shadow maps, probe targets and
    faces, the prefilter of a --mips chain), summing to the phase within 5 % (or 1 ms)."""
    manifest = engine.bake(STRESS, BakeOptions(position=(0.0, 1.0, 0.0), size=32, mips=True, layout="faces", time=6.0),
                           tmp_path)
    phases, parts = manifest["phases_ms"], manifest["parts_ms"]
    assert all("." not in name for name in phases) and all(name.startswith("capture.") for name in parts), parts
    assert {"capture.shadow_maps", "capture.probe_faces", "capture.prefilter"} <= set(parts), parts
    assert sum(parts.values()) == pytest.approx(phases["capture"], rel=0.05, abs=1.0), (parts, phases)
