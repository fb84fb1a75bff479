"""Probe update schedules over a sequence (SPEC §2, §5): the first frame captures every probe whole;
`timeSliced` then captures face (k - 1) mod 6 on frame k, `once` never again, `everyNFrames`
on frames 0, N, 2N...; faces not captured keep what they saw."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pxr import Gf

import probe_scenes as ps
from renderer.options import RenderOptions

FACES = ("px", "nx", "py", "ny", "pz", "nz")
FRAMES = 9
PROBES = {
    "/World/Always": dict(),
    "/World/Sliced": dict(update="timeSliced"),
    "/World/Once": dict(update="once"),
    "/World/EveryThird": dict(update="everyNFrames", interval=3),
}


@pytest.fixture(scope="module")
def scheduled(tmp_path_factory):
    """Four probes at the origin; an emissive ball seen along +X at time 0 and along -Z from time 1 on."""
    stage = ps.new_stage(tmp_path_factory.mktemp("schedules") / "schedules.usda", 0.0, FRAMES - 1)
    ps.dome_light(stage, "/World/Sky", (0.0, 0.0, 0.0))
    ball = ps.sphere(stage, "/World/Ball", (3.0, 0.0, 0.0), 0.6, ps.emissive_material(stage, "/World/Looks/Ball", (1, 1, 1)))
    move = ball.GetOrderedXformOps()[0]
    move.Set(Gf.Vec3d(3.0, 0.0, 0.0), 0.0)
    move.Set(Gf.Vec3d(0.0, 0.0, -3.0), 1.0)
    for path, schedule in PROBES.items():
        ps.probe(stage, path, (0.0, 0.0, 0.0), resolution=8, **schedule)
    ps.look_at_camera(stage, "/World/Camera", (0.0, 0.0, 6.0), (0.0, 0.0, 0.0))
    return ps.save(stage)


def expected_faces(path: str, k: int) -> list[str]:
    schedule = PROBES[path]
    if k == 0 or not schedule:
        return list(FACES)
    if schedule["update"] == "timeSliced":
        return [FACES[(k - 1) % 6]]
    if schedule["update"] == "everyNFrames":
        return list(FACES) if k % schedule["interval"] == 0 else []
    return []


def lit_faces(engine, scene: str, probe: str) -> list[str]:
    """Faces of the probe's latest capture that show the ball."""
    system = engine.scenes[str(Path(scene).resolve())].probes
    faces = system.probes[probe].targets[system.current].read_faces()
    return [name for name, face in zip(FACES, faces) if face[..., :3].max() > 0.5]


def test_each_schedule_captures_the_faces_spec_names(engine, scheduled):
    options = RenderOptions(width=16, height=16, probe_size=8, strategy="gs")
    frames = engine.render_sequence(scheduled, [float(k) for k in range(FRAMES)], options)
    for k, result in enumerate(frames):
        captured = result.stats["captured_faces"]
        for path in PROBES:
            assert captured.get(path, []) == expected_faces(path, k), f"frame {k}, probe {path}"
        lit = {path: lit_faces(engine, scheduled, path) for path in PROBES}
        if k == 0:
            assert all(faces == ["px"] for faces in lit.values()), lit
            continue
        assert lit["/World/Always"] == ["nz"]
        assert lit["/World/Once"] == ["px"], "a once probe keeps its first capture"
        assert lit["/World/EveryThird"] == (["px"] if k < 3 else ["nz"])
        # time slicing: px is refreshed (now empty) on frame 1, nz only on frame 6
        assert lit["/World/Sliced"] == (["nz"] if k >= 6 else []), f"frame {k}: {lit['/World/Sliced']}"


def test_a_new_sequence_captures_every_probe_whole_again(engine, scheduled):
    options = RenderOptions(width=16, height=16, probe_size=8, strategy="gs")
    for _ in engine.render_sequence(scheduled, [0.0, 1.0], options):
        pass
    first = next(engine.render_sequence(scheduled, [5.0], options))
    assert first.stats["captured_faces"] == {path: list(FACES) for path in PROBES}
    assert np.all([lit_faces(engine, scheduled, path) == ["nz"] for path in PROBES])
