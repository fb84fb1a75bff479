"""The one error shape of the API, `{"error": CODE, "detail": TEXT}` (+ `problems` for USD
diagnostics), and the handlers that turn every failure into it."""

from __future__ import annotations

import logging
import os
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match

from renderer.errors import HTTP_STATUS, RenderError

log = logging.getLogger("service.errors")

# HTTP status → the error code used when nothing more specific applies.
DEFAULT_CODES = {
    400: "bad_request",
    401: "unauthorized",
    404: "not_found",
    405: "method_not_allowed",
    413: "too_large",
    422: "invalid_scene",
    429: "queue_full",
    500: "internal",
    503: "unavailable",
    504: "deadline_exceeded",
    507: "insufficient_storage",
}


class ErrorBody(BaseModel):
    error: str = Field(description="machine-readable code", examples=["not_found"])
    detail: str = Field(description="one line naming the problem", examples=["no scene named 'mirror_rom'"])
    problems: list[str] | None = Field(None, description="USD's own diagnostics (422 only)")


class ApiError(Exception):
    """An error answered as-is: status, code, one-line detail, optional headers and diagnostics."""

    def __init__(self, status: int, detail: str, code: str | None = None, headers: dict | None = None,
                 problems: list[str] | None = None):
        super().__init__(detail)
        self.status = status
        self.code = code or DEFAULT_CODES.get(status, "error")
        self.detail = detail
        self.headers = headers or {}
        self.problems = problems

    @classmethod
    def from_render_error(cls, error: RenderError) -> ApiError:
        status = HTTP_STATUS.get(error.category, 400)
        return cls(status, error.message, code=error.category, problems=error.problems or None)

    @classmethod
    def from_worker(cls, category: str, message: str, problems: list[str] | None) -> ApiError:
        """A failure a worker reported: a renderer category, `no_space` (507) or `internal`."""
        if category in HTTP_STATUS:
            return cls(HTTP_STATUS[category], message, code=category, problems=problems or None)
        if category == "no_space":
            return cls(507, message, code="insufficient_storage")
        return cls(500, message, code="internal")


def strip_folder(text: str, folder: str) -> str:
    """`/srv/data/uploads/.staging-1f/scene.usda: …` → `scene.usda: …`, and the folder itself → `.`:
    answers name no server paths."""
    for spelling in sorted({folder.rstrip("/"), os.path.realpath(folder)}, key=len, reverse=True):
        text = text.replace(spelling + "/", "").replace(spelling, ".")
    return text


def error_response(status: int, code: str, detail: str, headers: dict | None = None,
                   problems: list[str] | None = None) -> JSONResponse:
    body: dict[str, str | list[str]] = {"error": code, "detail": detail}
    if problems:
        body["problems"] = problems
    return JSONResponse(body, status_code=status, headers=headers)


def describe_request_errors(errors) -> str:
    """FastAPI's validation errors as one line: `body.width: Input should be a valid integer (got 'abc')`."""
    parts = []
    for item in list(errors)[:3]:
        location = ".".join(str(p) for p in item.get("loc", ()))
        message = item.get("msg", "invalid")
        if item.get("type") == "json_invalid":
            ctx = item.get("ctx") or {}
            parts.append(f"malformed JSON body: {ctx.get('error', message)}")
            continue
        if item.get("type") == "extra_forbidden":
            parts.append(f"{location}: unknown field")
            continue
        got = item.get("input")
        suffix = f" (got {got!r})" if got is not None and not isinstance(got, (dict, list)) and len(repr(got)) <= 60 else ""
        parts.append(f"{location}: {message}{suffix}")
    if len(errors) > 3:
        parts.append(f"and {len(errors) - 3} more")
    return "; ".join(parts) or "invalid request"


HTTP_METHODS = ("GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS")


def allowed_methods(request: Request) -> list[str]:
    """Every method some route serves on the request's path (Starlette's own 405 names only the
    first matching route's methods)."""
    def served(method: str) -> bool:
        scope = {**request.scope, "method": method}
        return any(route.matches(scope)[0] == Match.FULL for route in request.app.routes)

    return [method for method in HTTP_METHODS if served(method)]


def install_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(ApiError)
    async def _api_error(request: Request, exc: ApiError):
        return error_response(exc.status, exc.code, exc.detail, exc.headers, exc.problems)

    @app.exception_handler(RenderError)
    async def _render_error(request: Request, exc: RenderError):
        error = ApiError.from_render_error(exc)
        return error_response(error.status, error.code, error.detail, problems=error.problems)

    @app.exception_handler(RequestValidationError)
    async def _validation_error(request: Request, exc: RequestValidationError):
        return error_response(400, "bad_request", describe_request_errors(exc.errors()))

    @app.exception_handler(StarletteHTTPException)
    async def _http_error(request: Request, exc: StarletteHTTPException):
        code = DEFAULT_CODES.get(exc.status_code, "error")
        detail = exc.detail if isinstance(exc.detail, str) else str(exc.detail)
        headers = getattr(exc, "headers", None)
        if exc.status_code == 404 and detail == "Not Found":
            detail = f"no route {request.method} {request.url.path}"
        if exc.status_code == 405:
            allowed = allowed_methods(request)
            headers = {**(headers or {}), "Allow": ", ".join(allowed)}
            detail = f"{request.method} is not allowed on {request.url.path} (allowed: {', '.join(allowed)})"
        return error_response(exc.status_code, code, detail, headers=headers)

    @app.exception_handler(Exception)
    async def _unexpected(request: Request, exc: Exception):
        log.exception("unhandled error on %s %s", request.method, request.url.path)
        return error_response(500, "internal", "internal error; the server log has the details")


def error_responses(*statuses: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI `responses=` entries documenting the error shape for the given statuses."""
    descriptions = {
        400: "bad option or malformed body", 401: "API key missing or wrong", 404: "no such scene, prim or bake",
        413: "too large", 422: "unreadable or unsafe USD (with USD's diagnostics)", 429: "queue full (Retry-After)",
        503: "no worker ready, shutting down, or the worker died with the request", 504: "render deadline passed",
        507: "no room to store the result",
    }
    return {status: {"model": ErrorBody, "description": descriptions.get(status, "error")} for status in statuses}
