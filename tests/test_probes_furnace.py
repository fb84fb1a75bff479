"""White furnace (SPEC §3, §4): under a uniform sky and no lights a perfect white mirror shows exactly
the sky radiance in every reflection mode, and a probe's sky-composited SH9 is that of a constant."""

from __future__ import annotations

import math

import numpy as np
import OpenImageIO as oiio
import pytest

import probe_scenes as ps
from conftest import save_failure_images
from renderer.options import BakeOptions, RenderOptions
from renderer.probes.system import ProbeSystem, sky_at_texels

SKY = (0.6, 0.45, 0.3)  # radiance; no lights
SIZE = 96
FACES = ("px", "nx", "py", "ny", "pz", "nz")


@pytest.fixture(scope="module")
def furnace(tmp_path_factory):
    stage = ps.new_stage(tmp_path_factory.mktemp("furnace") / "furnace.usda")
    ps.dome_light(stage, "/World/Sky", SKY)
    ps.sphere(stage, "/World/Mirror", (0.0, 1.0, 0.0), 1.0, ps.mirror_material(stage, "/World/Looks/Mirror"))
    camera = ps.look_at_camera(stage, "/World/Camera", (0.0, 1.6, 4.0), (0.0, 1.0, 0.0), focal=50.0)
    return ps.save(stage), camera


@pytest.mark.parametrize("reflections", ["sky", "probes", "parallax"])
def test_white_mirror_shows_the_sky_radiance(engine, furnace, reflections):
    path, camera = furnace
    result = engine.render(path, RenderOptions(width=SIZE, height=SIZE, reflections=reflections, probe_size=32,
                                               strategy="gs"))
    mask = camera.sphere_pixels((0.0, 1.0, 0.0), 1.0, SIZE, SIZE)
    assert mask.sum() > 0.15 * SIZE * SIZE
    rgb = result.image[..., :3]
    relative = np.abs(rgb[mask] / np.asarray(SKY) - 1.0)
    if relative.max() > 0.01:
        save_failure_images(f"furnace_{reflections}", result.image, np.broadcast_to((*SKY, 1.0), result.image.shape))
    assert relative.max() <= 0.01, f"mirror pixels deviate from the sky by up to {relative.max():.2%}"
    # the whole frame is the furnace: the background is the same sky
    assert np.abs(rgb / np.asarray(SKY) - 1.0).max() <= 0.01


def test_the_mirror_is_lit_only_by_its_reflection(engine, furnace):
    """Control: without reflections the metal is black, so the furnace test measures the reflection."""
    path, camera = furnace
    result = engine.render(path, RenderOptions(width=SIZE, height=SIZE, reflections="none", strategy="gs"))
    assert result.image[..., :3][camera.sphere_pixels((0.0, 1.0, 0.0), 1.0, SIZE, SIZE)].max() < 1e-3


def test_probe_sh9_of_a_uniform_sky_is_a_constant(engine, furnace, tmp_path):
    """L00 = integral of L Y00 over the sphere = L * 0.282095 * 4 pi = 2 sqrt(pi) L; the rest 0. The
    probe also sees the mirror, which under the furnace shows the same L."""
    path, _ = furnace
    manifest = engine.bake(path, BakeOptions(position=(2.5, 1.0, 0.0), size=32, strategy="gs"), tmp_path)
    sh = np.asarray(manifest["sh9"]["rgb"], np.float64)
    assert sh.shape == (9, 3)
    np.testing.assert_allclose(sh[0], 2.0 * math.sqrt(math.pi) * np.asarray(SKY), rtol=0.01)
    assert np.abs(sh[1:]).max() <= 0.01 * sh[0].max(), f"non-constant SH terms {sh[1:].round(4).tolist()}"
    # the files hold rgb + sky (1 - a): the furnace everywhere, with the mirror's coverage in alpha
    faces = np.stack([oiio.ImageBuf(str(tmp_path / f"{name}.exr")).get_pixels(oiio.FLOAT) for name in FACES])
    assert np.abs(faces[..., :3] / np.asarray(SKY) - 1.0).max() <= 0.01
    assert set(np.unique(faces[..., 3])) == {0.0, 1.0}
    assert faces[FACES.index("nx"), ..., 3].mean() > 0.05, "the mirror covers part of the probe's view along -X"


def test_the_sampled_sky_follows_the_sky(engine):
    """ProbeSystem keeps the sky sampled at each texel per face size, and samples again when its sky changes."""
    first, second = np.full((6, 4, 4, 4), 0.25, np.float32), np.full((6, 4, 4, 4), 2.0, np.float32)
    probes = ProbeSystem(engine.ctx, engine.capture, engine.prefilter, first)
    np.testing.assert_array_equal(probes.sky_at(8), sky_at_texels(first, 8))
    assert probes.sky_at(8) is probes.sky_at(8)
    probes.sky_faces = second
    np.testing.assert_array_equal(probes.sky_at(8), sky_at_texels(second, 8))
    assert np.all(probes.sky_at(8) == 2.0)
