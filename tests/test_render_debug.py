"""Probe placement aids: --debug boxes, weights, coverage."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from renderer.camera import camera_view
from renderer.options import RenderOptions
from renderer.shading.environment import debug_color

pytestmark = pytest.mark.gl
ROOM = str(Path(__file__).resolve().parents[1] / "service" / "bundled_scenes" / "mirror_room.usda")


def render(engine, debug):
    return engine.render(ROOM, RenderOptions(width=160, height=90, probe_size=32, debug=debug, msaa=1))


def test_weights_view_paints_the_room_in_its_probe_colour(engine):
    """Everything inside the room probe's influence (grown past its blend distance) weighs 1."""
    image = render(engine, "weights").image[..., :3]
    expected = np.asarray(debug_color("/World/RoomProbe"), np.float32)
    error = np.abs(image[5:-5, 5:-5] - expected).max(axis=-1)
    assert np.mean(error < 1e-3) > 0.995 and error.max() < 0.05  # seam pixels hit geometry just outside the room


def test_coverage_view_is_white_where_the_probe_saw_geometry(engine):
    """The room is closed: every reflection direction hits a wall, so coverage is 1 everywhere."""
    image = render(engine, "coverage").image[..., :3]
    error = np.abs(image[5:-5, 5:-5] - 1.0).max(axis=-1)
    assert np.mean(error < 1e-3) > 0.995 and error.max() < 0.05  # seam pixels hit geometry just outside the room


def test_boxes_view_draws_the_proxy_box_edges_over_the_frame(engine):
    """A box corner on screen is drawn in the probe's colour; away from edges the frame is unchanged."""
    plain = render(engine, None)
    boxes = render(engine, "boxes")
    changed = np.any(np.abs(boxes.image - plain.image) > 1e-3, axis=-1)
    assert 0.0 < changed.mean() < 0.1, "lines cover some pixels, not most"
    camera = next(iter(plain.frame.cameras.values()))
    vp = camera_view(camera, 160, 90).view_projection.astype(np.float64)
    probe = plain.frame.probes[0]
    corner = np.asarray(probe.world, np.float64) @ np.append(np.asarray(probe.box_max, np.float64) * [1, 1, -1] + [0, 0, 0], 1.0)
    clip = vp @ corner
    ndc = clip[:3] / clip[3]
    if clip[3] > 0 and np.all(np.abs(ndc[:2]) < 0.9):
        x, y = int((ndc[0] + 1) / 2 * 160), int((1 - ndc[1]) / 2 * 90)
        assert changed[max(0, y - 2):y + 3, max(0, x - 2):x + 3].any(), "no line near the projected box corner"
