"""Frames over HTTP, decoded and checked by numbers against the scenes' geometry."""

from __future__ import annotations

import numpy as np

from .support import decode, open_stage, project, world_position

SMALL = {"width": 160, "height": 90, "probe_size": 32}


def test_png_frame_has_the_requested_size_and_headers(api):
    answer = api.render("mirror_room", format="png", **SMALL)
    assert answer.status_code == 200, answer.text
    assert answer.headers["content-type"] == "image/png"
    assert answer.headers["x-content-type-options"] == "nosniff"
    image = decode(answer.content, ".png")
    assert image.size == (160, 90) and image.format == "uint8" and image.pixels.shape[2] in (3, 4)
    timing = dict(entry.split(";")[0:2] for entry in answer.headers["server-timing"].split(", "))
    for phase in ("queue", "load", "animate", "capture", "shade", "readback", "encode", "worker", "total"):
        assert phase in timing, phase
        assert float(timing[phase].removeprefix("dur=")) >= 0
    assert float(timing["total"][4:]) >= float(timing["worker"][4:]) > 0
    # each phase is followed by its parts (`phase.part`), which add up to it within 5 % (or 1 ms)
    names = list(timing)
    ms = {name: float(value.removeprefix("dur=")) for name, value in timing.items()}
    for phase in ("animate", "prepare", "capture", "shade"):
        parts = [name for name in names if name.startswith(f"{phase}.")]
        assert parts and names.index(parts[0]) == names.index(phase) + 1, (phase, names)
        assert abs(sum(ms[name] for name in parts) - ms[phase]) <= max(0.05 * ms[phase], 1.0), (phase, timing)
    assert {"capture.shadow_maps", "capture.probe_faces", "shade.opaque", "shade.resolve"} <= set(names)


def test_exr_frame_is_linear_half_rgba(api):
    answer = api.render("mirror_room", format="exr", **SMALL)
    assert answer.status_code == 200, answer.text
    assert answer.headers["content-type"] == "image/x-exr"
    image = decode(answer.content, ".exr")
    assert image.size == (160, 90) and image.format == "half" and image.channels == ["R", "G", "B", "A"]
    assert np.isfinite(image.pixels).all() and image.pixels[..., :3].max() > 0


def _centre_rgb(image, column: float, row: float) -> np.ndarray:
    c, r = int(column), int(row)
    return image.pixels[r - 1:r + 2, c - 1:c + 2, :3].reshape(-1, 3).mean(axis=0)


def test_mirror_sphere_centre_shows_the_wall_behind_the_camera(api):
    """The camera looks at the sphere's centre, so the centre pixel reflects straight back past the
    camera. Cast that ray in the room box (−4, 0, −4)–(4, 4, 4) to find the wall it hits, and check
    the pixel has that wall's displayColor chromaticity (parallax reflections), which `none` lacks."""
    from pxr import UsdGeom

    stage = open_stage("mirror_room")
    sphere = np.array(world_position(stage, "/World/MirrorSphere"))
    camera = np.array(world_position(stage, "/World/Camera"))
    back = (camera - sphere) / np.linalg.norm(camera - sphere)
    walls = {"WallPosX": (0, 4.0), "WallNegX": (0, -4.0), "WallPosZ": (2, 4.0), "WallNegZ": (2, -4.0)}
    distances = {name: (plane - sphere[axis]) / back[axis] for name, (axis, plane) in walls.items()
                 if back[axis] != 0 and (plane - sphere[axis]) / back[axis] > 0}
    hit_wall = min(distances, key=distances.get)
    hit_point = sphere + distances[hit_wall] * back
    assert 0 < hit_point[1] < 4, "the reflected ray must hit a wall, not the floor or ceiling"
    colours = {name: np.array(UsdGeom.Gprim(stage.GetPrimAtPath(f"/World/Room/{name}")).GetDisplayColorAttr().Get()[0])
               for name in walls}
    chroma = {name: colour / colour.sum() for name, colour in colours.items()}

    column, row = project(stage, sphere, 320, 180)
    assert abs(column - 160) < 1 and abs(row - 90) < 1
    images = {}
    for mode in ("parallax", "none"):
        answer = api.render("mirror_room", format="exr", width=320, height=180, probe_size=64, reflections=mode)
        assert answer.status_code == 200, answer.text
        images[mode] = decode(answer.content, ".exr")
    seen = _centre_rgb(images["parallax"], column, row)
    seen_chroma = seen / seen.sum()
    errors = {name: np.abs(seen_chroma - value).sum() for name, value in chroma.items()}
    assert min(errors, key=errors.get) == hit_wall, f"centre pixel {seen} is nearest to {min(errors, key=errors.get)}"
    assert errors[hit_wall] < 0.1, f"centre pixel {seen} vs {hit_wall} {colours[hit_wall]}"
    assert _centre_rgb(images["none"], column, row).sum() < 0.25 * seen.sum()


def test_orbiting_sphere_moves_between_two_time_codes(api):
    """MirrorSphere's centre at t = 0 and t = 6 (read from the stage) projects to two pixels that no
    other sphere covers at either time: both change between the frames, while the sky in the top-left
    corner stays the same."""
    stage = open_stage("reflections_showcase")
    frames = {}
    for time_code in (0.0, 6.0):
        answer = api.render("reflections_showcase", format="exr", width=320, height=180, probe_size=32,
                            time=time_code)
        assert answer.status_code == 200, answer.text
        frames[time_code] = decode(answer.content, ".exr").pixels[..., :3]
    difference = np.abs(frames[6.0] - frames[0.0]).sum(axis=2)
    scale = max(frames[0.0].sum(axis=2).mean(), 1e-3)
    for time_code in (0.0, 6.0):
        column, row = project(stage, world_position(stage, "/World/Spheres/MirrorOrbit/MirrorSphere", time_code),
                              320, 180, time_code)
        assert 0 <= column < 320 and 0 <= row < 180
        moved = difference[int(row) - 1:int(row) + 2, int(column) - 1:int(column) + 2].mean()
        assert moved > 0.2 * scale, f"nothing changed at the sphere's position for t = {time_code}"
    assert difference[:4, :4].mean() < 0.01 * scale


def test_cacheable_get_has_etag_and_answers_304(api):
    url = "/v1/scenes/mirror_room/frame.png?width=96&height=54&probe_size=16"
    first = api.get(url)
    assert first.status_code == 200, first.text
    etag = first.headers["etag"]
    assert etag.startswith('"') and "no-cache" in first.headers["cache-control"]
    assert decode(first.content, ".png").size == (96, 54)
    again = api.get(url, headers={"If-None-Match": etag})
    assert again.status_code == 304 and again.headers["etag"] == etag and not again.content
    assert api.get(url, headers={"If-None-Match": f'W/"other", {etag}'}).status_code == 304
    other = api.get(url.replace("width=96", "width=98"), headers={"If-None-Match": etag})
    assert other.status_code == 200 and other.headers["etag"] != etag
    # default values spelled out normalise to the same ETag
    explicit = api.get(url + "&reflections=parallax&bounces=1", headers={"If-None-Match": etag})
    assert explicit.status_code == 304


def test_get_and_post_render_the_same_pixels(api):
    options = {"width": 64, "height": 36, "probe_size": 16, "strategy": "multipass"}
    posted = api.render("mirror_room", format="exr", **options)
    query = "&".join(f"{k}={v}" for k, v in options.items())
    fetched = api.get(f"/v1/scenes/mirror_room/frame.exr?{query}")
    assert posted.status_code == fetched.status_code == 200
    assert np.array_equal(decode(posted.content, ".exr").pixels, decode(fetched.content, ".exr").pixels)


def test_purposes_are_a_render_option(api):
    default = api.get("/v1/scenes/mirror_room/frame.png", params={"width": 32, "height": 18, "probe_size": 8})
    chosen = api.get("/v1/scenes/mirror_room/frame.png",
                     params={"width": 32, "height": 18, "probe_size": 8, "purposes": ["default", "render", "proxy"]})
    assert default.status_code == chosen.status_code == 200, chosen.text
    assert default.headers["etag"] != chosen.headers["etag"]
    posted = api.render("mirror_room", width=32, height=18, probe_size=8, purposes=["default", "render", "proxy"])
    assert posted.status_code == 200 and posted.content == chosen.content
