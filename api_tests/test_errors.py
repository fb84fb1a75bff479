"""Every error path of SPEC §6 answers its status with `{"error": CODE, "detail": TEXT}`; nothing
answers 500."""

from __future__ import annotations

import pytest

TINY = {"width": 16, "height": 16, "probe_size": 8}


def assert_error(answer, status: int, code: str | None = None, mentions: str | None = None) -> dict:
    assert answer.status_code == status, answer.text
    assert answer.headers["content-type"] == "application/json"
    body = answer.json()
    assert {"error", "detail"} <= set(body) <= {"error", "detail", "problems"}
    assert isinstance(body["detail"], str) and "\n" not in body["detail"] and body["detail"]
    if code:
        assert body["error"] == code
    if mentions:
        assert mentions in body["detail"]
    return body


@pytest.mark.parametrize("raw, mentions", [
    (b'{"scene": "mirror_room", "width": 16', "malformed JSON"),
    (b"[1, 2, 3]", "body"),
    (b"", "body"),
    (b'{"scene": "mirror_room", "width": "abc"}', "width"),
    (b'{"scene": "mirror_room", "width": 16.5}', "width"),
    (b'{"scene": "mirror_room", "time": "soon"}', "time"),
    (b'{"scene": 42}', "scene"),
    (b'{"scene": "mirror_room", "bounces": 9}', "bounces"),
    (b'{"scene": "mirror_room", "reflections": "mirror"}', "reflections"),
    (b'{"scene": "mirror_room", "format": "jpg"}', "format"),
    (b'{"scene": "mirror_room", "widht": 16}', "widht"),
    (b'{"scene": "mirror_room", "time": NaN}', "time"),
    (b'{"scene": "mirror_room", "time": Infinity}', "time"),
    (b'{"scene": "mirror_room", "width": 0}', "width"),
    (b'{"scene": "mirror_room", "purposes": ["default", "hidden"]}', "purposes"),
    (b'{"scene": "mirror_room", "purposes": []}', "purposes"),
    (b'{"scene": "mirror_room", "purposes": "default"}', "purposes"),
])
def test_bad_render_bodies_answer_400(api, raw, mentions):
    answer = api.post("/v1/render", content=raw, headers={"Content-Type": "application/json"})
    assert_error(answer, 400, mentions=mentions)


@pytest.mark.parametrize("query, mentions", [
    ("width=abc", "width"), ("time=nan", "time"), ("time=inf", "time"), ("bounces=0", "bounces"),
    ("tonemap=filmic", "tonemap"), ("colour=red", "colour"), ("purposes=hidden", "purposes"),
])
def test_bad_frame_queries_answer_400(api, query, mentions):
    assert_error(api.get(f"/v1/scenes/mirror_room/frame.png?{query}"), 400, mentions=mentions)


def test_bad_frame_extension_answers_400(api):
    assert_error(api.get("/v1/scenes/mirror_room/frame.jpg"), 400, mentions="image_format")


@pytest.mark.parametrize("fields, status, mentions", [
    ({"width": 100_000}, 413, "limit"),
    ({"height": 10**12}, 413, "limit"),
    ({"probe_size": 100_000}, 413, "probe_size"),
])
def test_huge_sizes_answer_413(api, fields, status, mentions):
    assert_error(api.render("mirror_room", **{**TINY, **fields}), status, "too_large", mentions)


def test_side_from_the_cameras_aspect_over_the_limit_answers_413(api):
    # mirror_room's camera is 16:9: a height of 2400 takes a width of 4267, over the default max_width 4096
    assert_error(api.render("mirror_room", height=2400, probe_size=8), 413, "too_large", "4267×2400")
    assert_error(api.get("/v1/scenes/mirror_room/frame.png", params={"height": 2400}), 413, "too_large", "limit")


def test_bad_bake_purposes_answer_400(api):
    answer = api.post("/v1/bakes", json={"scene": "cubemap_markers", "position": [0, 1, 0], "purposes": ["hidden"]})
    assert_error(answer, 400, mentions="purposes")


def test_huge_bake_size_answers_413(api):
    answer = api.post("/v1/bakes", json={"scene": "cubemap_markers", "position": [0, 1, 0], "size": 100_000})
    assert_error(answer, 413, "too_large")


def test_body_over_the_limit_answers_413(api):
    padding = "x" * (2 * 1024 * 1024)
    answer = api.post("/v1/render", content=f'{{"scene": "mirror_room", "camera": "{padding}"}}',
                      headers={"Content-Type": "application/json"})
    assert_error(answer, 413, "too_large")


@pytest.mark.parametrize("path", ["/v1/scenes/no_such_scene", "/v1/scenes/u-0123456789abcdef",
                                  "/v1/scenes/no_such_scene/frame.png"])
def test_unknown_scene_answers_404(api, path):
    assert_error(api.get(path), 404, "not_found")


def test_unknown_scene_in_a_body_answers_404(api):
    assert_error(api.render("no_such_scene", **TINY), 404, "not_found", "no_such_scene")
    answer = api.post("/v1/bakes", json={"scene": "no_such_scene", "position": [0, 0, 0]})
    assert_error(answer, 404, "not_found")


def test_unknown_camera_and_probe_prims_answer_404(api):
    assert_error(api.render("mirror_room", camera="/World/NoCamera", **TINY), 404, "not_found", "/World/NoCamera")
    answer = api.post("/v1/bakes", json={"scene": "mirror_room", "probe": "/World/NoProbe", "size": 8})
    assert_error(answer, 404, "not_found", "/World/NoProbe")


@pytest.mark.parametrize("body, mentions", [
    ({"scene": "cubemap_markers", "size": 8}, "probe or position"),
    ({"scene": "cubemap_markers", "probe": "/World/MarkerProbe", "position": [0, 1, 0]}, "probe or position"),
    ({"scene": "cubemap_markers", "position": [0, 1]}, "position"),
    ({"scene": "cubemap_markers", "position": [0, 1, 0], "layout": "cube", "format": "png"}, "EXR only"),
    ({"scene": "cubemap_markers", "position": [0, 1, 0], "layout": "sphere"}, "layout"),
    ({"scene": "cubemap_markers", "position": [0, 1, 0], "mips": "yes"}, "mips"),
])
def test_bad_bake_bodies_answer_400(api, body, mentions):
    assert_error(api.post("/v1/bakes", json=body), 400, mentions=mentions)


def test_unknown_bake_and_face(api):
    missing = "0123456789abcdef0123456789abcdef"
    for path in (f"/v1/bakes/{missing}/manifest.json", f"/v1/bakes/{missing}/faces/px.exr",
                 f"/v1/bakes/{missing}/files/px.exr", f"/v1/bakes/{missing}.zip"):
        assert_error(api.get(path), 404, "not_found")
    assert_error(api.delete(f"/v1/bakes/{missing}"), 404, "not_found")
    assert_error(api.get(f"/v1/bakes/{missing}/faces/up.exr"), 400, mentions="face")
    assert_error(api.get("/v1/bakes/not-hex/manifest.json"), 400, mentions="bake_id")


def test_wrong_method_answers_405_json(api):
    assert_error(api.put("/v1/render", json={}), 405, "method_not_allowed")
