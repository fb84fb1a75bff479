"""Scene listing, info and uploads (validated, confined to their folder, content-addressed)."""

from __future__ import annotations

import hashlib
import re
import uuid
from pathlib import Path

import pytest

from .support import SCENES_DIR, decode


def unique_copy(name: str) -> bytes:
    """A bundled .usda with a unique comment, so each run uploads a new file."""
    text = (SCENES_DIR / f"{name}.usda").read_text()
    return text.replace("\n", f"\n# upload {uuid.uuid4().hex}\n", 1).encode()


def assert_no_server_paths(text: str) -> None:
    assert "staging" not in text and not re.search(r"(^|[\s\"'@(])/[A-Za-z]", text), text


def upload(api, content: bytes, filename: str = "scene.usda"):
    return api.post("/v1/scenes", files={"file": (filename, content, "application/octet-stream")})


def test_list_has_every_bundled_scene_with_its_info(api):
    scenes = {entry["id"]: entry for entry in api.get("/v1/scenes").json()["scenes"]}
    for name in ("mirror_room", "reflections_showcase", "cubemap_markers", "stress"):
        assert scenes[name]["source"] == "bundled"
        assert scenes[name]["cameras"] == ["/World/Camera"]
        assert scenes[name]["triangles"] > 0
    if api.server is not None:  # the local server serves this checkout's scenes folder
        stems = {path.stem for path in SCENES_DIR.iterdir() if path.suffix in (".usda", ".usdc", ".usdz")}
        assert stems == {name for name, entry in scenes.items() if entry["source"] == "bundled"}


def test_one_scene_info_matches_the_scene_file(api):
    entry = api.get("/v1/scenes/mirror_room").json()
    assert entry["id"] == "mirror_room" and entry["up_axis"] == "Y" and entry["fps"] == 24
    probes = {probe["path"]: probe for probe in entry["probes"]}
    room = probes["/World/RoomProbe"]
    assert room["position"] == pytest.approx([0.6, 1.4, -0.5])
    # probe:boxMin/boxMax (−4.6, −1.4, −3.5)–(3.4, 2.6, 4.5) are local; info answers in stage coordinates
    assert room["box_min"] == pytest.approx([0.6 - 4.6, 1.4 - 1.4, -0.5 - 3.5])
    assert room["box_max"] == pytest.approx([0.6 + 3.4, 1.4 + 2.6, -0.5 + 4.5])
    assert room["resolution"] == 256 and room["automatic"] is False
    assert "/World/MirrorSphere" in entry["reflective"]
    assert {"path": "/World/CeilingLamp", "type": "sphere"} in entry["lights"]


def test_upload_is_content_addressed_renderable_and_deletable(api):
    content = unique_copy("cubemap_markers")
    expected_id = "u-" + hashlib.sha256(content).hexdigest()[:16]
    first = upload(api, content)
    assert first.status_code == 201, first.text
    assert first.json()["id"] == expected_id and first.json()["created"] is True
    assert first.json()["triangles"] == api.get("/v1/scenes/cubemap_markers").json()["triangles"]
    again = upload(api, content, "other-name.usda")
    assert again.status_code == 200 and again.json() == dict(first.json(), created=False)
    listed = {entry["id"]: entry for entry in api.get("/v1/scenes").json()["scenes"]}
    assert listed[expected_id]["source"] == "uploaded"

    frame = api.render(expected_id, width=32, height=32, probe_size=8)
    assert frame.status_code == 200 and decode(frame.content, ".png").size == (32, 32)

    assert api.delete(f"/v1/scenes/{expected_id}").status_code == 204
    assert api.get(f"/v1/scenes/{expected_id}").status_code == 404
    assert api.render(expected_id, width=32, height=32).status_code == 404
    assert api.delete(f"/v1/scenes/{expected_id}").status_code == 404


def test_upload_whose_sublayer_leaves_its_folder_is_refused(api):
    neighbour = upload(api, unique_copy("cubemap_markers"))
    assert neighbour.status_code == 201
    escaping = (f"#usda 1.0\n(\n    subLayers = [@../{neighbour.json()['id']}/scene.usda@]\n)\n"
                f"# {uuid.uuid4().hex}\n").encode()
    answer = upload(api, escaping)
    assert answer.status_code == 422, answer.text
    body = answer.json()
    assert body["error"] == "invalid_scene" and "outside" in body["detail"]
    assert_no_server_paths(answer.text)
    escaping_id = "u-" + hashlib.sha256(escaping).hexdigest()[:16]
    assert api.get(f"/v1/scenes/{escaping_id}").status_code == 404
    api.delete(f"/v1/scenes/{neighbour.json()['id']}")


def test_truncated_usdc_is_refused_with_usd_diagnostics(api):
    truncated = (SCENES_DIR / "assets" / "stress_assets.usdc").read_bytes()[:3000]
    answer = upload(api, truncated, "broken.usdc")
    assert answer.status_code == 422, answer.text
    body = answer.json()
    assert body["error"] == "invalid_scene" and body["problems"]
    assert any("corrupt" in problem or "truncated" in problem for problem in body["problems"])
    assert_no_server_paths(answer.text)
    truncated_id = "u-" + hashlib.sha256(truncated).hexdigest()[:16]
    assert truncated_id not in {entry["id"] for entry in api.get("/v1/scenes").json()["scenes"]}


def test_upload_needs_a_usd_extension_and_a_file_field(api):
    wrong = upload(api, b"#usda 1.0\n", "scene.txt")
    assert wrong.status_code == 400 and ".usda" in wrong.json()["detail"]
    missing = api.post("/v1/scenes", files={"other": ("scene.usda", b"#usda 1.0\n")})
    assert missing.status_code == 400 and "file" in missing.json()["detail"]
    empty = upload(api, b"")
    assert empty.status_code == 400
    not_multipart = api.post("/v1/scenes", json={"file": "scene.usda"})
    assert not_multipart.status_code == 400


def test_bundled_scenes_cannot_be_deleted(api):
    answer = api.delete("/v1/scenes/mirror_room")
    assert answer.status_code == 400 and answer.json()["error"] == "read_only"
    assert api.get("/v1/scenes/mirror_room").status_code == 200


SKIPPED = Path(__file__).parent / "scenes" / "skipped_features.usda"
SKIPPED_FEATURES = {"asset", "light", "subdivision", "skinning", "shader-input", "shader", "prim-type",
                    "draw-mode", "normals"}


def test_upload_answer_and_scene_info_list_the_warnings(api):
    text = SKIPPED.read_text().replace("\n", f"\n# upload {uuid.uuid4().hex}\n", 1)
    missing = upload(api, text.encode())
    assert missing.status_code == 422 and "./gone.usda not found" in missing.json()["detail"], missing.text
    answer = upload(api, text.replace("prepend references = @./gone.usda@", "").encode())  # an upload must be complete
    assert answer.status_code == 201, answer.text
    warnings = answer.json()["warnings"]
    assert {w["feature"] for w in warnings} == SKIPPED_FEATURES - {"asset"} and len(warnings) == 9
    assert {"prim": "/World/Subdivided", "feature": "subdivision", "detail": "catmullClark drawn as its cage"} in warnings
    for warning in warnings:
        assert_no_server_paths(warning["detail"])
    scene_id = answer.json()["id"]
    assert api.get(f"/v1/scenes/{scene_id}").json()["warnings"] == warnings

    frame = api.render(scene_id, width=32, height=18, reflections="none")
    assert frame.status_code == 200 and frame.headers["x-scene-warnings"] == "9"
    cached = api.get(f"/v1/scenes/{scene_id}/frame.png", params={"width": 32, "height": 18})
    assert cached.status_code == 200 and cached.headers["x-scene-warnings"] == "9"
    bake = api.post("/v1/bakes", json={"scene": scene_id, "position": [0, 0, 1], "size": 4})
    assert bake.status_code == 201, bake.text
    assert bake.headers["x-scene-warnings"] == "9"
    api.delete(f"/v1/scenes/{scene_id}")


def test_bundled_scene_without_skipped_features_has_no_warnings(api):
    assert api.get("/v1/scenes/mirror_room").json()["warnings"] == []
