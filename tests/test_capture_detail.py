"""Level of detail of round implicit gprims in captures (renderer/culling/lod.py): the coarser
tessellations, which level a capture picks, and that a capture at those levels matches one at
full detail."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import OpenImageIO as oiio
import pytest
from pxr import Gf, Usd, UsdGeom

from conftest import capture_draws, save_failure_images
from probe_scenes import look_at_camera, probe, save, sphere
from renderer.camera import camera_view, look_at_inverse, pixels_per_unit
from renderer.capture.cube import at_capture_detail
from renderer.culling.lod import MAX_SAGITTA_TEXELS, detail_level, sagitta_texels
from renderer.options import BakeOptions, RenderOptions
from renderer.scene.shapes import COARSER_SEGMENTS, SEGMENTS, build_shape_levels
from renderer.scene.types import Camera
from usd_builders import bind as bind_material, distant_light, dome_light, new_stage, preview_material

LEVELS = (SEGMENTS,) + COARSER_SEGMENTS
FACES = ("px", "nx", "py", "ny", "pz", "nz")


def test_round_shapes_come_in_levels_that_halve_the_segments(tmp_path):
    stage = new_stage(tmp_path / "shapes.usda")
    ball = UsdGeom.Sphere.Define(stage, "/World/Ball")
    ball.CreateRadiusAttr(2.0)
    cylinder = UsdGeom.Cylinder.Define(stage, "/World/Can")
    cylinder.CreateRadiusAttr(0.5)
    cylinder.CreateHeightAttr(10.0)
    UsdGeom.Cube.Define(stage, "/World/Box")
    UsdGeom.Plane.Define(stage, "/World/Ground")
    time = Usd.TimeCode.Default()

    levels = build_shape_levels(ball.GetPrim(), time)
    assert [level.segments for level in levels] == list(LEVELS)
    for level in levels:
        n = level.segments
        # N segments x N/2 rings, two triangles a quad, less the N degenerate ones at each pole
        assert level.indices.shape[0] == n * n - 2 * n
        assert level.revolution_radius == pytest.approx(2.0)
        np.testing.assert_allclose(np.linalg.norm(level.positions, axis=1), 2.0, rtol=1e-6)
        np.testing.assert_allclose(level.normals, level.positions / 2.0, atol=1e-6)

    can = build_shape_levels(cylinder.GetPrim(), time)
    assert [level.segments for level in can] == list(LEVELS)
    assert can[0].revolution_radius == pytest.approx(0.5), "the radius about the axis, not the half height"
    for flat in ("/World/Box", "/World/Ground"):
        only = build_shape_levels(stage.GetPrimAtPath(flat), time)
        assert len(only) == 1 and only[0].revolution_radius == 0.0, "flat shapes are exact: one level"


def test_detail_level_is_the_coarsest_within_the_sagitta_limit():
    """e = r (1 - cos(pi / N)) t for t texels per world unit; the level flips exactly where e
    crosses the limit."""
    radius = 1.5
    assert sagitta_texels(radius, 32, 12.8) == pytest.approx(1.5 * (1 - math.cos(math.pi / 32)) * 12.8)
    for k in range(1, len(LEVELS)):
        # the texels per unit at which level k's sagitta is exactly the limit
        flip = MAX_SAGITTA_TEXELS / (radius * (1 - math.cos(math.pi / LEVELS[k])))
        assert detail_level(LEVELS, radius, flip / 1.001, MAX_SAGITTA_TEXELS) >= k
        assert detail_level(LEVELS, radius, flip / 0.999, MAX_SAGITTA_TEXELS) == k - 1
    assert detail_level(LEVELS, radius, 1e-6, MAX_SAGITTA_TEXELS) == len(LEVELS) - 1
    assert detail_level(LEVELS, radius, 1e-6, 0.0) == 0, "limit 0: full detail"


def ring_scene(tmp_path) -> str:
    """Lit diffuse spheres around a probe at the origin, at 3, 6, 12 and 24 units (one scaled 2x),
    and a cube (a flat shape, one level)."""
    stage = new_stage(tmp_path / "ring.usda")
    dome_light(stage, "/World/Sky", (0.3, 0.4, 0.6))
    distant_light(stage, "/World/Sun", (-50.0, 30.0, 0.0), intensity=2.0)
    colours = ((0.8, 0.2, 0.2), (0.2, 0.8, 0.2), (0.2, 0.2, 0.8), (0.8, 0.8, 0.2))
    for k, (distance, colour) in enumerate(zip((3.0, 6.0, 12.0, 24.0), colours)):
        material = preview_material(stage, f"/World/Looks/M{k}", diffuseColor=colour, roughness=0.6)
        angle = k * math.pi / 2 + 0.3
        sphere(stage, f"/World/Ball{k}", (distance * math.cos(angle), 0.3 * k - 0.5, distance * math.sin(angle)), 1.0,
               material)
    UsdGeom.Xformable(stage.GetPrimAtPath("/World/Ball3")).AddScaleOp().Set(Gf.Vec3f(2.0))
    UsdGeom.Cube.Define(stage, "/World/Box").AddTranslateOp().Set(Gf.Vec3d(0.0, -4.0, 0.0))
    probe(stage, "/World/Probe", (0.0, 0.0, 0.0))
    return save(stage)


@pytest.mark.gl
def test_capture_picks_each_round_gprim_s_level_from_its_world_size_and_distance(engine, tmp_path):
    loaded, draws = capture_draws(engine, ring_scene(tmp_path))
    size = 128
    picked = {d.item.path.rsplit("/", 1)[-1]: d.geometry for d in at_capture_detail(draws, (0, 0, 0), size,
                                                                                      MAX_SAGITTA_TEXELS)}
    for k, distance in enumerate((3.0, 6.0, 12.0, 24.0)):
        scale = 2.0 if k == 3 else 1.0
        centre = np.array([distance * math.cos(k * math.pi / 2 + 0.3), (0.3 * k - 0.5) * scale,
                           distance * math.sin(k * math.pi / 2 + 0.3)])
        # world bounding sphere of the unit sphere's bounds: radius sqrt(3) x scale
        nearest = np.linalg.norm(centre) - math.sqrt(3.0) * scale
        fits = [n for n in LEVELS if scale * (1 - math.cos(math.pi / n)) * (size / 2) / nearest <= MAX_SAGITTA_TEXELS]
        expected = min(fits) if fits else SEGMENTS
        assert picked[f"Ball{k}"].segments == expected, f"Ball{k} at {distance}"
    assert picked["Ball0"].segments > picked["Ball2"].segments, "nearer spheres keep more segments"
    box = next(d for d in draws if d.item.path == "/World/Box")
    assert picked["Box"] is box.geometry, "a flat shape has one level"
    engine.capture.max_sagitta_texels = 0.0
    try:
        assert at_capture_detail(draws, (0, 0, 0), size, engine.capture.max_sagitta_texels) == draws
    finally:
        engine.capture.max_sagitta_texels = MAX_SAGITTA_TEXELS


@pytest.mark.gl
@pytest.mark.parametrize("size", [64, 256])
def test_capture_at_coarser_levels_matches_full_detail(engine, tmp_path, size):
    """The ring probe baked at the picked levels against full detail. An outline moves by under one
    texel (e <= 0.25 at a face's centre, 0.75 at its corners), so coverage may differ only next to
    the full-detail outline, on under a tenth of the texels it touches (measured: 2-3 %). Away
    from the outline, radiance differs by under 0.5 % on average and by over 0.03 on at most one
    texel in a thousand (measured 0.2 %, and one texel of 16k at 256², on the edge of a shadow the
    coarser casters moved by a fraction of a shadow texel; for a mean of 0.19). Without the shadow
    inset the shadow map darkened the coarser spheres by up to 0.26."""
    path = ring_scene(tmp_path)
    faces = {}
    for label, limit in (("levels", MAX_SAGITTA_TEXELS), ("full", 0.0)):
        engine.capture.max_sagitta_texels = limit
        try:
            engine.bake(path, BakeOptions(probe="/World/Probe", size=size), tmp_path / label)
        finally:
            engine.capture.max_sagitta_texels = MAX_SAGITTA_TEXELS
        faces[label] = np.stack([oiio.ImageBuf(str(tmp_path / label / f"{name}.exr")).get_pixels(oiio.FLOAT)
                                 for name in FACES])
    levels, full = faces["levels"], faces["full"]
    covered = full[..., 3] > 0
    outline = outline_texels(covered)
    flipped = (levels[..., 3] > 0) != covered
    interior = covered & (levels[..., 3] > 0) & ~grow(outline)
    difference = np.abs(levels[..., :3] - full[..., :3]).max(axis=-1)[interior]
    mean_relative = difference.mean() / full[..., :3][interior].mean()
    off = np.count_nonzero(difference > 0.03)
    if (flipped & ~grow(outline)).any() or flipped.sum() >= 0.1 * outline.sum() or mean_relative > 0.005 \
            or off > 0.001 * difference.size:
        save_failure_images(f"capture_detail_{size}", levels.reshape(-1, size, 4), full.reshape(-1, size, 4))
    assert not np.array_equal(levels, full), "no coarser level was drawn"
    assert not (flipped & ~grow(outline)).any(), "coverage changed away from the outline"
    assert flipped.sum() < 0.1 * outline.sum()
    assert mean_relative < 0.005
    assert off <= 0.001 * difference.size, f"{off} of {difference.size} texels differ by over 0.03"


def outline_texels(covered: np.ndarray) -> np.ndarray:
    """(6, S, S) covered texels with an uncovered 4-neighbour in their face, and the uncovered
    ones next to a covered texel: the texels an outline passes through or touches."""
    return grow(covered) & grow(~covered)


def grow(mask: np.ndarray) -> np.ndarray:
    """`mask` (6, S, S) dilated by one texel (4-neighbours) within each face."""
    grown = mask.copy()
    grown[:, 1:, :] |= mask[:, :-1, :]
    grown[:, :-1, :] |= mask[:, 1:, :]
    grown[:, :, 1:] |= mask[:, :, :-1]
    grown[:, :, :-1] |= mask[:, :, 1:]
    return grown


def shadow_scene(tmp_path) -> str:
    """A grey floor under a low sun and four spheres of radius 0.5 casting long shadows on it, seen
    from above; no probes (reflections none)."""
    stage = new_stage(tmp_path / "shadows.usda")
    grey = preview_material(stage, "/World/Looks/Grey", diffuseColor=(0.5, 0.5, 0.5), roughness=0.9)
    floor = UsdGeom.Mesh.Define(stage, "/World/Floor")
    floor.CreatePointsAttr([(-10, 0, -10), (-10, 0, 10), (10, 0, 10), (10, 0, -10)])
    floor.CreateFaceVertexCountsAttr([4])
    floor.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    bind_material(floor, grey)
    for k in range(4):
        sphere(stage, f"/World/Ball{k}", (-6.0 + 4.0 * k, 0.6, 0.0), 0.5, grey)
    distant_light(stage, "/World/Sun", (-35.0, 20.0, 0.0), intensity=3.0)
    look_at_camera(stage, "/World/Camera", (0.0, 14.0, 6.0), (0.0, 0.0, 0.0))
    return save(stage)


@pytest.mark.gl
def test_shadow_map_of_coarser_casters_moves_shadow_edges_by_a_fraction_of_a_texel(engine, tmp_path):
    """A frame whose shadow map draws the spheres at their shadow-map levels against one at full
    detail (the frame itself always draws 128 segments): shadow edges move by at most a quarter of a
    shadow texel, a quarter of the 2 x 2 filter's penumbra, so under 0.1 % of the pixels differ by
    over 0.01 and the mean difference is under 0.03 % of the mean (measured 0.035 % and 0.008 %;
    with every sphere at 16 segments in the shadow map, 0.125 % and 0.05 %)."""
    path = shadow_scene(tmp_path)
    options = RenderOptions(width=320, height=240, reflections="none", strategy="multipass")
    images = {}
    for label, limit in (("levels", MAX_SAGITTA_TEXELS), ("full", 0.0)):
        engine.capture.max_sagitta_texels = limit
        try:
            images[label] = engine.render(path, options).image
        finally:
            engine.capture.max_sagitta_texels = MAX_SAGITTA_TEXELS
    levels, full = images["levels"][..., :3], images["full"][..., :3]
    difference = np.abs(levels - full).max(axis=-1)
    changed = np.count_nonzero(difference > 0.01) / difference.size
    mean_relative = np.abs(levels - full).mean() / full.mean()
    if changed > 0.001 or mean_relative > 0.0003:
        save_failure_images("shadow_detail", images["levels"], images["full"])
    assert not np.array_equal(levels, full), "the shadow map drew no coarser level"
    assert changed < 0.001
    assert mean_relative < 0.0003


def test_pixels_per_unit_bounds_what_the_frame_projects():
    """camera.pixels_per_unit against finite differences of projected points on each sphere: never
    below what any sampled point and direction spans, and not over 3 times above it; orthographic:
    exactly P11 H / 2."""
    rng = np.random.default_rng(7)
    eye, target = np.array([0.0, 2.0, 8.0]), np.zeros(3)
    stage_camera = Camera(path="/Camera", world=look_at_inverse(eye, target, np.array([0.0, 1.0, 0.0])),
                          focal_length=35.0, horizontal_aperture=36.0, vertical_aperture=24.0, near=0.1, far=100.0)
    width, height = 640, 480
    view = camera_view(stage_camera, width, height)
    centres = rng.uniform((-3, -2, -6), (3, 2, 2), (20, 3))
    radii = rng.uniform(0.1, 0.8, 20)
    bound = pixels_per_unit(view, height, centres, radii)
    vp = view.view_projection.astype(np.float64)

    def to_pixels(points):
        clip = np.c_[points, np.ones(len(points))] @ vp.T
        return (clip[:, :2] / clip[:, 3:4] * 0.5 + 0.5) * (width, height)

    for c, r, b in zip(centres, radii, bound):
        directions = rng.normal(size=(400, 3))
        points = c + r * directions / np.linalg.norm(directions, axis=1, keepdims=True) * rng.uniform(0, 1, (400, 1))
        steps = rng.normal(size=(400, 3))
        steps *= 1e-4 / np.linalg.norm(steps, axis=1, keepdims=True)
        spans = np.linalg.norm(to_pixels(points + steps) - to_pixels(points), axis=1) / 1e-4
        assert spans.max() <= b * (1 + 1e-3)
        assert b <= 3.0 * spans.max()
    ortho = camera_view(replace(stage_camera, projection="orthographic"), width, height)
    np.testing.assert_allclose(pixels_per_unit(ortho, height, centres, radii), ortho.projection[1, 1] * height / 2)


@pytest.mark.gl
def test_frame_at_levels_of_detail_changes_only_edges(engine, tmp_path):
    """The shadow scene's frame with its spheres at their frame levels (64 segments at the least)
    against full detail, shadow maps alike: outlines move by at most a quarter pixel, so only pixels
    next to a step of over 0.05 in the full-detail frame change, under 0.2 % of all pixels by over
    0.01 and the mean by under 0.03 % (measured 0.02 % and 0.006 %; with levels down to 16
    segments, 0.5 % and 0.065 %, the small spheres' lit sides brighter near their terminators)."""
    path = shadow_scene(tmp_path)
    options = RenderOptions(width=320, height=240, reflections="none", strategy="multipass")
    images = {}
    for label, limit in (("levels", MAX_SAGITTA_TEXELS), ("full", 0.0)):
        engine.max_sagitta_pixels = limit
        try:
            images[label] = engine.render(path, options).image[..., :3]
        finally:
            engine.max_sagitta_pixels = MAX_SAGITTA_TEXELS
    levels, full = images["levels"], images["full"]
    changed = np.abs(levels - full).max(axis=-1) > 0.01
    luminance = full.mean(axis=-1)
    steps = np.zeros(luminance.shape, bool)
    steps[:, 1:] |= np.abs(np.diff(luminance, axis=1)) > 0.05
    steps[:, :-1] |= np.abs(np.diff(luminance, axis=1)) > 0.05
    steps[1:, :] |= np.abs(np.diff(luminance, axis=0)) > 0.05
    steps[:-1, :] |= np.abs(np.diff(luminance, axis=0)) > 0.05
    near_edges = grow(steps[None])[0]
    mean_relative = np.abs(levels - full).mean() / full.mean()
    if (changed & ~near_edges).any() or changed.mean() > 0.002 or mean_relative > 0.0003:
        save_failure_images("frame_detail", levels, full)
    assert not np.array_equal(levels, full), "the frame drew no coarser level"
    assert not (changed & ~near_edges).any(), "pixels away from edges changed"
    assert changed.mean() < 0.002
    assert mean_relative < 0.0003
