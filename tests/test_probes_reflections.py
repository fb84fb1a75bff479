"""What reflective pixels show (SPEC §3): no sky through geometry a probe saw (coverage alpha),
a mirror seen in a mirror after two bounces, and a blurrier but equally bright rough reflection."""

from __future__ import annotations

import numpy as np
import pytest

import probe_scenes as ps
from conftest import save_failure_images
from renderer.options import RenderOptions

SIZE = 128


# -- no sky leak --------------------------------------------------------------------------------

LEAK_SKY = (8.0, 0.0, 8.0)
PANEL = {"centre": np.array([3.0, 0.0, 0.0]), "half": 1.5, "radiance": (0.0, 0.5, 0.0)}


def panel_hits(origins, dirs, shrink: float) -> np.ndarray:
    """Rays that hit the x = 3 panel (facing -x) at least `shrink` inside its edges."""
    t = (PANEL["centre"][0] - origins[..., 0]) / dirs[..., 0]
    hit = origins + t[..., None] * dirs
    inside = np.all(np.abs(hit[..., 1:] - PANEL["centre"][1:]) < PANEL["half"] - shrink, axis=-1)
    return (t > 0) & inside


@pytest.mark.parametrize("reflections", ["probes", "parallax"])
def test_bright_sky_behind_a_seen_object_does_not_leak_into_the_reflection(engine, tmp_path, reflections):
    stage = ps.new_stage(tmp_path / "leak.usda")
    ps.dome_light(stage, "/World/Sky", LEAK_SKY)
    ps.sphere(stage, "/World/Mirror", (0.0, 0.0, 0.0), 1.0, ps.mirror_material(stage, "/World/Looks/Mirror"))
    ps.panel(stage, "/World/Panel", PANEL["centre"], (-1, 0, 0), (0, 1, 0), PANEL["half"], PANEL["half"],
             ps.emissive_material(stage, "/World/Looks/Panel", PANEL["radiance"]))
    camera = ps.look_at_camera(stage, "/World/Camera", (0.0, 0.0, 4.0), (0.0, 0.0, 0.0), focal=45.0)
    result = engine.render(ps.save(stage), RenderOptions(width=SIZE, height=SIZE, reflections=reflections,
                                                         probe_size=64, strategy="gs"))
    rays = camera.rays(SIZE, SIZE)
    t, normal = ps.ray_sphere(camera.eye, rays, np.zeros(3), 1.0)
    on_sphere = camera.sphere_pixels((0, 0, 0), 1.0, SIZE, SIZE)
    points = camera.eye + np.where(np.isfinite(t), t, 0.0)[..., None] * rays
    reflected = rays - 2.0 * np.sum(rays * normal, axis=-1, keepdims=True) * normal
    # the automatic probe has no proxy box: it is sampled as if from the sphere's centre, so only
    # directions that reach the panel from both the surface point and the centre are surely panel
    panel = on_sphere & panel_hits(points, reflected, 0.3) & panel_hits(np.zeros_like(points), reflected, 0.3)
    sky = on_sphere & ~panel_hits(points, reflected, -0.3) & ~panel_hits(np.zeros_like(points), reflected, -0.3)
    assert panel.sum() >= 30 and sky.sum() >= 30
    rgb = result.image[..., :3]
    leaked = rgb[panel][:, 0].max()
    if leaked > 0.01:
        save_failure_images(f"sky_leak_{reflections}", result.image)
    assert leaked <= 0.01, f"sky radiance {leaked:.3f} shows through the panel's reflection"
    np.testing.assert_allclose(rgb[panel].mean(axis=0), PANEL["radiance"], atol=0.01)
    np.testing.assert_allclose(rgb[sky].mean(axis=0), LEAK_SKY, rtol=0.02)


# -- bounces ------------------------------------------------------------------------------------

MIRROR_A = np.array([0.0, 1.0, 0.0])  # white mirror, in view
MIRROR_B = np.array([3.0, 1.0, 0.0])  # red mirror (F0 = (1, 0, 0)), out of view, seen in A


@pytest.fixture(scope="module")
def two_mirrors(tmp_path_factory):
    stage = ps.new_stage(tmp_path_factory.mktemp("bounces") / "two_mirrors.usda")
    ps.dome_light(stage, "/World/Sky", (0.0, 0.0, 0.0))
    ps.sphere(stage, "/World/MirrorA", MIRROR_A, 1.0, ps.mirror_material(stage, "/World/Looks/White"))
    ps.sphere(stage, "/World/MirrorB", MIRROR_B, 1.0, ps.mirror_material(stage, "/World/Looks/Red", color=(1.0, 0.0, 0.0)))
    ps.panel(stage, "/World/Wall", (-3.0, 1.0, 0.0), (1, 0, 0), (0, 1, 0), 10.0, 4.0,
             ps.emissive_material(stage, "/World/Looks/Wall", (2.0, 2.0, 2.0)))
    camera = ps.look_at_camera(stage, "/World/Camera", (1.2, 1.0, 3.8), MIRROR_A, focal=50.0)
    return ps.save(stage), camera


def red_only(rgb: np.ndarray) -> np.ndarray:
    """The wall reflected in B and B seen in A: red with no green or blue."""
    return (rgb[..., 0] > 0.3) & (np.maximum(rgb[..., 1], rgb[..., 2]) < 0.02)


def test_mirror_in_a_mirror_shows_the_scene_after_two_bounces(engine, two_mirrors):
    path, camera = two_mirrors
    in_a = camera.sphere_pixels(MIRROR_A, 1.0, SIZE, SIZE)
    assert not np.isfinite(ps.ray_sphere(camera.eye, camera.rays(SIZE, SIZE), MIRROR_B, 1.0)[0]).any(), "B is in view"
    counts = {}
    for bounces in (1, 2, 3):
        result = engine.render(path, RenderOptions(width=SIZE, height=SIZE, bounces=bounces, probe_size=64, strategy="gs"))
        rgb = result.image[..., :3]
        counts[bounces] = int(red_only(rgb)[in_a].sum())
        # the wall itself is reflected in A whatever the bounces
        assert (rgb[in_a].min(axis=-1) > 1.0).sum() > 50
    assert counts[1] == 0, f"with one bounce B reflects only the black sky, yet {counts[1]} red pixels show in A"
    assert counts[2] >= 30, f"after two bounces B's reflection of the wall must show in A ({counts[2]} red pixels)"
    assert abs(counts[3] - counts[2]) <= 0.2 * counts[2]


# -- rough reflections --------------------------------------------------------------------------

ROUGH_SIZE = 96


def rough_scene(folder, roughness: float, uniform: bool) -> tuple[str, ps.Pinhole]:
    """A metal sphere among bright squares (or, with `uniform`, under a uniform sky only)."""
    stage = ps.new_stage(folder / f"rough_{roughness}_{uniform}.usda")
    ps.dome_light(stage, "/World/Sky", (0.2, 0.2, 0.2))
    ps.sphere(stage, "/World/Ball", (0.0, 0.0, 0.0), 1.0, ps.mirror_material(stage, "/World/Looks/Metal", roughness))
    if not uniform:
        bright = ps.emissive_material(stage, "/World/Looks/Square", (3.0, 3.0, 3.0))
        for k in range(12):  # two rings of squares facing the ball
            angle = 2 * np.pi * k / 6
            height = 1.2 if k < 6 else -1.2
            centre = np.array([3.0 * np.sin(angle + (k >= 6) * 0.5), height, 3.0 * np.cos(angle + (k >= 6) * 0.5)])
            ps.panel(stage, f"/World/Square{k:02d}", centre, -centre / np.linalg.norm(centre), (0, 1, 0), 0.5, 0.5, bright)
    camera = ps.look_at_camera(stage, "/World/Camera", (0.0, 0.5, 4.0), (0.0, 0.0, 0.0), focal=50.0)
    return ps.save(stage), camera


def local_variance(image: np.ndarray, mask: np.ndarray) -> float:
    """Mean over masked pixels of the variance of luminance in their 3 x 3 neighbourhood."""
    lum = image[..., :3].mean(axis=-1)
    windows = np.lib.stride_tricks.sliding_window_view(np.pad(lum, 1, mode="edge"), (3, 3))
    return float(windows.var(axis=(-1, -2))[mask].mean())


def test_rough_mirror_is_blurrier_with_the_same_mean(engine, tmp_path):
    images, furnace = {}, {}
    for roughness in (0.0, 0.5):
        for uniform in (False, True):
            path, camera = rough_scene(tmp_path, roughness, uniform)
            result = engine.render(path, RenderOptions(width=ROUGH_SIZE, height=ROUGH_SIZE, probe_size=64, strategy="gs"))
            (furnace if uniform else images)[roughness] = result.image
    mask = camera.sphere_pixels((0, 0, 0), 1.0, ROUGH_SIZE, ROUGH_SIZE, inset=0.1)
    sharp, rough = local_variance(images[0.0], mask), local_variance(images[0.5], mask)
    assert rough < 0.1 * sharp, f"local variance: rough {rough:.4f}, sharp {sharp:.4f}"
    # prefiltering moves light around but keeps its mean; the specular weight itself (the BRDF's
    # split-sum term, below 1 for a rough metal) is measured under the uniform sky and divided out
    weight = {r: furnace[r][..., :3][mask].mean() / 0.2 for r in furnace}
    means = {r: images[r][..., :3][mask].mean() / weight[r] for r in images}
    assert abs(means[0.5] / means[0.0] - 1.0) <= 0.1, f"weight-normalised means {means}, weights {weight}"
