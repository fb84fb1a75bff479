"""`--preset blender` in Blender itself (bpy 5.0.1, the lock's `engines` group in its own venv, `.engines`):
the World the bake's README.txt describes, rendered with Cycles by a camera looking along ±X, ±Y, ±Z and
two off-axis directions of cubemap_markers (turned into Blender's Z-up as the README says, +90 degrees
about X), shows each marker's colour where the USD scene puts it."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from .support import REPO_ROOT, marker_table, open_stage

BLENDER_PYTHON = REPO_ROOT / ".engines" / "bin" / "python"
VIEWS_SCRIPT = Path(__file__).parent / "engines" / "blender_views.py"
LOOKS = ("px", "nx", "py", "ny", "pz", "nz", "edge_px_near_pz", "off_axis_pz")
# Blender's Linear lookup wraps the lat-long's top row onto its bottom one: within half a row of a pole
# (0.7 degrees at --size 64) it blends both poles' markers, so ±Y are looked at from 0.9 degrees off.
POLE_TILT = math.radians(0.9)

needs_bpy = pytest.mark.skipif(not BLENDER_PYTHON.exists() or sys.version_info[:2] != (3, 11),
                               reason="bpy is not installed (`make venv` syncs the engines group into .engines)")


def look(direction) -> list[float]:
    d = np.asarray(direction, np.float64)
    if abs(d[1]) == 1.0:
        d = np.array([math.sin(POLE_TILT), d[1] * math.cos(POLE_TILT), 0.0])
    return [float(v) for v in d]


@pytest.fixture(scope="module")
def blender_views(tmp_path_factory) -> dict:
    bake = tmp_path_factory.mktemp("blender-bake")
    scene = REPO_ROOT / "service" / "bundled_scenes" / "cubemap_markers.usda"
    subprocess.run([sys.executable, "-m", "renderer", "bake", str(scene), "--probe", "/World/MarkerProbe",
                    "--size", "64", "--preset", "blender", "--quiet", "--out", str(bake)], check=True, cwd=REPO_ROOT)
    markers = marker_table(open_stage("cubemap_markers"))
    directions = [look(markers[name]["direction"]) for name in LOOKS]
    result = subprocess.run([str(BLENDER_PYTHON), str(VIEWS_SCRIPT), str(bake / "blender_latlong.exr"),
                             str(tmp_path_factory.mktemp("blender-views")), json.dumps(directions)],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-4000:]
    views = next(line for line in result.stdout.splitlines() if line.startswith("VIEWS "))
    return {"markers": markers, "seen": json.loads(views.removeprefix("VIEWS "))}


@needs_bpy
def test_blender_shows_each_marker_where_the_usd_scene_puts_it(blender_views):
    for name, seen in zip(LOOKS, blender_views["seen"]):
        expected = np.asarray(blender_views["markers"][name]["emissiveColor"], np.float64)
        seen = np.asarray(seen)
        # the colour exactly (chromaticity within 3 %); its level within the bilinear blur of a marker
        # about 2.4 texels across (lat-long resampled from the bake's cube, then by Blender)
        np.testing.assert_allclose(seen / seen.max(), expected / expected.max(), atol=0.03,
                                   err_msg=f"Blender looking at marker {name}")
        assert 0.8 * expected.max() <= seen.max() <= 1.03 * expected.max(), f"Blender at marker {name}: {seen}"
