"""Parallax correction (SPEC §3): R' = hit on the proxy box - capture position. In a box room whose
proxy box is the room, a mirror's reflection of a wall marker lands where a ray-box intersection
puts it; at the capture position itself nothing shifts (R' is parallel to R)."""

from __future__ import annotations

import numpy as np
import pytest

import probe_scenes as ps
from conftest import save_failure_images
from renderer.options import RenderOptions

SIZE = 128
ROOM = (np.array([-4.0, 0.0, -4.0]), np.array([4.0, 4.0, 4.0]))
WALLS = {"WallNegX": (0.3, 0.0, 0.3), "WallPosX": (0.2, 0.0, 0.5), "Floor": (0.3, 0.0, 0.1), "Ceiling": (0.5, 0.0, 0.4),
         "WallNegZ": (0.4, 0.0, 0.2), "WallPosZ": (0.1, 0.0, 0.3)}  # no green: green is the marker
MARKER = {"centre": np.array([2.0, 3.0, 3.98]), "half": 0.45, "radiance": (0.0, 3.0, 0.0)}  # on WallPosZ
SPHERE = {"centre": np.array([0.5, 1.8, 0.5]), "radius": 1.5}


def room_stage(folder, name: str, marker_centre=MARKER["centre"], marker_normal=(0, 0, -1)):
    """The room with one green square marker 2 cm off a wall, facing into the room."""
    stage = ps.new_stage(folder / f"{name}.usda")
    ps.box_room(stage, "/World/Room", *ROOM, WALLS)
    ps.panel(stage, "/World/Marker", marker_centre, marker_normal, (0, 1, 0), MARKER["half"], MARKER["half"],
             ps.emissive_material(stage, "/World/Looks/Marker", MARKER["radiance"]))
    return stage


def room_probe(stage, path: str, position, owner: str) -> None:
    """A probe whose proxy box is the room and whose influence reaches 1 m past it, so that every
    point in the room weighs 1 (the default blendDistance is 0.5)."""
    local_room = tuple(corner - position for corner in ROOM)
    ps.probe(stage, path, position, box=local_room, influence=(local_room[0] - 1.0, local_room[1] + 1.0),
             resolution=128, owner=owner)


def marker_pixels(image: np.ndarray) -> np.ndarray:
    rgb = image[..., :3]
    return (rgb[..., 1] > 0.5) & (rgb[..., 1] > 2.0 * np.maximum(rgb[..., 0], rgb[..., 2]))


def centroid(mask: np.ndarray) -> np.ndarray:
    rows, columns = np.nonzero(mask)
    return np.array([columns.mean(), rows.mean()])


@pytest.fixture(scope="module")
def mirror_sphere_room(tmp_path_factory):
    stage = room_stage(tmp_path_factory.mktemp("parallax"), "sphere_room")
    ps.sphere(stage, "/World/Mirror", SPHERE["centre"], SPHERE["radius"], ps.mirror_material(stage, "/World/Looks/Mirror"))
    room_probe(stage, "/World/RoomProbe", SPHERE["centre"], owner="/World/Mirror")
    camera = ps.look_at_camera(stage, "/World/Camera", (0.0, 2.0, 3.4), SPHERE["centre"], focal=24.0)
    return ps.save(stage), camera


def predicted_marker_mask(camera: ps.Pinhole) -> np.ndarray:
    """Ray-trace the reflection: camera ray -> sphere hit P, normal n -> R = d - 2 (d.n) n -> exit of
    P + t R from the room box -> inside the marker square on the +Z wall."""
    rays = camera.rays(SIZE, SIZE)
    t, normal = ps.ray_sphere(camera.eye, rays, SPHERE["centre"], SPHERE["radius"])
    hit_sphere = np.isfinite(t)
    points = camera.eye + np.where(hit_sphere, t, 0.0)[..., None] * rays
    reflected = rays - 2.0 * np.sum(rays * normal, axis=-1, keepdims=True) * normal
    wall = ps.ray_box_exit(points, reflected, *ROOM)
    on_marker = (np.abs(wall[..., 0] - MARKER["centre"][0]) < MARKER["half"]) & \
                (np.abs(wall[..., 1] - MARKER["centre"][1]) < MARKER["half"]) & (wall[..., 2] > ROOM[1][2] - 0.05)
    return hit_sphere & on_marker


def test_reflected_marker_lands_where_a_ray_box_intersection_predicts(engine, mirror_sphere_room):
    path, camera = mirror_sphere_room
    predicted = predicted_marker_mask(camera)
    assert predicted.sum() >= 12, "the marker must be visible in the mirror"
    sphere = camera.sphere_pixels(SPHERE["centre"], SPHERE["radius"], SIZE, SIZE, inset=0.0)
    where = {}
    for mode in ("parallax", "probes"):
        image = engine.render(path, RenderOptions(width=SIZE, height=SIZE, reflections=mode, strategy="gs",
                                                  fallback_light="none")).image
        seen = marker_pixels(image) & sphere
        assert seen.sum() >= 6, f"{mode}: no marker in the mirror"
        where[mode] = centroid(seen)
        if mode == "parallax" and np.linalg.norm(where[mode] - centroid(predicted)) > 2.0:
            save_failure_images("parallax_marker", image, np.repeat(predicted[..., None], 3, axis=-1).astype(np.float32))
    error = np.linalg.norm(where["parallax"] - centroid(predicted))
    assert error <= 2.0, f"parallax: marker at {where['parallax'].round(1)}, ray-box predicts {centroid(predicted).round(1)}"
    # the correction matters here: without it the marker is visibly elsewhere
    assert np.linalg.norm(where["probes"] - centroid(predicted)) > error + 2.0


def test_at_the_capture_position_nothing_shifts(engine, tmp_path):
    """A mirror floor with the probe lying on it: the pixel showing the capture position reflects the
    same in `probes` and `parallax`; away from it parallax shifts the reflection."""
    stage = room_stage(tmp_path, "floor_room", marker_centre=(-1.0, 0.8, -3.98), marker_normal=(0, 0, 1))
    capture = np.array([0.5, 0.05, -0.5])
    ps.panel(stage, "/World/MirrorFloor", (0.0, capture[1], 0.0), (0, 1, 0), (0, 0, -1), 3.9, 3.9,
             ps.mirror_material(stage, "/World/Looks/Mirror"))
    room_probe(stage, "/World/FloorProbe", capture, owner="/World/MirrorFloor")
    camera = ps.look_at_camera(stage, "/World/Camera", (0.0, 2.2, 3.5), capture, focal=30.0)
    path = ps.save(stage)
    images = {mode: engine.render(path, RenderOptions(width=SIZE, height=SIZE, reflections=mode, strategy="gs",
                                                      fallback_light="none")).image
              for mode in ("probes", "parallax")}
    difference = np.abs(images["parallax"] - images["probes"])[..., :3].max(axis=-1)
    column, row = (int(v) for v in camera.project(capture, SIZE, SIZE))
    near = difference[row - 1:row + 2, column - 1:column + 2]
    assert near.max() <= 0.02, f"probes and parallax differ by {near.max():.3f} at the capture position"
    assert difference.max() > 2.0, "parallax correction moved no reflection of the marker"
