"""Kept probe faces (probes/system.py capture_key): with one bounce a face whose capture would see
what it holds is not captured again. A repeated frame, a moved camera, another frame size and a
still scene at another time code keep every face, with the pixels a capture gives; a moving ball,
a material, a light and a shadow cast by what the probe does not see (its owner) each capture
again; whatever the modes, the strategy or the size, the faces are those a capture gives; with two
bounces nothing is kept."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pxr import Gf, UsdLux, UsdShade

import probe_scenes as ps
from renderer.options import RenderOptions

pytestmark = pytest.mark.gl
FACES = ["px", "nx", "py", "ny", "pz", "nz"]
PROBE = "/World/Probe"
BALL_MOVES = 3.0  # the ball is still over [0, 2], then moves to -Z by 3
COLOUR_CHANGES = 5.0  # the lamp's emission is constant over [0, 4], then turns red by 5
LIGHT_CHANGES = 7.0  # the sun's intensity is constant over [0, 6], then doubles by 7
OWNER_MOVES = 9.0  # the probe's owner (hidden from it, casting a shadow it sees) is still over [0, 8]


@pytest.fixture(scope="module")
def scene(tmp_path_factory) -> str:
    """A probe at (0, 1, 0) over a grey floor lit by a shadowing DistantLight; an emissive ball at
    +X, an emissive lamp at +Z whose colour is animated; the probe's owner, a ball at the probe
    casting a shadow on the floor; cameras /World/Camera and /World/Side."""
    stage = ps.new_stage(tmp_path_factory.mktemp("kept") / "kept.usda", 0.0, 10.0)
    ps.dome_light(stage, "/World/Sky", (0.05, 0.05, 0.05))
    sun = UsdLux.DistantLight.Define(stage, "/World/Sun")
    sun.AddRotateXYZOp().Set(Gf.Vec3f(-70.0, 20.0, 0.0))
    sun.CreateNormalizeAttr(True)  # irradiance = intensity
    sun.CreateIntensityAttr().Set(2.0, 6.0)
    sun.GetIntensityAttr().Set(4.0, LIGHT_CHANGES)
    floor = ps.preview_material(stage, "/World/Looks/Floor", diffuseColor=(0.5, 0.5, 0.5), roughness=1.0)
    ps.panel(stage, "/World/Floor", (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, -1.0), 6.0, 6.0, floor)
    ball = ps.sphere(stage, "/World/Ball", (3.0, 1.0, 0.0), 0.6, ps.emissive_material(stage, "/World/Looks/Ball", (1, 1, 1)))
    move = ball.GetOrderedXformOps()[0]
    move.Set(Gf.Vec3d(3.0, 1.0, 0.0), 2.0)
    move.Set(Gf.Vec3d(0.0, 1.0, -3.0), BALL_MOVES)
    lamp_look = ps.emissive_material(stage, "/World/Looks/Lamp", (0.2, 0.6, 0.2))
    emission = UsdShade.Shader(stage.GetPrimAtPath("/World/Looks/Lamp/Surface")).GetInput("emissiveColor")
    emission.Set(Gf.Vec3f(0.2, 0.6, 0.2), 4.0)
    emission.Set(Gf.Vec3f(0.9, 0.1, 0.1), COLOUR_CHANGES)
    ps.sphere(stage, "/World/Lamp", (0.0, 1.0, 3.0), 0.6, lamp_look)
    owner = ps.sphere(stage, "/World/Owner", (0.0, 1.0, 0.0), 0.3, ps.preview_material(stage, "/World/Looks/Owner"))
    owner_move = owner.GetOrderedXformOps()[0]
    owner_move.Set(Gf.Vec3d(0.0, 1.0, 0.0), 8.0)
    owner_move.Set(Gf.Vec3d(1.2, 1.0, 1.2), OWNER_MOVES)  # within the scene's bounds: the same shadow frustum
    ps.probe(stage, PROBE, (0.0, 1.0, 0.0), resolution=16, owner="/World/Owner")
    ps.look_at_camera(stage, "/World/Camera", (0.0, 2.0, 6.0), (0.0, 1.0, 0.0))
    ps.look_at_camera(stage, "/World/Side", (6.0, 2.0, 0.0), (0.0, 1.0, 0.0))
    return ps.save(stage)


def options(**changes) -> RenderOptions:
    values = dict(width=48, height=32, reflections="probes", probe_size=16, strategy="gs", time=0.0)
    return RenderOptions(**(values | changes))


def probe_faces(engine, scene: str) -> np.ndarray:
    system = engine.scenes[str(Path(scene).resolve())].probes
    return system.probes[PROBE].targets[system.current].read_faces()


def captured_fresh(engine, scene: str, opts: RenderOptions) -> tuple[np.ndarray, np.ndarray]:
    """The frame and the probe's faces with every face captured (the keys forgotten first)."""
    engine.render(scene, opts)  # the scene loaded, its probe made
    engine.scenes[str(Path(scene).resolve())].probes.forget_kept()
    result = engine.render(scene, opts)
    assert result.stats["kept_faces"][PROBE] == []
    return result.image, probe_faces(engine, scene)


@pytest.mark.parametrize("then", [options(), options(camera="/World/Side"), options(time=1.0),
                                  options(time=1.5, width=64, height=40)])
def test_what_a_capture_would_see_again_is_kept_with_its_pixels(engine, scene, then):
    engine.render(scene, options())
    kept = engine.render(scene, then)
    assert kept.stats["captured_faces"][PROBE] == FACES
    assert kept.stats["kept_faces"][PROBE] == FACES
    kept_faces = probe_faces(engine, scene)
    image, faces = captured_fresh(engine, scene, then)
    np.testing.assert_array_equal(kept_faces, faces)
    np.testing.assert_array_equal(kept.image, image)


@pytest.mark.parametrize("before, after, why", [
    (1.0, BALL_MOVES, "the ball moved"),
    (4.0, COLOUR_CHANGES, "the lamp's material changed"),
    (6.0, LIGHT_CHANGES, "the sun's intensity changed"),
    (8.0, OWNER_MOVES, "the owner's shadow moved"),
])
def test_a_change_the_probe_sees_is_captured_again(engine, scene, before, after, why):
    engine.render(scene, options(time=before))
    held = probe_faces(engine, scene)
    result = engine.render(scene, options(time=after))
    assert result.stats["kept_faces"][PROBE] == [], why
    faces = probe_faces(engine, scene)
    assert np.abs(faces - held).max() > 0.01, f"{why}, yet the faces did not change"
    _, fresh = captured_fresh(engine, scene, options(time=after))
    np.testing.assert_array_equal(faces, fresh)


@pytest.mark.parametrize("change", [dict(lighting="lights+probes"), dict(strategy="multipass"),
                                    dict(reflections="parallax"), dict(probe_size=8)])
def test_another_mode_strategy_or_size_gives_the_faces_a_capture_gives(engine, scene, change):
    engine.render(scene, options())
    result = engine.render(scene, options(**change))
    faces = probe_faces(engine, scene)
    image, fresh = captured_fresh(engine, scene, options(**change))
    np.testing.assert_array_equal(faces, fresh)
    np.testing.assert_array_equal(result.image, image)
    if "probe_size" in change:  # new targets: nothing to keep
        assert result.stats["kept_faces"][PROBE] == []


def test_two_bounces_capture_every_frame(engine, scene):
    engine.render(scene, options(bounces=2))
    assert engine.render(scene, options(bounces=2)).stats["kept_faces"][PROBE] == []


def test_kept_faces_keep_their_sh9_and_chain(engine, scene):
    """Under lights+probes the probe's SH9 is made from its faces: kept faces keep it (the same
    array, not made again), and the frame is the one a capture gives."""
    lit = options(lighting="lights+probes")
    engine.render(scene, lit)
    system = engine.scenes[str(Path(scene).resolve())].probes
    sh = system.probes[PROBE].sh[system.current]
    result = engine.render(scene, lit)
    assert result.stats["kept_faces"][PROBE] == FACES
    assert system.probes[PROBE].sh[system.current] is sh
    assert "capture.sh" not in result.stats["parts_ms"] or result.stats["parts_ms"]["capture.sh"] < 1.0
    image, _ = captured_fresh(engine, scene, lit)
    np.testing.assert_array_equal(result.image, image)
    np.testing.assert_allclose(system.probes[PROBE].sh[system.current], sh, rtol=0, atol=0)
