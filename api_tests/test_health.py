"""Liveness, readiness, stats, metrics, OpenAPI and the headers every answer carries."""

from __future__ import annotations

import re


def test_healthz(api):
    answer = api.get("/healthz")
    assert answer.status_code == 200
    assert answer.json() == {"status": "ok"}


def test_readyz_reports_gl_renderer_of_every_worker(api):
    answer = api.get("/readyz")
    assert answer.status_code == 200
    body = answer.json()
    assert body["ready"] is True and body["draining"] is False
    assert body["gl_renderer"]
    assert body["workers"] and all(worker["state"] in ("ready", "busy") for worker in body["workers"])
    assert all(worker["gl_renderer"] == body["gl_renderer"] for worker in body["workers"])


def test_request_id_is_echoed_or_generated(api):
    echoed = api.get("/healthz", headers={"X-Request-ID": "client-id-42"})
    assert echoed.headers["x-request-id"] == "client-id-42"
    generated = api.get("/healthz", headers={"X-Request-ID": "has spaces; and=signs"})
    assert len(generated.headers["x-request-id"]) == 32 and " " not in generated.headers["x-request-id"]
    assert echoed.headers["x-content-type-options"] == "nosniff"


def test_stats_have_percentiles_per_phase_after_a_render(api):
    assert api.render("mirror_room", width=48, height=27, probe_size=16, strategy="multipass").status_code == 200
    stats = api.get("/v1/stats").json()
    assert stats["unit"] == "ms" and stats["gl"]["renderer"]
    for phase in ("queue_wait", "load", "animate", "prepare", "shade", "readback", "encode",
                  "capture.shadow_maps", "capture.probe_faces", "shade.opaque", "shade.resolve"):
        summary = stats["phases"][phase]
        assert summary["count"] >= 1
        assert 0 <= summary["p50"] <= summary["p95"] <= summary["p99"]
    multipass = stats["phases"]["capture"]["multipass"]
    assert multipass["count"] >= 1 and multipass["mean"] > 0


def test_metrics_in_prometheus_text_format(api):
    api.get("/healthz")
    text = api.get("/metrics")
    assert text.status_code == 200 and text.headers["content-type"].startswith("text/plain")
    body = text.text
    assert 'probe_http_requests_total{method="GET",route="/healthz",status="200"}' in body
    assert re.search(r"^probe_queue_depth \d", body, re.M)
    assert float(re.search(r"^probe_workers_alive (\S+)", body, re.M).group(1)) >= 1
    assert "probe_phase_seconds_bucket" in body


def test_openapi_documents_every_route_with_the_error_shape(api):
    schema = api.get("/openapi.json").json()
    expected = {"/v1/render", "/v1/scenes/{scene}/frame.{image_format}", "/v1/bakes", "/v1/bakes/{bake_id}",
                "/v1/bakes/{bake_id}/faces/{face}.exr", "/v1/bakes/{bake_id}/files/{name}",
                "/v1/bakes/{bake_id}/manifest.json", "/v1/bakes/{bake_id}.zip", "/v1/scenes", "/v1/scenes/{scene}",
                "/v1/stats", "/healthz", "/readyz", "/metrics"}
    assert expected <= set(schema["paths"])
    render = schema["paths"]["/v1/render"]["post"]
    assert render["responses"]["404"]["content"]["application/json"]["schema"]["$ref"].endswith("/ErrorBody")
    assert "examples" in schema["components"]["schemas"]["RenderRequest"]


def test_unrouted_paths_answer_404_json(api):
    for path in ("/v1/nothing", "/v1/bakes/all/of/them", "/v2/render"):
        answer = api.get(path)
        assert answer.status_code == 404
        assert answer.json()["error"] == "not_found"
