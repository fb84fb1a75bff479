"""Animation: the showcase's orbiting spheres are where their time samples say, in the loader's
scene data and in rendered pixels."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from pxr import Usd

from renderer.camera import camera_view
from renderer.options import RenderOptions
from renderer.scene.stage import open_scene
from tests.conftest import save_failure_images

pytestmark = pytest.mark.gl
SHOWCASE = Path(__file__).resolve().parents[1] / "service" / "bundled_scenes" / "reflections_showcase.usda"
ORBITS = ["MirrorOrbit/MirrorSphere", "ReflectionAmountOrbit/ReflectionAmountSphere", "DiffuseOrbit/DiffuseSphere"]


def orbit_centre(orbit: dict, t: float) -> np.ndarray:
    """c(t) = (R sin theta, h, R cos theta), theta = theta0 + rate t (degrees), from customData.orbit."""
    theta = math.radians(orbit["baseAngleDegrees"] + orbit["degreesPerFrame"] * t)
    return np.array([orbit["radius"] * math.sin(theta), orbit["height"], orbit["radius"] * math.cos(theta)])


@pytest.fixture(scope="module")
def orbits() -> dict[str, dict]:
    stage = Usd.Stage.Open(str(SHOWCASE))
    return {f"/World/Spheres/{name}": dict(stage.GetPrimAtPath(f"/World/Spheres/{name.split('/')[0]}").GetCustomDataByKey("orbit"))
            for name in ORBITS}


@pytest.mark.parametrize("t", [0.0, 7.0, 23.5, 47.0])
def test_loader_places_orbiting_spheres_on_their_orbit(orbits, t):
    frame = open_scene(str(SHOWCASE)).evaluate(t)
    items = {item.path: item for item in frame.items}
    for path, orbit in orbits.items():
        assert np.allclose(items[path].world_center, orbit_centre(orbit, t), atol=1e-4), path


def project(point: np.ndarray, view_projection: np.ndarray, width: int, height: int) -> tuple[float, float]:
    clip = view_projection.astype(np.float64) @ np.append(point, 1.0)
    ndc = clip[:3] / clip[3]
    return (ndc[0] + 1.0) / 2.0 * width, (1.0 - ndc[1]) / 2.0 * height


def test_orbiting_sphere_moves_in_the_frame_to_its_predicted_pixel(engine, orbits):
    """The diffuse (green) sphere's centre projects to the predicted pixel at t = 0 and t = 8, and the
    pixel there is green at its own time but not at the other."""
    width, height = 320, 180
    path = "/World/Spheres/DiffuseOrbit/DiffuseSphere"
    frames = {}
    for t in (0.0, 8.0):
        options = RenderOptions(time=t, width=width, height=height, reflections="none")
        result = engine.render(str(SHOWCASE), options)
        camera = next(iter(result.frame.cameras.values()))
        vp = camera_view(camera, width, height).view_projection
        frames[t] = (result.image, project(orbit_centre(orbits[path], t), vp, width, height))
    for t, (image, (x, y)) in frames.items():
        other = frames[8.0 if t == 0.0 else 0.0][0]
        row, col = int(y), int(x)
        r, g, b = image[row, col, :3]
        if not (g > 1.3 * r and g > 1.3 * b):
            save_failure_images(f"orbit_t{t:g}", image)
        assert g > 1.3 * r and g > 1.3 * b, f"pixel ({col}, {row}) at t={t} is not the green sphere: {image[row, col]}"
        assert not np.allclose(other[row, col], image[row, col], atol=0.02), "the sphere did not move away"
