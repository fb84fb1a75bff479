"""GPU lifetimes: a probe's memory is what its textures need, and everything a scene made on the
GPU is released when it leaves the cache."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, UsdShade

from probe_scenes import save, sphere
from renderer.options import RenderOptions
from usd_builders import new_stage, preview_material

pytestmark = pytest.mark.gl
SCENES = Path(__file__).resolve().parents[1] / "service" / "bundled_scenes"


def capture_bytes(size: int) -> int:
    """A probe's capture cubes: RGBA16F colour (8 B per texel) + 32-bit depth (4 B), six faces."""
    return 6 * size * size * (8 + 4)


def mip_chain_bytes(size: int) -> int:
    """A prefiltered chain: RGBA16F colour on every level down to 1 x 1, no depth."""
    return sum(6 * (size >> level) ** 2 * 8 for level in range(size.bit_length()))


def test_probe_memory_is_its_colour_and_depth_cubes(engine):
    size = 64
    stats = engine.render(str(SCENES / "mirror_room.usda"), RenderOptions(width=64, height=36, probe_size=size)).stats
    # no mips: the room holds a mirror only
    assert stats["gpu_bytes"]["probes"] == {"/World/RoomProbe": capture_bytes(size)}


def test_only_probes_read_by_rough_mirrors_keep_a_mip_chain(engine):
    """The showcase's three automatic probes: the mirror sphere's is read at level 0 only, the
    brushed-metal (roughness 0.3) and reflection-amount (0.1) spheres' through their GGX mips,
    a colour-only chain of 8 B per texel on every level, with no depth cube of its own."""
    size = 32
    stats = engine.render(str(SCENES / "reflections_showcase.usda"),
                          RenderOptions(width=64, height=36, probe_size=size, reflections="parallax")).stats
    capture, mips = capture_bytes(size), mip_chain_bytes(size)
    assert stats["gpu_bytes"]["probes"] == {
        "/World/Spheres/MirrorOrbit/MirrorSphere": capture,
        "/World/Spheres/BrushedMetalSphere": capture + mips,
        "/World/Spheres/ReflectionAmountOrbit/ReflectionAmountSphere": capture + mips,
    }


def test_a_probe_drops_its_mips_when_no_rough_mirror_reads_them(engine, tmp_path):
    """A metal sphere whose roughness goes from 0.4 (frame 0) to 0 (frame 1): its probe's mip
    chain is built, then released, so the mirror reads the new capture, not the old chain."""
    stage = new_stage(tmp_path / "roughness.usda", 0.0, 1.0)
    metal = preview_material(stage, "/World/Looks/Metal", diffuseColor=(0.9, 0.9, 0.9), metallic=1.0)
    roughness = UsdShade.Shader.Get(stage, "/World/Looks/Metal/Surface").CreateInput("roughness", Sdf.ValueTypeNames.Float)
    roughness.Set(0.4, 0.0)
    roughness.Set(0.0, 1.0)
    sphere(stage, "/World/Ball", (0.0, 0.0, 0.0), 1.0, metal)
    path = save(stage)
    size = 16
    capture, mips = capture_bytes(size), mip_chain_bytes(size)
    for time, expected in ((0.0, capture + mips), (1.0, capture), (0.0, capture + mips)):
        stats = engine.render(path, RenderOptions(width=32, height=18, probe_size=size, reflections="probes",
                                                  time=time)).stats
        assert stats["gpu_bytes"]["probes"] == {"/World/Ball": expected}, f"time {time}"


def test_evicting_a_scene_releases_every_gl_object_it_made(engine):
    showcase = str(SCENES / "reflections_showcase.usda")
    room = str(SCENES / "mirror_room.usda")
    # a fixed strategy: `auto` may choose another one on the second load and compile its variants
    options = RenderOptions(width=64, height=36, probe_size=16, strategy="gs")
    engine.evict(showcase)  # other tests may have left it in the cache
    engine.render(room, options)  # frame targets and shadow cubes exist from here on
    engine.render(showcase, options)  # and the showcase's shader variants, kept by the engine for any scene
    engine.evict(showcase)
    before = engine.live_gl_objects()
    engine.render(showcase, options)
    assert engine.live_gl_objects() > before
    engine.evict(showcase)
    assert engine.live_gl_objects() == before


def test_static_geometry_is_uploaded_once_per_scene(engine):
    showcase = str(SCENES / "reflections_showcase.usda")
    engine.evict(showcase)
    engine.render(showcase, RenderOptions(time=0.0, width=64, height=36, reflections="none"))
    loaded = engine.scenes[str(Path(showcase).resolve())]
    uploads = loaded.gpu.uploads
    for t in (1.0, 2.0, 3.0):
        engine.render(showcase, RenderOptions(time=t, width=64, height=36, reflections="none"))
    assert loaded.gpu.uploads == uploads, "the showcase animates transforms only: no geometry re-upload"


def test_forward_programs_stay_bounded_and_trimmed_ones_are_rebuilt(engine, monkeypatch):
    """Variants beyond MAX_PROGRAMS are released between frames; a frame after a full trim
    recompiles its variants and rebuilds the vertex arrays bound to the released ones, pixel for
    pixel the same frame."""
    import renderer.shading.programs as forward

    showcase = str(SCENES / "reflections_showcase.usda")
    options = RenderOptions(width=64, height=36, probe_size=16)
    before = engine.render(showcase, options).image
    engine.forward.trim(keep=0)
    assert len(engine.forward) == 0
    np.testing.assert_array_equal(engine.render(showcase, options).image, before)
    live = {program.glo: program for program in engine.forward.live()}
    geometries = engine.scenes[str(Path(showcase).resolve())].gpu.geometries.values()
    for program, _, _ in (entry for g in geometries for entry in g.vaos.values()):
        assert live.get(program.glo, program) is program, "a vertex array of a released program was reused"
    monkeypatch.setattr(forward, "MAX_PROGRAMS", 2)
    engine.render(showcase, RenderOptions(width=64, height=36, probe_size=16, reflections="sky"))
    assert len(engine.forward) <= 2
