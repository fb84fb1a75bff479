"""GPU instancing: a 1000-instance PointInstancer drawn as a few instanced draws, each instance
where its positions, orientations and scales put it (markers at known pixels), invisibleIds,
inactiveIds and time samples respected, prototypes uploaded once, instances culled one by one
against a frame and each probe face, and the triangle limit counting what a frame draws."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, Vt

from renderer.camera import camera_view
from renderer.cubemap.faces import Face
from renderer.errors import TooLarge
from renderer.gl.framebuffer import CubeTarget
from renderer.options import CAPTURE_STRATEGIES, RenderOptions
from tests.conftest import capture_draws, save_failure_images

pytestmark = pytest.mark.gl
COLUMNS, ROWS = 40, 25  # the grid of 1000 instances, one unit apart, centred on the origin
WIDTH, HEIGHT = 420, 270  # 10 pixels per unit (the orthographic camera is 42 x 27 units)
BAR, TURNED_BAR, BIG, HIDDEN, INACTIVE = 0, 1, 2, 10, 11  # instances with something special
SHIFT_TIME, SHIFT = 10.0, 0.5  # every position moves SHIFT along x by SHIFT_TIME


def grid_positions() -> np.ndarray:
    col, row = np.meshgrid(np.arange(COLUMNS), np.arange(ROWS))
    return np.stack([col.ravel() - (COLUMNS - 1) / 2, row.ravel() - (ROWS - 1) / 2, np.zeros(col.size)], axis=1)


def write_grid_scene(path: Path) -> None:
    """Prototypes: 0 a red cube of side 0.5, 1 a green sphere of radius 0.25, 2 a blue bar
    0.9 x 0.12 (a unit cube under the prototype's own scale). Instances: a checkerboard of cubes
    and spheres; instance BAR a bar, TURNED_BAR a bar turned 90 degrees about z (quath), BIG a
    cube scaled 2; HIDDEN invisible, INACTIVE deactivated."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    camera = UsdGeom.Camera.Define(stage, "/Camera")
    camera.CreateProjectionAttr(UsdGeom.Tokens.orthographic)
    camera.CreateHorizontalApertureAttr(10.0 * WIDTH / 10)  # tenths of a unit: 42 units
    camera.CreateVerticalApertureAttr(10.0 * HEIGHT / 10)
    camera.CreateClippingRangeAttr(Gf.Vec2f(1.0, 100.0))
    camera.AddTranslateOp().Set(Gf.Vec3d(0, 0, 50))
    instancer = UsdGeom.PointInstancer.Define(stage, "/Grid")
    colours = [(1, 0, 0), (0, 1, 0), (0, 0, 1)]
    cube = UsdGeom.Cube.Define(stage, "/Grid/Prototypes/Cube")
    cube.CreateSizeAttr(0.5)
    sphere = UsdGeom.Sphere.Define(stage, "/Grid/Prototypes/Sphere")
    sphere.CreateRadiusAttr(0.25)
    bar = UsdGeom.Cube.Define(stage, "/Grid/Prototypes/Bar")
    bar.CreateSizeAttr(1.0)
    bar.AddScaleOp().Set(Gf.Vec3f(0.9, 0.12, 0.12))
    for gprim, colour in zip((cube, sphere, bar), colours):
        gprim.CreateDisplayColorAttr([Gf.Vec3f(*colour)])
    instancer.CreatePrototypesRel().SetTargets([g.GetPath() for g in (cube, sphere, bar)])
    positions = grid_positions()
    col, row = np.meshgrid(np.arange(COLUMNS), np.arange(ROWS))
    indices = ((col + row).ravel() % 2).astype(int)
    indices[[BAR, TURNED_BAR]] = 2
    instancer.CreateProtoIndicesAttr(Vt.IntArray(indices.tolist()))
    attr = instancer.CreatePositionsAttr()
    for time, shift in ((0.0, 0.0), (SHIFT_TIME, SHIFT)):
        attr.Set(Vt.Vec3fArray([Gf.Vec3f(*(p + (shift, 0, 0))) for p in positions]), time)
    half = math.sqrt(0.5)
    orientations = [Gf.Quath(1, 0, 0, 0)] * len(positions)
    orientations[TURNED_BAR] = Gf.Quath(half, 0, 0, half)
    instancer.CreateOrientationsAttr(Vt.QuathArray(orientations))
    scales = [Gf.Vec3f(1, 1, 1)] * len(positions)
    scales[BIG] = Gf.Vec3f(2, 2, 2)
    instancer.CreateScalesAttr(Vt.Vec3fArray(scales))
    instancer.CreateInvisibleIdsAttr(Vt.Int64Array([HIDDEN]))
    instancer.DeactivateId(INACTIVE)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(SHIFT_TIME)
    stage.GetRootLayer().Save()


@pytest.fixture(scope="module")
def grid_scene(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("instancing") / "grid.usda"
    write_grid_scene(path)
    return path


def pixel(image: np.ndarray, vp: np.ndarray, point) -> np.ndarray:
    clip = vp.astype(np.float64) @ np.append(np.asarray(point, np.float64), 1.0)
    x, y = (clip[0] / clip[3] + 1) / 2 * WIDTH, (1 - clip[1] / clip[3]) / 2 * HEIGHT
    return image[int(y), int(x), :3]


def colour_of(rgb: np.ndarray) -> str:
    """The dominant channel of a lit pixel, or "none" for the grey background (the fallback sky's
    0.25 in every channel: channels within 0.02 of each other)."""
    if rgb.max() - rgb.min() < 0.02:
        return "none"
    return "rgb"[int(np.argmax(rgb))] if rgb.max() > 2.0 * np.sort(rgb)[-2] else "mixed"


def render_grid(engine, scene: Path, time: float = 0.0):
    result = engine.render(str(scene), RenderOptions(time=time, width=WIDTH, height=HEIGHT, reflections="none", msaa=1))
    vp = camera_view(result.frame.cameras["/Camera"], WIDTH, HEIGHT).view_projection
    return result, vp


def test_thousand_instances_draw_at_their_transforms_as_a_few_instanced_draws(engine, grid_scene):
    """Every instance's centre has its prototype's colour and every gap between neighbours is
    background; the bar lies along x, the turned one along y, the scaled cube reaches 0.4 from its
    centre where a plain one does not; the hidden and deactivated instances are not drawn. The
    frame is one instanced draw per prototype (level), 998 instances, the geometry uploaded once."""
    result, vp = render_grid(engine, grid_scene)
    image = result.image
    positions = grid_positions()
    col, row = np.meshgrid(np.arange(COLUMNS), np.arange(ROWS))
    expected = np.where((col + row).ravel() % 2 == 0, "r", "g").astype("<U5")
    expected[[BAR, TURNED_BAR]] = "b"
    expected[[HIDDEN, INACTIVE]] = "none"
    got = np.array([colour_of(pixel(image, vp, p)) for p in positions])
    gaps = [colour_of(pixel(image, vp, p + (0.5, 0.5, 0))) for p in positions]
    checks = {
        "centres": list(np.flatnonzero(got != expected)),
        "gaps": [k for k, g in enumerate(gaps) if g != "none" and k not in (BAR, TURNED_BAR, BIG, BIG - 1)],
        "bar along x": [colour_of(pixel(image, vp, positions[BAR] + d)) for d in ((0.4, 0, 0), (0, 0.3, 0))] == ["b", "none"],
        "turned bar along y": [colour_of(pixel(image, vp, positions[TURNED_BAR] + d)) for d in ((0.3, 0, 0), (0, 0.4, 0))] == ["none", "b"],
        "scaled cube": [colour_of(pixel(image, vp, positions[k] + (0, 0.4, 0))) for k in (BIG, BIG + 2)] == ["r", "none"],
    }
    if checks["centres"] or checks["gaps"] or not all(v for k, v in checks.items() if k not in ("centres", "gaps")):
        save_failure_images("instancing-grid", image)
    assert checks["centres"] == [] and checks["gaps"] == []
    assert checks["bar along x"] and checks["turned bar along y"] and checks["scaled cube"]
    counts = engine.frame_pass.counts
    assert counts.instances == 998
    assert counts.calls <= 6, "one instanced draw per prototype and level of detail"
    assert engine.load(str(grid_scene)).gpu.uploads == 3, "each prototype uploaded once"
    assert len(result.frame.geometries) == 3 and len(result.frame.items) == 998


def test_instances_follow_the_time_samples_of_their_positions(engine, grid_scene):
    """At SHIFT_TIME every instance sits SHIFT further along x: the point midway between two
    instances at time 0 is an instance's centre then."""
    between = grid_positions()[500] + (SHIFT, 0, 0)
    colours = [colour_of(pixel(render_grid(engine, grid_scene, t)[0].image, render_grid(engine, grid_scene, t)[1], between))
               for t in (0.0, SHIFT_TIME)]
    assert colours[0] == "none" and colours[1] in "rg"


def test_frame_culls_instances_one_by_one(engine, grid_scene, tmp_path):
    """A camera that sees the left half of the grid submits only the instances there."""
    stage = Usd.Stage.Open(str(grid_scene))
    narrow = tmp_path / "narrow.usda"
    stage.GetRootLayer().Export(str(narrow))
    stage = Usd.Stage.Open(str(narrow))
    camera = UsdGeom.Camera(stage.GetPrimAtPath("/Camera"))
    camera.GetHorizontalApertureAttr().Set(200.0)  # 20 units: x in [-20, 0] with the camera moved 10 left
    camera.GetPrim().GetAttribute("xformOp:translate").Set(Gf.Vec3d(-10, 0, 50))
    stage.GetRootLayer().Save()
    engine.render(str(narrow), RenderOptions(width=200, height=270, reflections="none", msaa=1))
    left = int(np.sum(grid_positions()[:, 0] < 0.5)) - 2  # the hidden and inactive ones are on the left
    assert engine.frame_pass.counts.instances == left


def write_ring_scene(path: Path, per_face: dict[Face, int]) -> None:
    """A PointInstancer of small cubes 5 units from the origin along each face's axis,
    per_face[f] of them (spread across the face's centre)."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    instancer = UsdGeom.PointInstancer.Define(stage, "/Ring")
    cube = UsdGeom.Cube.Define(stage, "/Ring/Cube")
    cube.CreateSizeAttr(0.2)
    instancer.CreatePrototypesRel().SetTargets([cube.GetPath()])
    axes = {Face.PX: (0, 1), Face.NX: (0, -1), Face.PY: (1, 1), Face.NY: (1, -1), Face.PZ: (2, 1), Face.NZ: (2, -1)}
    positions = []
    for face, count in per_face.items():
        axis, sign = axes[face]
        for k in range(count):
            p = np.zeros(3)
            p[axis] = 5.0 * sign
            p[(axis + 1) % 3] = k - (count - 1) / 2  # within the face's 90 degree frustum
            positions.append(Gf.Vec3f(*p))
    instancer.CreatePositionsAttr(Vt.Vec3fArray(positions))
    instancer.CreateProtoIndicesAttr(Vt.IntArray([0] * len(positions)))
    stage.GetRootLayer().Save()


@pytest.mark.parametrize("strategy", CAPTURE_STRATEGIES)
def test_probe_faces_cull_instances_one_by_one(engine, tmp_path, strategy):
    """A capture at the origin sends each face only the instances in its frustum, in one call per
    face (six passes) or one call in all (layered), and draws depth only where they are."""
    per_face = {Face.PX: 3, Face.NX: 2, Face.PY: 1, Face.NY: 0, Face.PZ: 4, Face.NZ: 0}
    scene = tmp_path / "ring.usda"
    write_ring_scene(scene, per_face)
    loaded, draws = capture_draws(engine, str(scene))
    assert len(draws) == 10
    target = CubeTarget(engine.ctx, 16, "instancing-test", with_color=False)
    try:
        engine.capture.capture_depth(strategy, target, (0.0, 0.0, 0.0), 0.05, 100.0, draws, loaded.gpu.texture)
        assert engine.capture.face_instances == [per_face[f] for f in Face]
        assert engine.capture.counts.calls == (4 if strategy == "multipass" else 1)
        assert engine.capture.counts.instances == 10
    finally:
        target.release()


def test_triangle_limit_counts_the_levels_a_frame_draws(engine, tmp_path):
    """1000 spheres of 16128 triangles at their finest level (16 million) open under a limit of 5
    million: a small frame draws them at 64 segments (3968 triangles each); a limit below that
    refuses the frame."""
    path = tmp_path / "spheres.usda"
    stage = Usd.Stage.CreateNew(str(path))
    instancer = UsdGeom.PointInstancer.Define(stage, "/Spheres")
    sphere = UsdGeom.Sphere.Define(stage, "/Spheres/Ball")
    instancer.CreatePrototypesRel().SetTargets([sphere.GetPath()])
    instancer.CreatePositionsAttr(Vt.Vec3fArray([Gf.Vec3f(float(x), float(y), 0.0) for x in range(40) for y in range(25)]))
    instancer.CreateProtoIndicesAttr(Vt.IntArray([0] * 1000))
    stage.GetRootLayer().Save()
    from renderer.scene.stage import open_scene

    frame = open_scene(str(path), max_triangles=5_000_000).evaluate(0.0)
    assert frame.triangle_count == 1000 * 16128
    limit = engine.frame_pass.max_triangles
    try:
        engine.frame_pass.max_triangles = 5_000_000
        result = engine.render(str(path), RenderOptions(width=64, height=40, reflections="none"))
        assert result.stats["triangles_drawn"] == 1000 * 3968
        engine.frame_pass.max_triangles = 3_000_000
        with pytest.raises(TooLarge, match="3968000 triangles"):
            engine.render(str(path), RenderOptions(width=64, height=40, reflections="none"))
    finally:
        engine.frame_pass.max_triangles = limit


def test_native_instances_share_their_prototype_and_one_draw(engine, tmp_path):
    """Twelve instanceable references of one model: one geometry, one instanced draw."""
    path = tmp_path / "native.usda"
    stage = Usd.Stage.CreateNew(str(path))
    model = UsdGeom.Xform.Define(stage, "/Model")
    stage.SetDefaultPrim(model.GetPrim())
    UsdGeom.Cube.Define(stage, "/Model/Box").CreateSizeAttr(0.5)
    stage.GetPrimAtPath("/Model").SetSpecifier(Sdf.SpecifierClass)
    for k in range(12):
        prim = stage.DefinePrim(f"/Copy{k}")
        prim.GetInherits().AddInherit("/Model")
        prim.SetInstanceable(True)
        UsdGeom.Xformable(prim).AddTranslateOp().Set(Gf.Vec3d(k * 1.0, 0, 0))
    stage.GetRootLayer().Save()
    result = engine.render(str(path), RenderOptions(width=96, height=32, reflections="none"))
    assert len(result.frame.items) == 12 and len(result.frame.geometries) == 1
    assert engine.frame_pass.counts.instances == 12 and engine.frame_pass.counts.calls == 1
