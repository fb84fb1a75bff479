"""Batch jobs over HTTP: frames and bakes jobs complete with every item downloadable and zipped,
progress never goes backwards, cancel stops new items, a restarted server resumes its job without
rendering a finished item again, bad requests get 4xx in the error shape, Idempotency-Key."""

from __future__ import annotations

import io
import json
import shutil
import time
import zipfile

import httpx
import numpy as np
import pytest

from .support import FACE_NAMES, SCENES_DIR, LocalServer, decode

SHOWCASE = "reflections_showcase"
PROBES = ["/World/Spheres/MirrorOrbit/MirrorSphere", "/World/Spheres/BrushedMetalSphere",
          "/World/Spheres/ReflectionAmountOrbit/ReflectionAmountSphere"]
SMALL_FRAMES = {"scene": SHOWCASE, "kind": "frames", "width": 160, "height": 90, "probe_size": 32, "strategy": "gs"}
FINAL_STATES = ("done", "failed", "cancelled")


def start_job(client, body: dict, **headers) -> str:
    answer = client.post("/v1/jobs", json=body, headers=headers)
    assert answer.status_code == 202, answer.text
    job = answer.json()
    assert job["url"] == f"/v1/jobs/{job['id']}" and answer.headers["location"] == job["url"]
    return job["id"]


def follow(client, job_id: str, until, timeout: float = 240) -> tuple[dict, list[int]]:
    """Poll the job until `until(state)`; returns the last state and every `done` seen."""
    seen = []
    give_up = time.monotonic() + timeout
    while time.monotonic() < give_up:
        state = client.get(f"/v1/jobs/{job_id}").json()
        seen.append(state["progress"]["done"])
        if until(state):
            return state, seen
        time.sleep(0.1)
    raise AssertionError(f"job {job_id} did not get there within {timeout:g} s: {state['state']} {state['progress']}")


def finished(state: dict) -> bool:
    return state["state"] in FINAL_STATES


def zip_names(data: bytes) -> list[str]:
    return sorted(zipfile.ZipFile(io.BytesIO(data)).namelist())


@pytest.fixture(scope="module")
def frames_job(api):
    job_id = start_job(api, {**SMALL_FRAMES, "start": 0, "end": 10, "step": 2})
    state, seen = follow(api, job_id, finished)
    return job_id, state, seen


def test_a_frames_job_completes_with_every_item_timed(frames_job):
    job_id, state, seen = frames_job
    assert state["state"] == "done", state
    assert state["progress"] == {"done": 6, "failed": 0, "total": 6}
    assert seen == sorted(seen), f"progress went backwards: {seen}"
    assert [item["index"] for item in state["items"]] == list(range(6))
    assert [item["time"] for item in state["items"]] == [0.0, 2.0, 4.0, 6.0, 8.0, 10.0]
    for item in state["items"]:
        assert item["url"] == f"/v1/jobs/{job_id}/items/{item['index']}"
        assert item["timings_ms"]["frame"] > 0 and item["timings_ms"]["item"] >= item["timings_ms"]["frame"]
        assert item["attempt"] == 1
    assert state["errors"] == [] and state["retried"] == [] and state["error"] is None and state["eta_s"] is None


def test_frames_items_equal_single_renders_at_their_times(api, frames_job):
    """The showcase's probes update every frame, so a job's frame equals a one-frame render."""
    job_id, _, _ = frames_job
    answer = api.get(f"/v1/jobs/{job_id}/items/3")
    assert answer.status_code == 200 and answer.headers["content-type"] == "image/x-exr"
    item = decode(answer.content, ".exr")
    assert item.size == (160, 90) and item.format == "half" and item.channels == ["R", "G", "B", "A"]
    single = api.render(SHOWCASE, format="exr", time=6.0, width=160, height=90, probe_size=32, strategy="gs")
    assert single.status_code == 200, single.text
    assert np.array_equal(item.pixels, decode(single.content, ".exr").pixels)


def test_the_results_zip_holds_every_frame(api, frames_job):
    job_id, _, _ = frames_job
    answer = api.get(f"/v1/jobs/{job_id}/results.zip")
    assert answer.status_code == 200 and answer.headers["content-type"] == "application/zip"
    archive = zipfile.ZipFile(io.BytesIO(answer.content))
    assert sorted(archive.namelist()) == [f"frame_{k:04d}.exr" for k in range(6)]
    assert archive.read("frame_0003.exr") == api.get(f"/v1/jobs/{job_id}/items/3").content


def test_a_bakes_job_bakes_each_probe_at_each_time(api):
    job_id = start_job(api, {"scene": SHOWCASE, "kind": "bakes", "times": [0, 12], "probes": PROBES[:2], "size": 16,
                             "strategy": "gs"})
    state, seen = follow(api, job_id, finished)
    assert state["state"] == "done", state
    assert state["progress"] == {"done": 4, "failed": 0, "total": 4} and seen == sorted(seen)
    # index = time index · probes + probe index
    assert [(item["time"], item["probe"]) for item in state["items"]] == \
        [(0.0, PROBES[0]), (0.0, PROBES[1]), (12.0, PROBES[0]), (12.0, PROBES[1])]
    item = api.get(f"/v1/jobs/{job_id}/items/3")
    assert item.status_code == 200 and item.headers["content-type"] == "application/zip"
    folder = "BrushedMetalSphere/t12"
    assert zip_names(item.content) == sorted([f"{folder}/{face}.exr" for face in FACE_NAMES] + [f"{folder}/manifest.json"])
    archive = zipfile.ZipFile(io.BytesIO(item.content))
    manifest = json.loads(archive.read(f"{folder}/manifest.json"))
    assert manifest["probe"] == PROBES[1] and manifest["time_code"] == 12.0 and manifest["face_size"] == 16
    face = decode(archive.read(f"{folder}/pz.exr"), ".exr")
    assert face.size == (16, 16) and np.isfinite(face.pixels).all() and face.pixels[..., :3].max() > 0
    results = zip_names(api.get(f"/v1/jobs/{job_id}/results.zip").content)
    assert len(results) == 4 * 7
    assert {name.rsplit("/", 1)[0] for name in results} == {"MirrorSphere/t0", "BrushedMetalSphere/t0",
                                                           "MirrorSphere/t12", "BrushedMetalSphere/t12"}


def test_a_bakes_job_without_probes_bakes_them_all(api):
    job_id = start_job(api, {"scene": SHOWCASE, "kind": "bakes", "times": [0], "size": 8, "strategy": "gs"})
    state, _ = follow(api, job_id, finished)
    assert state["state"] == "done" and [item["probe"] for item in state["items"]] == PROBES


def test_cancel_stops_new_items_and_keeps_finished_ones(api):
    job_id = start_job(api, {**SMALL_FRAMES, "start": 0, "end": 39})
    follow(api, job_id, lambda state: state["progress"]["done"] >= 2)
    answer = api.delete(f"/v1/jobs/{job_id}")
    assert answer.status_code == 200 and answer.json()["cancel_requested"] is True
    state, seen = follow(api, job_id, finished, timeout=60)
    assert state["state"] == "cancelled" and seen == sorted(seen)
    done = state["progress"]["done"]
    assert 2 <= done < 40, "the cancel stopped the job before its end"
    time.sleep(1.0)
    later = api.get(f"/v1/jobs/{job_id}").json()
    assert later["progress"]["done"] == done and later["state"] == "cancelled", "no item started after the cancel"
    finished_items = [item["index"] for item in later["items"]]
    assert finished_items == list(range(done)), "one worker renders its chunk in order"
    assert api.get(f"/v1/jobs/{job_id}/items/{done - 1}").status_code == 200
    missing = api.get(f"/v1/jobs/{job_id}/items/{done}")
    assert missing.status_code == 404 and "not finished" in missing.json()["detail"]
    assert zip_names(api.get(f"/v1/jobs/{job_id}/results.zip").content) == [f"frame_{k:04d}.exr" for k in range(done)]


def test_idempotency_key_returns_the_same_job(api):
    body = {**SMALL_FRAMES, "width": 16, "height": 16, "times": [0]}
    first = api.post("/v1/jobs", json=body, headers={"Idempotency-Key": "jobs-test-key-1"})
    again = api.post("/v1/jobs", json=body, headers={"Idempotency-Key": "jobs-test-key-1"})
    assert first.status_code == again.status_code == 202
    assert again.json()["id"] == first.json()["id"]
    assert first.json()["created"] is True and again.json()["created"] is False
    other = api.post("/v1/jobs", json={**body, "times": [1]}, headers={"Idempotency-Key": "jobs-test-key-1"})
    assert other.status_code == 409 and other.json()["error"] == "idempotency_conflict"
    fresh = api.post("/v1/jobs", json=body, headers={"Idempotency-Key": "jobs-test-key-2"})
    assert fresh.status_code == 202 and fresh.json()["id"] != first.json()["id"]
    for answer in (first, fresh):
        assert follow(api, answer.json()["id"], finished)[0]["state"] == "done"


@pytest.mark.parametrize("body, status, code, words", [
    ({"scene": "no_such_scene", "kind": "frames", "start": 0, "end": 1}, 404, "not_found", "no_such_scene"),
    ({"scene": SHOWCASE, "kind": "frames", "start": 0, "end": 4, "step": 0}, 400, "bad_option", "step must be positive"),
    ({"scene": SHOWCASE, "kind": "frames", "start": 4, "end": 0}, 400, "bad_option", "empty"),
    ({"scene": SHOWCASE, "kind": "frames", "start": 0, "end": 100000}, 413, "too_large", "100001"),
    ({"scene": SHOWCASE, "kind": "frames", "start": -1e308, "end": 1e308, "step": 1e-300}, 413, "too_large", "too many"),
    ({"scene": SHOWCASE, "kind": "frames"}, 400, "bad_option", "start and end"),
    ({"scene": SHOWCASE, "kind": "frames", "times": [0], "start": 0}, 400, "bad_option", "either times"),
    ({"scene": SHOWCASE, "kind": "frames", "time": 3, "start": 0, "end": 1}, 400, "bad_option", "not time"),
    ({"scene": SHOWCASE, "kind": "frames", "times": []}, 400, "bad_request", "times"),
    ({"scene": SHOWCASE, "kind": "movie", "times": [0]}, 400, "bad_request", "kind"),
    ({"scene": SHOWCASE, "kind": "frames", "times": [0], "width": 0}, 400, "bad_request", "width"),
    ({"scene": SHOWCASE, "kind": "frames", "times": [0], "width": 100000}, 413, "too_large", "100000"),
    ({"scene": SHOWCASE, "kind": "frames", "times": [0], "reflections": "mirror"}, 400, "bad_request", "reflections"),
    ({"scene": SHOWCASE, "kind": "frames", "times": [0], "camera": "/World/NoCamera"}, 404, "not_found", "/World/NoCamera"),
    ({"scene": SHOWCASE, "kind": "frames", "times": [0], "size": 16}, 400, "bad_option", "size does not apply"),
    ({"scene": SHOWCASE, "kind": "bakes", "times": [0], "width": 64}, 400, "bad_option", "width does not apply"),
    ({"scene": SHOWCASE, "kind": "bakes", "times": [0], "probes": ["/World/NoProbe"]}, 404, "not_found", "/World/NoProbe"),
    ({"scene": SHOWCASE, "kind": "bakes", "times": [0], "probes": [PROBES[0], PROBES[0]]}, 400, "bad_option", "twice"),
    ({"scene": SHOWCASE, "kind": "bakes", "times": [0], "layout": "cube", "format": "png"}, 400, "bad_option", "EXR only"),
    ({"scene": SHOWCASE, "kind": "frames", "times": [0], "colour": 1}, 400, "bad_request", "unknown field"),
])
def test_bad_job_requests_get_4xx_in_the_error_shape(api, body, status, code, words):
    answer = api.post("/v1/jobs", json=body)
    assert answer.status_code == status, answer.text
    error = answer.json()
    assert set(error) == {"error", "detail"} and error["error"] == code
    assert words.lower() in error["detail"].lower(), error["detail"]


def test_unknown_jobs_and_items_are_404(api, frames_job):
    job_id, _, _ = frames_job
    assert api.get("/v1/jobs/" + "0" * 32).status_code == 404
    assert api.get("/v1/jobs/not-a-job-id").status_code in (400, 404)
    answer = api.get(f"/v1/jobs/{job_id}/items/6")
    assert answer.status_code == 404 and answer.json()["error"] == "not_found"


@pytest.mark.server_control
def test_a_restarted_server_resumes_the_job_without_rendering_finished_items_again(tmp_path):
    settings = {"workers": 1, "jobs_chunk_items": 8}
    server = LocalServer(settings, tmp_path / "server").start()
    try:
        with httpx.Client(base_url=server.url, timeout=60) as client:
            job_id = start_job(client, {**SMALL_FRAMES, "start": 0, "end": 23})
            _, seen_before = follow(client, job_id, lambda state: state["progress"]["done"] >= 3)
    finally:
        server.stop()
    assert "resumes at the next start" in server.log_tail(), server.log_tail()
    records = tmp_path / "server" / "data" / "jobs" / job_id / ".items"
    before = {path.name: path.read_text() for path in records.glob("*.json")}
    job_file = json.loads((records.parent / "job.json").read_text())
    assert job_file["state"] == "running", "a job stopped by a restart stays running on disk"
    assert 3 <= len(before) < 24, f"{len(before)} items finished before the restart"

    server = LocalServer(settings, tmp_path / "server").start()
    try:
        with httpx.Client(base_url=server.url, timeout=60) as client:
            state, seen_after = follow(client, job_id, finished)
            assert state["state"] == "done", state
            assert state["progress"] == {"done": 24, "failed": 0, "total": 24}
            assert seen_after[0] >= len(before) and seen_after == sorted(seen_after), "progress never goes backwards"
            assert zip_names(client.get(f"/v1/jobs/{job_id}/results.zip").content) == [f"frame_{k:04d}.exr" for k in range(24)]
    finally:
        server.stop()
    after = {path.name: path.read_text() for path in records.glob("*.json")}
    assert len(after) == 24
    for name, text in before.items():
        assert after[name] == text, f"{name} was rendered again after the restart"
    workers = {json.loads(text)["worker"] for text in after.values()}
    assert len(workers) == 2, "the rest was rendered by the new server's worker"


@pytest.mark.server_control
def test_a_job_whose_scene_is_gone_after_a_restart_fails_with_the_reason(tmp_path):
    scene = (SCENES_DIR / "mirror_room.usda").read_bytes()
    server = LocalServer({"workers": 1}, tmp_path / "server").start()
    try:
        with httpx.Client(base_url=server.url, timeout=60) as client:
            upload = client.post("/v1/scenes", files={"file": ("room.usda", scene)})
            assert upload.status_code in (200, 201), upload.text
            scene_id = upload.json()["id"]
            job_id = start_job(client, {"scene": scene_id, "kind": "frames", "times": list(range(200)), "width": 64,
                                        "height": 36, "probe_size": 16})
            follow(client, job_id, lambda state: state["progress"]["done"] >= 1)
    finally:
        server.stop()
    shutil.rmtree(tmp_path / "server" / "data" / "uploads" / scene_id)  # gone while the server is down
    server = LocalServer({"workers": 1}, tmp_path / "server").start()
    try:
        state = httpx.get(f"{server.url}/v1/jobs/{job_id}", timeout=10).json()
    finally:
        server.stop()
    assert state["state"] == "failed"
    assert "cannot resume" in state["error"] and scene_id in state["error"]
    assert 1 <= state["progress"]["done"] < 200
