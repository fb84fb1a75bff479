"""Occlusion culling in frames (renderer/shading/occlusion.py): the opaque draws a frame found
hidden are held back in the next and drawn only where their boxes show, so frames keep the
pixels of drawing everything — along an animation where a hidden object comes into view, after
the camera jumps to where the hidden objects face it, and on the bundled scenes — while what
hides behind a wall is not drawn."""

from __future__ import annotations

import numpy as np
import pytest

from renderer.options import RenderOptions
from renderer.shading.occlusion import crosses_near_plane
from tests.conftest import SCENES, save_failure_images
from tests.usd_builders import wall_scene

pytestmark = pytest.mark.gl
GRID = 8 * 5  # spheres behind the wall
SPHERE_TRIANGLES = 2 * 12 * 24


def frame_pair(engine, scene: str, options: RenderOptions):
    """(the frame with every draw in view drawn, the same frame culled, its stats); the culled
    frame continues the culling's history from its last culled frame."""
    engine.frame_pass.occlusion_culling = False
    reference = engine.render(scene, options).image
    engine.frame_pass.occlusion_culling = True
    culled = engine.render(scene, options)
    return reference, culled.image, culled.stats


def assert_same(name: str, reference: np.ndarray, image: np.ndarray) -> None:
    if not np.array_equal(reference, image):
        folder = save_failure_images(name, image, reference)
        pytest.fail(f"culled frame differs from the full one in {int((reference != image).any(axis=2).sum())} pixels: {folder}")


@pytest.fixture
def wall(tmp_path) -> str:
    path = tmp_path / "wall.usda"
    wall_scene(path)
    return str(path)


@pytest.fixture(autouse=True)
def fresh_history(engine):
    engine.frame_pass.occlusion.hidden = set()
    yield
    engine.frame_pass.occlusion_culling = True


def test_hidden_draws_are_skipped_and_an_emerging_one_is_drawn(engine, wall):
    # the mover (x = 1.15 t) starts to peek past the wall from t = 8.29 (its edge beyond x = 10.13)
    for time in (0.0, 2.0, 4.0, 6.0, 8.0, 8.2, 8.3, 8.35, 8.4, 8.6, 10.0):
        options = RenderOptions(width=320, height=180, camera="/Front", time=time, reflections="none")
        reference, image, stats = frame_pair(engine, wall, options)
        assert_same(f"occlusion_wall_t{time:g}", reference, image)
        if time == 0.0:  # no history yet: everything in view drawn, the grid and the mover found hidden
            assert stats["draws_occluded"] == GRID + 1
        elif time < 10.0:  # the grid held back and not drawn
            assert stats["draws_occluded"] >= GRID
            assert stats["triangles_drawn"] <= 12 + 2 * SPHERE_TRIANGLES
    red = (image[..., 0] > 0.2) & (image[..., 1] < 0.5 * image[..., 0])
    assert red.sum() > 20, "the mover is in view at the end, drawn from behind the wall's history"
    assert stats["draws_occluded"] == GRID


def test_a_camera_jump_draws_what_the_history_hid(engine, wall):
    front = RenderOptions(width=320, height=180, camera="/Front", reflections="none")
    for _ in range(2):
        frame_pair(engine, wall, front)
    assert engine.frame_pass.occluded >= GRID
    reference, image, stats = frame_pair(engine, wall, RenderOptions(width=320, height=180, camera="/Back", reflections="none"))
    assert_same("occlusion_camera_jump", reference, image)
    blue = (image[..., 2] > 0.1) & (image[..., 2] > 1.5 * image[..., 0])
    assert blue.sum() > 1000, "the grid faces /Back"
    assert stats["draws_occluded"] < GRID


@pytest.mark.parametrize("scene, reflections", [("stress.usda", "none"), ("stress.usda", "probes"),
                                                ("reflections_showcase.usda", "parallax")])
def test_bundled_scenes_keep_their_pixels(engine, scene, reflections):
    options = RenderOptions(width=320, height=180, time=6.0, reflections=reflections)
    for k in range(2):  # the second frame runs with the first one's history
        reference, image, stats = frame_pair(engine, str(SCENES / scene), options)
        assert_same(f"occlusion_{scene}_{reflections}_{k}", reference, image)


def test_boxes_at_or_around_the_eye_always_pass():
    view_projection = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, -1.02, -0.202], [0, 0, -1, 0]], np.float64)  # near 0.1
    lo = np.array([[-1, -1, -1], [-1, -1, -10], [-1, -1, -0.5]], np.float64)
    hi = np.array([[1, 1, 1], [1, 1, -5], [1, 1, 0.05]], np.float64)
    assert crosses_near_plane(lo, hi, view_projection).tolist() == [True, False, True]


def test_a_frame_writes_colour_and_depth_whatever_masks_a_failed_one_left(engine, wall):
    """A frame interrupted inside the box tests leaves its target's masks off; the next frame
    still writes colour and depth (moderngl applies masks when it binds the framebuffer)."""
    from renderer.gl.framebuffer import write_masks

    options = RenderOptions(width=320, height=180, camera="/Back", reflections="none")
    reference = engine.render(wall, options).image
    engine.render(wall, RenderOptions(width=320, height=180, camera="/Front", reflections="none"))  # another image in the target
    write_masks(engine.frame_pass._target.fbo, color=False, depth=False)
    assert_same("occlusion_masks_left_off", reference, engine.render(wall, options).image)
