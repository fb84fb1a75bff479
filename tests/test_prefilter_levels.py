"""A probe's GGX chain is computed only as far as its receivers read it: levels_read covers every
level a trilinear read at lod r (M - 1) weighs, read_roughness is the roughest read of a material,
and a frame whose probe chains have every unweighed level poisoned with the largest half float
renders the same pixels (a whole lod fetches the next level at weight 0, so finite, not NaN); a
chain is filtered again when its probe's faces change and only then."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from renderer.capture.prefilter import levels_read
from renderer.options import RenderOptions
from renderer.probes.selection import is_rough, probes_needing_mips, read_roughness
from renderer.scene.types import Material, TextureRef
from tests.conftest import SCENES, save_failure_images

HALF_MAX = float(np.finfo(np.float16).max)  # 65504


@pytest.mark.parametrize("levels", range(1, 11))
def test_levels_read_cover_every_weighted_level(levels):
    for r in np.linspace(0.0, 1.0, 97):
        lod = r * (levels - 1)
        low, weight = int(np.floor(lod)), lod - np.floor(lod)
        weighted = [low] + ([low + 1] if weight > 0.0 and low + 1 < levels else [])
        assert max(weighted) < levels_read(r, levels) <= levels, (r, levels)
    assert levels_read(0.25, 9) == 3  # lod 2: levels 0-2 (3 at weight 0)
    assert levels_read(0.3, 9) == 4  # lod 2.4: levels 2 and 3


def test_read_roughness_is_the_roughest_reflection_read():
    texture = TextureRef(file="rough.png")
    assert read_roughness(Material(roughness=0.25)) == 0.25
    assert read_roughness(Material(roughness=0.25, clearcoat=0.5, clearcoat_roughness=0.6)) == 0.6
    assert read_roughness(Material(roughness=0.25, clearcoat_roughness=0.6)) == 0.25  # no coat
    assert read_roughness(Material(roughness=0.25, textures={"roughness": texture})) == 1.0
    assert read_roughness(Material(roughness=0.25, vertex_input="clearcoatRoughness")) == 1.0


def test_a_mirror_whose_coat_or_primvar_is_rough_reads_a_chain():
    """A mirror base (roughness 0) still reads blurred reflections through a rough clear coat or a
    roughness primvar: its probes get a chain; a plain mirror's do not."""
    assert not is_rough(Material(roughness=0.0))
    assert not is_rough(Material(roughness=0.0, clearcoat_roughness=0.6))  # no coat: the roughness is unread
    assert is_rough(Material(roughness=0.0, clearcoat=1.0, clearcoat_roughness=0.6))
    assert is_rough(Material(roughness=0.0, vertex_input="roughness"))


@pytest.mark.gl
def test_unread_levels_leave_the_frame_unchanged(engine):
    path = str(SCENES / "stress.usda")
    # the chrome torus (roughness 0.25) reads its 16^2 probe at lod 0.25 (5 - 1) = 1: level 2 at weight 0
    options = RenderOptions(time=6.0, width=96, height=54, reflections="probes", probe_size=16)
    first = engine.render(path, options).image
    loaded = engine.load(path)
    frame = loaded.stage.evaluate(6.0)
    roughest = probes_needing_mips(frame.items, list(frame.probes))
    poisoned = []
    for probe_path, r in roughest.items():
        chain = loaded.probes.probes[probe_path].filtered[loaded.probes.current]
        assert chain is not None, probe_path
        for level in range(levels_read(r, chain.levels), chain.levels):
            fbo = chain.color_level(level)
            fbo.use()
            fbo.clear(HALF_MAX, HALF_MAX, HALF_MAX, HALF_MAX)
            poisoned.append((chain, level))
    assert poisoned, f"every level is read ({roughest}): nothing to check"
    second = engine.render(path, options).image  # captures again: the read levels only
    assert all((chain.read_level(level) == HALF_MAX).all() for chain, level in poisoned), "poison overwritten"
    if not np.array_equal(first, second):
        folder = save_failure_images("unread_levels", second, first)
        pytest.fail(f"the frame changed with unread levels poisoned; images in {folder}")


def poison_read_levels(engine, path: str, time: float) -> list:
    """Every level the receivers read of the path's probe chains, cleared to HALF_MAX."""
    loaded = engine.load(path)
    frame = loaded.stage.evaluate(time)
    poisoned = []
    for probe_path, r in probes_needing_mips(frame.items, list(frame.probes)).items():
        chain = loaded.probes.probes[probe_path].filtered[loaded.probes.current]
        assert chain is not None, probe_path
        for level in range(1, levels_read(r, chain.levels)):
            chain.color_level(level).clear(HALF_MAX, HALF_MAX, HALF_MAX, HALF_MAX)
            poisoned.append((chain, level))
    assert poisoned, "no filtered level is read: nothing to check"
    return poisoned


@pytest.mark.gl
def test_a_chain_is_filtered_again_when_its_faces_change_and_only_then(engine):
    path = str(SCENES / "stress.usda")
    # the stress scene's spheres move: its probe's faces at time 7 differ from those at 6
    options = RenderOptions(time=7.0, width=96, height=54, reflections="probes", probe_size=16)
    first = engine.render(path, options).image
    engine.render(path, replace(options, time=6.0))
    poisoned = poison_read_levels(engine, path, 6.0)
    again = engine.render(path, options).image  # new faces: every read level filtered anew
    assert not any((chain.read_level(level) == HALF_MAX).any() for chain, level in poisoned), "a level kept its poison"
    if not np.array_equal(first, again):
        folder = save_failure_images("faces_changed", again, first)
        pytest.fail(f"the frame at time 7 changed after one at time 6; images in {folder}")
    poisoned = poison_read_levels(engine, path, 7.0)
    engine.render(path, options)  # the same faces: their chain is kept
    assert all((chain.read_level(level) == HALF_MAX).all() for chain, level in poisoned), "filtered again"
    engine.evict(path)  # the poison stays read while the faces do not change


@pytest.mark.gl
def test_a_probes_sh9_is_made_again_when_its_faces_change_and_only_then(engine):
    path = str(SCENES / "stress.usda")
    options = RenderOptions(time=7.0, width=96, height=54, reflections="probes", probe_size=16, lighting="lights+probes")
    engine.evict(path)
    first = engine.render(path, options).image
    loaded = engine.load(path)
    frame = loaded.stage.evaluate(7.0)
    rough = list(probes_needing_mips(frame.items, list(frame.probes)))
    assert rough, "no probe with a chain: nothing to check"
    made = {p: loaded.probes.probes[p].sh[loaded.probes.current].copy() for p in rough}
    marker = np.full((9, 3), 7.0, np.float32)
    for p in rough:
        loaded.probes.probes[p].sh[loaded.probes.current] = marker
    engine.render(path, options)  # the same faces: the SH9 is kept
    assert all(loaded.probes.probes[p].sh[loaded.probes.current] is marker for p in rough), "made again"
    engine.render(path, replace(options, time=6.0))  # new faces: made again
    again = engine.render(path, options).image
    for p in rough:
        np.testing.assert_array_equal(loaded.probes.probes[p].sh[loaded.probes.current], made[p])
    if not np.array_equal(first, again):
        folder = save_failure_images("sh_faces_changed", again, first)
        pytest.fail(f"the frame at time 7 changed after one at time 6; images in {folder}")
