"""ASGI middleware, outermost first: request context (request id, access log, metrics, safety headers),
the gate (draining → 503, API key → 401), and the body limit (413 before the body is buffered)."""

from __future__ import annotations

import hmac
import json
import logging
import re
import time
import uuid

from starlette.exceptions import HTTPException

log = logging.getLogger("service.access")

OPEN_PATHS = ("/healthz", "/readyz", "/metrics")
CLIENT_REQUEST_ID = re.compile(r"^[A-Za-z0-9._:-]{1,128}$")
# After refusing an oversized body, read and discard this much more of it so the client sees the 413
# instead of a connection reset (nginx's "lingering close").
LINGER_BYTES = 16 * 1024 * 1024
LINGER_SECONDS = 10.0


def _header(scope, name: bytes) -> str | None:
    for key, value in scope.get("headers", ()):
        if key == name:
            return value.decode("latin-1")
    return None


async def send_error(send, status: int, code: str, detail: str, headers: dict | None = None) -> None:
    body = json.dumps({"error": code, "detail": detail}).encode()
    raw_headers = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]
    raw_headers += [(k.lower().encode(), str(v).encode()) for k, v in (headers or {}).items()]
    await send({"type": "http.response.start", "status": status, "headers": raw_headers})
    await send({"type": "http.response.body", "body": body})


class RequestContextMiddleware:
    def __init__(self, app, stats):
        self.app = app
        self.stats = stats

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        client_id = _header(scope, b"x-request-id")
        request_id = client_id if client_id and CLIENT_REQUEST_ID.match(client_id) else uuid.uuid4().hex
        scope.setdefault("state", {})["request_id"] = request_id
        started = time.perf_counter()
        status_holder = {"status": 500}

        async def send_with_headers(message):
            if message["type"] == "http.response.start":
                status_holder["status"] = message["status"]
                headers = list(message.get("headers", []))
                headers.append((b"x-request-id", request_id.encode()))
                headers.append((b"x-content-type-options", b"nosniff"))
                message = dict(message, headers=headers)
            await send(message)

        try:
            await self.app(scope, receive, send_with_headers)
        finally:
            duration_s = time.perf_counter() - started
            route = scope.get("route")
            template = getattr(route, "path", None) or "unmatched"
            status = status_holder["status"]
            self.stats.requests.labels(method=scope["method"], route=template, status=str(status)).inc()
            self.stats.request_seconds.labels(method=scope["method"], route=template).observe(duration_s)
            log.info("request", extra={"method": scope["method"], "path": scope["path"], "route": template,
                                       "status": status, "duration_ms": round(duration_s * 1000.0, 2),
                                       "request_id": request_id,
                                       "client": (scope.get("client") or ("", 0))[0]})


class GateMiddleware:
    """503 for everything but the probes while the pool drains; the API key on /v1."""

    def __init__(self, app, pool, api_key: str | None):
        self.app = app
        self.pool = pool
        self.expected = f"Bearer {api_key}".encode() if api_key else None

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or scope["path"] in OPEN_PATHS:
            return await self.app(scope, receive, send)
        if self.pool.draining:
            return await send_error(send, 503, "unavailable", "the server is shutting down",
                                    {"Retry-After": "5", "Connection": "close"})
        if self.expected is not None and scope["path"].startswith("/v1"):
            given = (_header(scope, b"authorization") or "").encode("latin-1")
            if not hmac.compare_digest(given, self.expected):
                detail = "missing API key (Authorization: Bearer KEY)" if not given else "wrong API key"
                return await send_error(send, 401, "unauthorized", detail, {"WWW-Authenticate": "Bearer"})
        await self.app(scope, receive, send)


class BodyTooLarge(HTTPException):
    def __init__(self, limit: int):
        super().__init__(413, f"the request body is larger than the limit of {limit} bytes")


class BodyLimitMiddleware:
    """Refuses a body over `limit_for(scope)` bytes: at once when Content-Length says so, otherwise as
    soon as the bytes read pass it; never holds more than the limit."""

    def __init__(self, app, limit_for):
        self.app = app
        self.limit_for = limit_for

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        limit = self.limit_for(scope)
        declared = _header(scope, b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > limit:
            if (_header(scope, b"expect") or "").lower() != "100-continue":  # else the client has not sent it
                await _discard_body(receive)
            return await send_error(send, 413, "too_large", BodyTooLarge(limit).detail, {"Connection": "close"})
        received = 0

        async def limited_receive():
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    if message.get("more_body"):
                        await _discard_body(receive)
                    raise BodyTooLarge(limit)
            return message

        await self.app(scope, limited_receive, send)


async def _discard_body(receive) -> None:
    give_up = time.monotonic() + LINGER_SECONDS
    discarded = 0
    while discarded < LINGER_BYTES and time.monotonic() < give_up:
        message = await receive()
        if message["type"] != "http.request":
            return
        discarded += len(message.get("body", b""))
        if not message.get("more_body"):
            return
