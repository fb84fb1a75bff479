"""Tests that control a server process of their own: worker crashes, SIGTERM drain, API key, a full
queue, deadlines, limits, retention, and no GL in the server process (a full disk and client
disconnects are in test_faults.py)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest

from .support import REPO_ROOT, SCENES_DIR, decode, wait_until
from .test_load import CLIENTS, FRAME, REQUESTS_PER_CLIENT, hammer

pytestmark = pytest.mark.server_control

SMALL = {"scene": "mirror_room", "width": 64, "height": 36, "probe_size": 16}


def render(server, **overrides) -> httpx.Response:
    return httpx.post(server.url + "/v1/render", json={**SMALL, **overrides}, timeout=180)


def worker_state(server) -> dict:
    return httpx.get(server.url + "/readyz", timeout=10).json()["workers"][0]


def queue_depth(server) -> int:
    return httpx.get(server.url + "/v1/stats", timeout=10).json()["queue"]["depth"]


class Frozen:
    """SIGSTOP a worker so jobs pile up deterministically; SIGCONT on exit."""

    def __init__(self, pid: int):
        self.pid = pid

    def __enter__(self):
        os.kill(self.pid, signal.SIGSTOP)
        return self

    def __exit__(self, *exc):
        try:
            os.kill(self.pid, signal.SIGCONT)
        except ProcessLookupError:
            pass


def in_background(function, *args, **kwargs):
    """Start function in a thread; returns a callable that joins and gives its result."""
    result = {}
    thread = threading.Thread(target=lambda: result.setdefault("value", function(*args, **kwargs)), daemon=True)
    thread.start()

    def join(timeout: float = 120):
        thread.join(timeout)
        assert not thread.is_alive(), "the request did not finish"
        return result["value"]

    return join


@pytest.fixture(scope="module")
def crash_server(start_server):
    return start_server()


def test_a_worker_killed_mid_render_costs_only_its_request(crash_server):
    server = crash_server
    assert render(server).status_code == 200
    pid = worker_state(server)["pid"]
    with Frozen(pid):
        pending = in_background(render, server)
        wait_until(lambda: worker_state(server)["state"] == "busy", 10, what="the worker to take the job")
        os.kill(pid, signal.SIGKILL)
    killed_at = time.monotonic()
    answer = pending()
    assert answer.status_code == 503 and answer.json()["error"] == "worker_died", answer.text
    assert "SIGKILL" in answer.json()["detail"]
    after = render(server)
    assert after.status_code == 200 and decode(after.content, ".png").size == (64, 36)
    assert time.monotonic() - killed_at < 10
    state = worker_state(server)
    assert state["pid"] != pid and state["deaths"] == 1 and state["state"] == "ready"


def test_a_worker_killed_while_idle_costs_no_request(crash_server):
    server = crash_server
    pid = worker_state(server)["pid"]
    deaths = worker_state(server)["deaths"]
    os.kill(pid, signal.SIGKILL)
    wait_until(lambda: worker_state(server)["deaths"] == deaths + 1, 10, what="the death to be noticed")
    answer = render(server)  # waits for the replacement instead of failing
    assert answer.status_code == 200, answer.text
    assert worker_state(server)["pid"] != pid


def test_no_gl_library_is_loaded_in_the_server_process(crash_server):
    maps = Path(f"/proc/{crash_server.process.pid}/maps").read_text()
    worker_maps = Path(f"/proc/{worker_state(crash_server)['pid']}/maps").read_text()
    assert "libEGL" in worker_maps  # the check can see a GL library where there is one
    assert "libEGL" not in maps and "libGLX" not in maps and "libGL.so" not in maps


def test_sigterm_drains_in_flight_work_then_exits(start_server):
    server = start_server(queue_size=4)
    assert render(server).status_code == 200
    pid = worker_state(server)["pid"]
    with Frozen(pid):
        pending = [in_background(render, server, time=k) for k in range(3)]
        wait_until(lambda: queue_depth(server) == 2, 10, what="two queued jobs")
        server.process.send_signal(signal.SIGTERM)
        wait_until(lambda: httpx.get(server.url + "/readyz", timeout=5).json()["draining"], 10, what="draining")
        refused = render(server)
        assert refused.status_code == 503 and refused.json()["error"] == "unavailable"
        assert refused.headers["retry-after"]
        assert httpx.get(server.url + "/healthz", timeout=5).status_code == 200
    for join in pending:
        answer = join()
        assert answer.status_code == 200 and decode(answer.content, ".png").size == (64, 36)
    assert server.process.wait(timeout=60) in (0, -signal.SIGTERM)


def test_api_key_guards_v1_and_is_never_logged(start_server):
    key = "k3y-" + os.urandom(8).hex()
    origin = "https://viewer.example"
    server = start_server(api_key=key, cors_origins=origin)
    preflight = httpx.options(server.url + "/v1/render", headers={
        "Origin": origin, "Access-Control-Request-Method": "POST",
        "Access-Control-Request-Headers": "authorization,content-type"})
    assert preflight.status_code == 200 and preflight.headers["access-control-allow-origin"] == origin
    assert httpx.options(server.url + "/v1/render", headers={"Origin": "https://other.example",
                                                             "Access-Control-Request-Method": "POST"}).status_code == 400
    missing = render(server)
    assert missing.status_code == 401 and missing.json()["error"] == "unauthorized"
    assert missing.headers["www-authenticate"] == "Bearer"
    wrong = httpx.post(server.url + "/v1/render", json=SMALL, headers={"Authorization": f"Bearer {key}x"})
    assert wrong.status_code == 401 and wrong.json()["detail"] == "wrong API key"
    assert httpx.get(server.url + "/v1/scenes", headers={"Authorization": key}).status_code == 401
    good = httpx.post(server.url + "/v1/render", json=SMALL, headers={"Authorization": f"Bearer {key}"}, timeout=120)
    assert good.status_code == 200
    for open_path in ("/healthz", "/readyz", "/metrics", "/docs", "/redoc", "/docs/static/swagger-ui-bundle.js",
                      "/docs/static/redoc.standalone.js", "/openapi.json"):
        assert httpx.get(server.url + open_path).status_code == 200, open_path
    schema = httpx.get(server.url + "/openapi.json").json()
    assert schema["paths"]["/v1/render"]["post"]["security"] == [{"bearer": []}]
    log = server.log_path.read_text()
    assert key not in log
    requests = [json.loads(line) for line in log.splitlines() if line.startswith("{") and '"request"' in line]
    rendered = [entry for entry in requests if entry.get("method") == "POST" and entry.get("path") == "/v1/render"
                and entry.get("status") == 200]
    assert rendered and {"method", "path", "status", "duration_ms", "request_id"} <= set(rendered[0])
    assert rendered[0]["duration_ms"] > 0


def test_bad_settings_stop_the_server_at_start_with_one_line(tmp_path):
    (tmp_path / "blank_token").write_text("\n")
    for variable, value, mentions in (("PROBE_WORKERS", "0", "PROBE_WORKERS"), ("PROBE_QUEUE_SIZ", "3", "PROBE_QUEUE_SIZ"),
                                      ("PROBE_SCENES_DIR", str(tmp_path / "none"), "PROBE_SCENES_DIR"),
                                      ("PROBE_JOBS_RAY_TOKEN_FILE", str(tmp_path / "none"),
                                       "PROBE_JOBS_RAY_TOKEN_FILE: Value error, cannot read the Ray token file"),
                                      ("PROBE_JOBS_RAY_TOKEN_FILE", str(tmp_path / "blank_token"),
                                       "PROBE_JOBS_RAY_TOKEN_FILE: Value error, the Ray token file")):
        started = subprocess.run([sys.executable, "-m", "service", "--port", "1"], cwd=REPO_ROOT, capture_output=True,
                                 text=True, timeout=60, env=dict(os.environ, **{variable: value}))
        assert started.returncode == 2, started.stderr
        lines = started.stderr.strip().splitlines()
        assert len(lines) == 1 and mentions in lines[0] and "Traceback" not in started.stderr


def test_full_queue_answers_429_with_retry_after(start_server):
    server = start_server(queue_size=1)
    assert render(server).status_code == 200
    with Frozen(worker_state(server)["pid"]):
        running = in_background(render, server)
        wait_until(lambda: worker_state(server)["state"] == "busy", 10, what="a busy worker")
        queued = in_background(render, server)
        wait_until(lambda: queue_depth(server) == 1, 10, what="a queued job")
        refused = render(server)
        assert refused.status_code == 429 and refused.json()["error"] == "queue_full"
        assert int(refused.headers["retry-after"]) >= 1
    assert running().status_code == 200 and queued().status_code == 200

    answers = hammer(server.url)
    statuses = [answer.status_code for answer in answers]
    assert set(statuses) <= {200, 429} and statuses.count(429) > 0 and statuses.count(200) > 0, statuses
    for answer in answers:
        if answer.status_code == 429:
            assert int(answer.headers["retry-after"]) >= 1
        else:
            assert decode(answer.content, ".png").size == (FRAME["width"], FRAME["height"])
    assert len(answers) == CLIENTS * REQUESTS_PER_CLIENT


def test_deadline_answers_504_and_the_worker_is_replaced(start_server):
    server = start_server(deadline_s=0.01)
    deaths = worker_state(server)["deaths"]
    answer = httpx.post(server.url + "/v1/render", timeout=60,
                        json={"scene": "stress", "width": 1280, "height": 720, "probe_size": 256})
    assert answer.status_code == 504 and answer.json()["error"] == "deadline_exceeded", answer.text
    wait_until(lambda: worker_state(server)["deaths"] == deaths + 1 and worker_state(server)["state"] == "ready", 60,
               what="the replacement worker")
    assert httpx.get(server.url + "/healthz").status_code == 200


def test_configured_limits_answer_413(start_server):
    server = start_server(max_upload_bytes=65536, max_body_bytes=4096, max_width=64, max_height=64)
    wide = render(server, width=65)
    assert wide.status_code == 413 and "64×64" in wide.json()["detail"]
    big_json = httpx.post(server.url + "/v1/render", json={**SMALL, "camera": "x" * 8000})
    assert big_json.status_code == 413 and big_json.json()["error"] == "too_large"
    big_upload = httpx.post(server.url + "/v1/scenes",
                            files={"file": ("big.usda", b"#usda 1.0\n" + b"#" * 200_000, "application/octet-stream")})
    assert big_upload.status_code == 413 and big_upload.json()["error"] == "too_large"

    def chunks():  # no Content-Length: the limit is enforced while the body streams in
        for _ in range(50):
            yield b"#" * 4096

    streamed = httpx.post(server.url + "/v1/render", content=chunks(), headers={"Content-Type": "application/json"})
    assert streamed.status_code == 413
    under_limit = (SCENES_DIR / "cubemap_markers.usda").read_bytes()
    assert len(under_limit) < 65536
    accepted = httpx.post(server.url + "/v1/scenes", files={"file": ("m.usda", under_limit)}, timeout=120)
    assert accepted.status_code in (200, 201), accepted.text
    assert httpx.get(server.url + "/healthz").status_code == 200


def test_retention_keeps_the_newest_bakes_and_drops_old_ones(start_server):
    server = start_server(workers=2, bake_retention_count=2, bake_retention_age_s=3)
    workers = httpx.get(server.url + "/readyz").json()["workers"]
    assert len(workers) == 2 and len({worker["pid"] for worker in workers}) == 2
    bake = {"scene": "cubemap_markers", "position": [0, 1, 0], "size": 8}
    made = []
    for _ in range(3):
        answer = httpx.post(server.url + "/v1/bakes", json=bake, timeout=120)
        assert answer.status_code == 201, answer.text
        made.append(answer.json()["id"])
        time.sleep(0.05)  # distinct creation times
    listed = [entry["id"] for entry in httpx.get(server.url + "/v1/bakes").json()["bakes"]]
    assert listed == [made[2], made[1]]
    assert httpx.get(f"{server.url}/v1/bakes/{made[0]}/manifest.json").status_code == 404
    wait_until(lambda: httpx.get(server.url + "/v1/bakes").json()["bakes"] == [], 10, interval=0.25,
               what="age-based retention")
