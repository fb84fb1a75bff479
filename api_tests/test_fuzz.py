"""API fuzzing: schemathesis against the live server's OpenAPI document, every operation, every
phase (examples, coverage, fuzzing, stateful), checking for server errors, status codes, content
types, response schemas and headers, and that invalid data is refused. The server under test has
small image and probe limits and a short deadline, so that generated renders stay cheap. The cases
it found stay below as plain requests."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import httpx
import pytest

from .support import REPO_ROOT

pytestmark = pytest.mark.server_control

MAX_SIDE, MAX_PROBE_SIZE = 64, 16
# Batch jobs are bounded too, so that a fuzzed job cannot hold the one worker past other requests' deadline.
SETTINGS = {"max_width": MAX_SIDE, "max_height": MAX_SIDE, "max_probe_size": MAX_PROBE_SIZE, "deadline_s": 10,
            "max_upload_bytes": 256 * 1024, "queue_size": 8, "jobs_max_items": 4, "jobs_chunk_items": 2}
# Per operation and phase; `make fuzz` raises it. 30 gives about 1000 cases over the 17 operations.
MAX_EXAMPLES = int(os.environ.get("FUZZ_MAX_EXAMPLES", "30"))
MIN_CASES = 500
RUN_TIMEOUT_S = float(os.environ.get("FUZZ_TIMEOUT_S", "300"))
# Not checked: positive_data_acceptance (the server's limits answer 413 to schema-valid sizes, unknown
# scenes 404) and the method checks (DELETE /v1/bakes/{bake_id} also matches .../{id}.zip, so a
# DELETE there answers 400 for the malformed id rather than 405).
CHECKS = ("not_a_server_error", "status_code_conformance", "content_type_conformance", "response_schema_conformance",
          "response_headers_conformance", "negative_data_rejection")


@pytest.fixture(scope="module")
def server(start_server):
    return start_server(**SETTINGS)


def test_schemathesis_finds_nothing_in_any_operation(server, tmp_path):
    report_dir = tmp_path / "report"
    command = [sys.executable, "-m", "schemathesis.cli", "run", f"{server.url}/openapi.json",
               "--checks", ",".join(CHECKS), "--max-examples", str(MAX_EXAMPLES), "--workers", "1",
               "--request-timeout", "30", "--seed", os.environ.get("FUZZ_SEED", "1"), "--no-color",
               "--report", "json", "--report-dir", str(report_dir)]
    env = dict(os.environ, SCHEMATHESIS_HOOKS="api_tests.fuzz_hooks", PYTHONPATH=str(REPO_ROOT),
               FUZZ_MAX_SIDE=str(MAX_SIDE), FUZZ_MAX_PROBE_SIZE=str(MAX_PROBE_SIZE))
    # run in tmp_path: schemathesis keeps a cache folder in its working directory
    run = subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=RUN_TIMEOUT_S)
    [report_path] = report_dir.glob("*.json")
    report = json.loads(report_path.read_text())
    summary = run.stdout[-6000:]
    print(f"schemathesis: {report['test_cases']['generated']} cases over {report['operations']['tested']} operations, "
          f"{report['test_cases']['unique_failures']} failures, {report['running_time']:.0f} s")
    assert run.returncode == 0 and report["exit_code"] == 0, summary
    assert report["failures"] == [] and report["errors"] == [], summary
    assert report["operations"]["tested"] == report["operations"]["total"] >= 17, report["operations"]
    assert report["test_cases"]["generated"] >= MIN_CASES, report["test_cases"]
    rendered = report["valid_rates"]["POST /v1/render"]
    assert sum(phase["accepted"] for phase in rendered.values()) > 0, f"no generated render was accepted: {rendered}"
    assert httpx.get(server.url + "/readyz", timeout=10).status_code == 200


# ---- what the fuzzer found, kept as plain requests -----------------------------------------------


@pytest.mark.parametrize("method, path, allowed", [
    ("PUT", "/v1/bakes", {"GET", "POST"}),
    ("OPTIONS", "/v1/scenes", {"GET", "POST"}),
    ("PATCH", "/v1/scenes/mirror_room", {"GET", "DELETE"}),
    ("PUT", "/v1/bakes/0123456789abcdef0123456789abcdef", {"DELETE"}),
])
def test_method_not_allowed_lists_every_method_of_the_path(server, method, path, allowed):
    answer = httpx.request(method, server.url + path, timeout=10)
    assert answer.status_code == 405 and answer.json()["error"] == "method_not_allowed", answer.text
    assert {name.strip() for name in answer.headers["allow"].split(",")} == allowed


@pytest.mark.parametrize("exposure", [5.7216491861505655e208, -1e300, 65])
def test_an_absurd_exposure_is_a_bad_option(server, exposure):
    answer = httpx.get(f"{server.url}/v1/scenes/reflections_showcase/frame.png", timeout=60,
                       params={"width": 12, "height": 12, "probe_size": 14, "exposure": exposure, "debug": "coverage"})
    assert answer.status_code == 400 and answer.json()["error"] == "bad_option", answer.text
    assert "exposure" in answer.json()["detail"]


def test_the_bake_manifest_file_is_served_and_documented_as_json(server):
    bake = httpx.post(server.url + "/v1/bakes", json={"scene": "mirror_room", "probe": "/World/RoomProbe", "size": 8},
                      timeout=60)
    assert bake.status_code == 201, bake.text
    answer = httpx.get(server.url + bake.json()["urls"]["files"]["manifest.json"], timeout=10)
    assert answer.status_code == 200 and answer.headers["content-type"] == "application/json"
    assert answer.json()["id"] == bake.json()["id"]
    documented = httpx.get(server.url + "/openapi.json").json()["paths"]["/v1/bakes/{bake_id}/files/{name}"]["get"]
    assert "application/json" in documented["responses"]["200"]["content"]
