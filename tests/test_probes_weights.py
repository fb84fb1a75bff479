"""Probe weights (SPEC §2): falloff 1 inside the influence box, falling to 0 over blendDistance at its
faces; the higher priority takes its weight first, the lower shares what is left, the rest goes to
the sky. Two probes each see only a closed emissive sphere around them (red, green) and the sky is
blue, so a white mirror floor shows (w_red, w_green, w_sky) directly as its colour."""

from __future__ import annotations

import numpy as np
import pytest

import probe_scenes as ps
from conftest import save_failure_images
from renderer.options import RenderOptions

SIZE = 128
BLEND = 1.0
FLOOR_HALF = (4.5, 1.0)  # x, z
# influence boxes in world space; each probe captures from behind the camera, inside its own sphere
PROBES = {
    "Red": dict(colour=(1.0, 0.0, 0.0), position=(-2.0, 4.0, 14.0), box=((-4.0, -2.0, -3.0), (1.0, 2.0, 3.0))),
    "Green": dict(colour=(0.0, 1.0, 0.0), position=(2.0, 4.0, 14.0), box=((-1.0, -2.0, -3.0), (4.0, 2.0, 3.0))),
}
SKY = (0.0, 0.0, 1.0)


def falloff(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """SPEC §2 along x (the floor is deep inside the boxes in y and z): 1 inside, 0 at the faces."""
    return np.clip(np.minimum(x - lo, hi - x) / BLEND, 0.0, 1.0)


def expected_colour(x: np.ndarray, high: str) -> np.ndarray:
    """(w_red, w_green, w_sky) at floor points x when probe `high` has the higher priority."""
    f = {name: falloff(x, p["box"][0][0], p["box"][1][0]) for name, p in PROBES.items()}
    low = next(name for name in PROBES if name != high)
    w_high = f[high]
    w_low = np.minimum(f[low], 1.0 - w_high)
    weights = {high: w_high, low: w_low}
    return np.stack([weights["Red"], weights["Green"], 1.0 - w_high - w_low], axis=-1)


def weights_scene(folder, high: str, reflections_box: bool) -> tuple[str, ps.Pinhole]:
    stage = ps.new_stage(folder / f"weights_{high}.usda")
    ps.dome_light(stage, "/World/Sky", SKY)
    for name, p in PROBES.items():
        position = np.asarray(p["position"])
        local_box = tuple(np.asarray(corner) - position for corner in p["box"])
        ps.sphere(stage, f"/World/{name}Enclosure", position, 0.3,
                  ps.emissive_material(stage, f"/World/Looks/{name}", p["colour"])).CreateDoubleSidedAttr(True)
        ps.probe(stage, f"/World/{name}Probe", position, influence=local_box, box=local_box if reflections_box else None,
                 blend=BLEND, priority=1 if name == high else 0, resolution=16)
    ps.panel(stage, "/World/MirrorFloor", (0.0, 0.0, 0.0), (0, 1, 0), (0, 0, -1), *FLOOR_HALF,
             ps.mirror_material(stage, "/World/Looks/Mirror"))
    camera = ps.look_at_camera(stage, "/World/Camera", (0.0, 7.0, 4.0), (0.0, 0.0, 0.0), focal=28.0)
    return ps.save(stage), camera


def floor_points(camera: ps.Pinhole) -> tuple[np.ndarray, np.ndarray]:
    """(mask, x): pixels whose centre ray hits the floor 0.15 inside its outline, and the hit's world x."""
    rays = camera.rays(SIZE, SIZE)
    t = -camera.eye[1] / rays[..., 1]
    hit = camera.eye + t[..., None] * rays
    inside = (t > 0) & (np.abs(hit[..., 0]) < FLOOR_HALF[0] - 0.15) & (np.abs(hit[..., 2]) < FLOOR_HALF[1] - 0.15)
    return inside, hit[..., 0]


@pytest.mark.parametrize("high", ["Red", "Green"])
@pytest.mark.parametrize("reflections", ["probes", "parallax"])
def test_priority_and_blend_distance_set_the_mix(engine, tmp_path, high, reflections):
    path, camera = weights_scene(tmp_path, high, reflections_box=reflections == "parallax")
    result = engine.render(path, RenderOptions(width=SIZE, height=SIZE, reflections=reflections, strategy="gs"))
    rgb = result.image[..., :3]
    mask, x = floor_points(camera)
    expected = expected_colour(x, high)
    # pixels whose footprint (about 0.1 m) straddles a kink of the piecewise-linear weights are left out
    kinks = np.array([-4.0, -3.0, -1.0, 0.0, 1.0, 3.0, 4.0])
    smooth = mask & (np.min(np.abs(x[..., None] - kinks), axis=-1) > 0.12)
    assert smooth.sum() > 0.1 * SIZE * SIZE
    error = np.abs(rgb - expected)[smooth].max()
    if error > 0.02:
        save_failure_images(f"weights_{high}_{reflections}", result.image, expected)
    assert error <= 0.02, f"floor colour differs from SPEC's weights by up to {error:.3f}"

    # the blend edges themselves, half way into each fade
    for point in (-3.5, 0.5, 3.5):
        column, row = (int(v) for v in camera.project(np.array([point, 0.0, 0.0]), SIZE, SIZE))
        assert abs(x[row, column] - point) < 0.06
        np.testing.assert_allclose(rgb[row, column], expected_colour(x[row, column], high), atol=0.02,
                                   err_msg=f"floor point x = {x[row, column]:.3f}")


def test_blend_edge_mixes_are_the_spec_numbers():
    """The expectations themselves, written out: red over green in the overlap, sky beyond."""
    np.testing.assert_allclose(expected_colour(np.array([-3.5, -2.0, 0.5, 2.0, 3.5]), "Red"),
                               [[0.5, 0, 0.5], [1, 0, 0], [0.5, 0.5, 0], [0, 1, 0], [0, 0.5, 0.5]])
    np.testing.assert_allclose(expected_colour(np.array([-0.5, 0.5]), "Green"), [[0.5, 0.5, 0], [0, 1, 0]])
