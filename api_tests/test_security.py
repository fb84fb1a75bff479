"""Security: names in paths and bodies cannot leave the data and scenes folders (`..`, `%2e%2e`,
absolute paths, symlinks planted in the data folder), the API key is compared in constant time and
never logged, bodies and uploads are cut off at their limit while they stream in (the server's
memory does not grow with them), every answer carries `X-Content-Type-Options: nosniff`, and CORS
is off unless origins are configured."""

from __future__ import annotations

import asyncio
import json
import os
import socket
import time
from pathlib import Path
from urllib.parse import quote, unquote

import httpx
import pytest

from .support import SCENES_DIR

pytestmark = pytest.mark.server_control

SECRET = "the secret text outside every served folder\n"
MiB = 1024 * 1024


@pytest.fixture(scope="module")
def server(start_server):
    return start_server(max_upload_bytes=1 * MiB, max_body_bytes=64 * 1024, max_probe_size=16, max_width=64,
                        max_height=64)


@pytest.fixture(scope="module")
def bake(server) -> dict:
    answer = httpx.post(server.url + "/v1/bakes", json={"scene": "cubemap_markers", "position": [0, 1, 0], "size": 8},
                        timeout=120)
    assert answer.status_code == 201, answer.text
    return answer.json()


@pytest.fixture
def outside(tmp_path) -> Path:
    """A folder outside the data folder holding what a planted link would expose."""
    folder = tmp_path / "outside"
    folder.mkdir()
    (folder / "secret.exr").write_text(SECRET)
    (folder / "px.exr").write_text(SECRET)
    (folder / "manifest.json").write_text(json.dumps({"files": ["secret.exr", "px.exr", "manifest.json"]}))
    (folder / "scene.usda").write_text('#usda 1.0\ndef Sphere "Outside"\n{\n}\n')
    (folder / "info.json").write_text(json.dumps({"file": "scene.usda", "info": {"triangles": 1}}))
    return folder


def refused(answer: httpx.Response) -> None:
    """400 or 404 (405 where the client folded `..` away, 307 to the same path without its trailing
    slash), in the error shape, nothing leaked."""
    assert answer.status_code in (307, 400, 404, 405), f"{answer.request.url}: {answer.status_code} {answer.text[:200]}"
    assert SECRET.strip() not in answer.text and "root:" not in answer.text
    if answer.status_code == 307:
        assert httpx.URL(answer.headers["location"]).host in ("", "127.0.0.1")
        return
    assert answer.json()["error"] in ("bad_request", "not_found", "method_not_allowed")


def raw_get(server, target: str) -> tuple[int, bytes]:
    """GET with the request target sent byte for byte (HTTP clients fold `..` segments away)."""
    with socket.create_connection(("127.0.0.1", server.port), timeout=30) as connection:
        connection.sendall(f"GET {target} HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n".encode())
        answer = b""
        while chunk := connection.recv(65536):
            answer += chunk
    head, _, body = answer.partition(b"\r\n\r\n")
    return int(head.split()[1]), body


TRAVERSALS = ["..", "%2e%2e", "%2E%2E", "..%2f..%2f..%2fetc%2fpasswd", "%2e%2e%2f%2e%2e%2fetc%2fpasswd",
              "%2fetc%2fpasswd", "....%2f%2f", "%252e%252e%252fetc", "..%5c..%5cetc", "%00", "u-..%2f..%2fetc"]


@pytest.mark.parametrize("name", TRAVERSALS)
def test_traversing_bake_ids_faces_and_file_names_are_refused(server, bake, name):
    base = f"{server.url}/v1/bakes/{bake['id']}"
    for url in (f"{server.url}/v1/bakes/{name}/manifest.json", f"{server.url}/v1/bakes/{name}.zip",
                f"{server.url}/v1/bakes/{name}/faces/px.exr", f"{base}/faces/{name}.exr", f"{base}/files/{name}",
                f"{base}/files/{name}%2fmanifest.json", f"{base}/files/..%2f{bake['id']}%2fmanifest.json"):
        refused(httpx.get(url, timeout=10))
    refused(httpx.delete(f"{server.url}/v1/bakes/{name}", timeout=10))


@pytest.mark.parametrize("target", [
    "/v1/bakes/{id}/files/../../uploads", "/v1/bakes/{id}/files/../{id}/manifest.json", "/v1/bakes/../../etc/passwd",
    "/v1/bakes/{id}/faces/../../../../etc/passwd.exr", "/v1/scenes/../../etc/passwd/frame.png",
    "/v1/bakes/{id}/files//etc/passwd", "/v1/scenes/..", "/../../../etc/passwd", "/static/../../service/settings.py",
])
def test_literal_dot_segments_are_refused(server, bake, target):
    status, body = raw_get(server, target.format(id=bake["id"]))
    assert status in (400, 404), (target, status, body[:200])
    assert b"root:" not in body and b"PROBE_" not in body and b"image/x-exr" not in body


@pytest.mark.parametrize("name", TRAVERSALS + ["../scenes/mirror_room", "/etc/passwd", "assets/stress_assets",
                                               "./mirror_room", "mirror_room.usda", "u-0123456789abcdef/../x"])
def test_traversing_scene_ids_are_refused(server, name):
    segment = quote(name, safe="%")  # one path segment: `/` as %2F, so the client folds nothing
    refused(httpx.get(f"{server.url}/v1/scenes/{segment}", timeout=10))
    refused(httpx.get(f"{server.url}/v1/scenes/{segment}/frame.png?width=8&height=8", timeout=10))
    refused(httpx.delete(f"{server.url}/v1/scenes/{segment}", timeout=10))
    for scene in (name, unquote(name)):
        refused(httpx.post(server.url + "/v1/render", json={"scene": scene, "width": 8, "height": 8}, timeout=10))
    refused(httpx.post(server.url + "/v1/bakes", json={"scene": name, "position": [0, 0, 0], "size": 8}, timeout=10))


def test_links_planted_in_the_data_folder_are_not_followed(server, bake, outside):
    bakes = server.folder / "data" / "bakes"
    planted_id = "f" * 32
    (bakes / planted_id).symlink_to(outside, target_is_directory=True)
    real = bakes / bake["id"]
    (real / "secret.exr").symlink_to(outside / "secret.exr")
    manifest = json.loads((real / "manifest.json").read_text())
    (real / "manifest.json").write_text(json.dumps({**manifest, "files": manifest["files"] + ["secret.exr"]}))
    uploads = server.folder / "data" / "uploads"
    planted_upload = "u-" + "e" * 16
    (uploads / planted_upload).symlink_to(outside, target_is_directory=True)
    try:
        for url in (f"/v1/bakes/{planted_id}/manifest.json", f"/v1/bakes/{planted_id}/files/secret.exr",
                    f"/v1/bakes/{planted_id}/faces/px.exr", f"/v1/bakes/{planted_id}.zip",
                    f"/v1/bakes/{bake['id']}/files/secret.exr", f"/v1/scenes/{planted_upload}",
                    f"/v1/scenes/{planted_upload}/frame.png?width=8&height=8"):
            refused(httpx.get(server.url + url, timeout=30))
        zipped = httpx.get(f"{server.url}/v1/bakes/{bake['id']}.zip", timeout=30)
        assert SECRET.strip().encode() not in zipped.content
        assert planted_id not in httpx.get(server.url + "/v1/bakes", timeout=10).text
        assert planted_upload not in httpx.get(server.url + "/v1/scenes", timeout=60).text
        refused(httpx.delete(f"{server.url}/v1/bakes/{planted_id}", timeout=10))
        assert (outside / "secret.exr").read_text() == SECRET  # nothing outside was touched
    finally:
        (bakes / planted_id).unlink()
        (real / "secret.exr").unlink()
        (real / "manifest.json").write_text(json.dumps(manifest))
        (uploads / planted_upload).unlink()


def test_a_stored_upload_record_naming_another_folder_is_refused(server, outside):
    upload = httpx.post(server.url + "/v1/scenes", files={"file": ("m.usda", (SCENES_DIR / "cubemap_markers.usda").read_bytes())},
                        timeout=120)
    assert upload.status_code in (200, 201), upload.text
    record_path = server.folder / "data" / "uploads" / upload.json()["id"] / "info.json"
    record = json.loads(record_path.read_text())
    try:
        record_path.write_text(json.dumps({**record, "file": str(outside / "scene.usda")}))
        refused(httpx.get(f"{server.url}/v1/scenes/{upload.json()['id']}/frame.png?width=8&height=8", timeout=30))
        record_path.write_text(json.dumps({**record, "file": "../../../" + str(outside / "scene.usda")}))
        refused(httpx.get(f"{server.url}/v1/scenes/{upload.json()['id']}/frame.png?width=8&height=8", timeout=30))
    finally:
        record_path.write_text(json.dumps(record))
    assert httpx.get(f"{server.url}/v1/scenes/{upload.json()['id']}/frame.png?width=8&height=8", timeout=60).status_code == 200


# ---- the API key ---------------------------------------------------------------------------------


def test_the_api_key_is_compared_in_constant_time(monkeypatch):
    """The gate hands the whole header and the whole expected value to hmac.compare_digest, whose
    time does not depend on where they differ; no early-exit comparison happens before it."""
    import hmac

    from service import middleware

    compared = []
    constant_time_compare = hmac.compare_digest

    def recording_compare(given, expected):
        compared.append((given, expected))
        return constant_time_compare(given, expected)

    monkeypatch.setattr(middleware.hmac, "compare_digest", recording_compare)

    class Pool:
        draining = False

    async def app(scope, receive, send):
        await send({"type": "http.response.start", "status": 200, "headers": []})
        await send({"type": "http.response.body", "body": b"ok"})

    gate = middleware.GateMiddleware(app, Pool(), api_key="s3cret-key")

    async def status_for(authorization: str | None) -> int:
        headers = [(b"authorization", authorization.encode())] if authorization is not None else []
        sent = []

        async def send(message):
            sent.append(message)

        await gate({"type": "http", "path": "/v1/stats", "method": "GET", "headers": headers}, None, send)
        return sent[0]["status"]

    for given, status in (("Bearer s3cret-key", 200), ("Bearer s3cret-kez", 401), ("Bearer x", 401), ("", 401), (None, 401)):
        assert asyncio.run(status_for(given)) == status
    assert [given for given, _ in compared] == [b"Bearer s3cret-key", b"Bearer s3cret-kez", b"Bearer x", b"", b""]
    assert {expected for _, expected in compared} == {b"Bearer s3cret-key"}


def test_neither_the_key_nor_a_wrong_guess_is_logged(start_server):
    key = "k3y-" + os.urandom(8).hex()
    guess = "g" + os.urandom(8).hex()
    server = start_server(api_key=key, log_level="debug")
    for headers in ({"Authorization": f"Bearer {key}"}, {"Authorization": f"Bearer {guess}"}, {"Authorization": guess}):
        httpx.get(server.url + "/v1/stats", headers=headers, timeout=10)
    assert httpx.get(server.url + "/v1/stats", headers={"Authorization": f"Bearer {key}"}, timeout=10).status_code == 200
    server.stop()
    log = server.log_path.read_text()
    assert "/v1/stats" in log
    assert key not in log and guess not in log


# ---- size limits while streaming -----------------------------------------------------------------


def peak_rss_bytes(pid: int) -> int:
    """VmHWM of /proc/<pid>/status: the process's peak resident memory."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024
    raise AssertionError("no VmHWM")


def stream(total: int, chunk: int = MiB):
    block = b"#" * chunk
    for _ in range(total // chunk):
        yield block


@pytest.mark.parametrize("path, framing", [("/v1/scenes", "multipart"), ("/v1/render", "json")])
@pytest.mark.parametrize("declared", [True, False], ids=["content-length", "chunked"])
def test_a_200_mb_body_is_cut_off_without_growing_the_server(server, path, framing, declared):
    total = 200 * MiB
    boundary = "fuzzboundary"
    head = (f'--{boundary}\r\nContent-Disposition: form-data; name="file"; filename="big.usda"\r\n'
            f"Content-Type: application/octet-stream\r\n\r\n#usda 1.0\n").encode() if framing == "multipart" else b'{"scene": "'

    def body():
        yield head
        yield from stream(total)

    headers = {"Content-Type": f"multipart/form-data; boundary={boundary}" if framing == "multipart" else "application/json"}
    if declared:
        headers["Content-Length"] = str(len(head) + total)
    before = peak_rss_bytes(server.process.pid)
    started = time.monotonic()
    try:
        answer = httpx.post(server.url + path, content=body(), headers=headers, timeout=60)
    except httpx.TransportError:  # the server answered 413 and closed while the client still sent
        answer = None
    elapsed = time.monotonic() - started
    if answer is not None:
        assert answer.status_code == 413 and answer.json()["error"] == "too_large", answer.text
    assert peak_rss_bytes(server.process.pid) - before < 32 * MiB
    assert elapsed < 30
    staging = list((server.folder / "data" / "uploads").glob(".staging-*"))
    assert staging == []
    assert httpx.get(server.url + "/healthz", timeout=10).status_code == 200


# ---- headers -------------------------------------------------------------------------------------


def test_every_answer_says_nosniff(server, bake):
    for method, path in (("GET", "/healthz"), ("GET", "/readyz"), ("GET", "/metrics"), ("GET", "/"), ("GET", "/openapi.json"),
                         ("GET", "/v1/stats"), ("GET", "/v1/scenes/mirror_room/frame.png?width=8&height=8&probe_size=4"),
                         ("GET", bake["urls"]["faces"]["px"]), ("GET", bake["urls"]["zip"]), ("GET", "/v1/nowhere"),
                         ("PUT", "/v1/render"), ("POST", "/v1/render"), ("GET", "/v1/scenes/none")):
        answer = httpx.request(method, server.url + path, timeout=60)
        assert answer.headers.get("x-content-type-options") == "nosniff", (method, path, answer.status_code)


def test_cors_is_off_without_configured_origins(server):
    origin = {"Origin": "https://elsewhere.example"}
    preflight = httpx.options(server.url + "/v1/render", headers={**origin, "Access-Control-Request-Method": "POST"})
    assert preflight.status_code == 405
    simple = httpx.get(server.url + "/v1/stats", headers=origin)
    assert simple.status_code == 200
    for answer in (preflight, simple):
        assert not [name for name in answer.headers if name.lower().startswith("access-control-")]
