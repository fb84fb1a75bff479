"""Concurrent clients: every answer a valid image, no errors, when the queue holds them all."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import httpx

from .support import decode

CLIENTS = 8
REQUESTS_PER_CLIENT = 25
FRAME = {"scene": "mirror_room", "width": 160, "height": 90, "probe_size": 16, "format": "png"}


def hammer(base_url: str, headers: dict | None = None) -> list[httpx.Response]:
    """CLIENTS threads, each with its own connection, sending REQUESTS_PER_CLIENT renders in a row
    (each at another time code, so no answer can come from a cache)."""

    def client(index: int) -> list[httpx.Response]:
        with httpx.Client(base_url=base_url, timeout=180, headers=headers) as http:
            return [http.post("/v1/render", json={**FRAME, "time": index * 100 + k}) for k in range(REQUESTS_PER_CLIENT)]

    with ThreadPoolExecutor(CLIENTS) as pool:
        return [answer for answers in pool.map(client, range(CLIENTS)) for answer in answers]


def test_eight_clients_all_get_valid_images(api):
    answers = hammer(str(api.base_url))
    statuses = [answer.status_code for answer in answers]
    assert statuses == [200] * CLIENTS * REQUESTS_PER_CLIENT, {s: statuses.count(s) for s in set(statuses)}
    for answer in answers:
        assert decode(answer.content, ".png").size == (160, 90)
