"""Fixtures: `api` talks to API_URL when set, otherwise to a local `python -m service` started for the
session; `start_server` starts more local servers with their own settings (tests marked
`server_control`). Small images and probe sizes keep the whole run to a few minutes on two cores."""

from __future__ import annotations

import os

import httpx
import pytest

from .support import LocalServer

# The session server: one worker, a queue deep enough for the load test's 8 clients.
SESSION_SETTINGS = {"workers": 1, "queue_size": 16, "deadline_s": 120, "max_upload_bytes": 4 * 1024 * 1024}


class Api(httpx.Client):
    """An HTTP client on the server's base URL that also knows the server process when it is local."""

    def __init__(self, base_url: str, server: LocalServer | None = None, headers: dict | None = None):
        super().__init__(base_url=base_url, timeout=httpx.Timeout(180.0, connect=10.0), headers=headers)
        self.server = server

    def render(self, scene: str, **options) -> httpx.Response:
        return self.post("/v1/render", json={"scene": scene, **options})


@pytest.fixture(scope="session")
def api(tmp_path_factory):
    url = os.environ.get("API_URL")
    if url:
        with Api(url.rstrip("/")) as client:
            yield client
        return
    server = LocalServer(SESSION_SETTINGS, tmp_path_factory.mktemp("session-server")).start()
    try:
        with Api(server.url, server) as client:
            yield client
    finally:
        server.stop()


@pytest.fixture(scope="session")
def start_server(tmp_path_factory):
    """start_server(**settings) → a ready LocalServer, stopped at the end of the session."""
    servers: list[LocalServer] = []

    def start(**settings) -> LocalServer:
        server = LocalServer({"workers": 1, **settings}, tmp_path_factory.mktemp("server"))
        servers.append(server)
        return server.start()

    yield start
    for server in servers:
        server.stop()

