"""The API's docs: Swagger UI at `GET /docs`, ReDoc at `GET /redoc`. FastAPI's own pages, whose
scripts, style sheet and icon this server answers from the fastapi-offline package under
`/docs/static/{name}`; their Content-Security-Policy forbids anything from elsewhere."""

from __future__ import annotations

import base64
import hashlib
import re
from importlib.resources import files

from fastapi import APIRouter, Request
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html, get_swagger_ui_oauth2_redirect_html
from fastapi.responses import HTMLResponse, Response

from ..errors import ApiError

router = APIRouter(tags=["docs"], include_in_schema=False)

STATIC_URL = "/docs/static"
OAUTH2_REDIRECT_URL = "/docs/oauth2-redirect"
ASSETS = files("fastapi_offline") / "static"
ASSET_TYPES = {"swagger-ui-bundle.js": "text/javascript; charset=utf-8",
               "redoc.standalone.js": "text/javascript; charset=utf-8",
               "swagger-ui.css": "text/css; charset=utf-8", "favicon.png": "image/png"}
# The files change only with the fastapi-offline version.
ASSET_HEADERS = {"Cache-Control": "max-age=86400"}
INLINE_SCRIPT = re.compile(r"<script>(.*?)</script>", re.DOTALL)
# Swagger UI's style sheet draws its icons as data: images.
POLICY = "img-src 'self' data:; connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'"
# ReDoc's bundle adds <style> elements as it loads, before any option could give them a nonce; with
# nothing but this server and data: allowed elsewhere, inline styles cannot send anything out.
REDOC_POLICY = ("style-src 'self' 'unsafe-inline'", "worker-src blob:")  # its search runs in a blob: worker


def _with_policy(page: HTMLResponse, *directives: str) -> HTMLResponse:
    """FastAPI's pages carry inline scripts: the policy allows exactly those, by hash."""
    hashes = [base64.b64encode(hashlib.sha256(script.encode()).digest()).decode()
              for script in INLINE_SCRIPT.findall(bytes(page.body).decode())]
    script_src = " ".join(["script-src 'self'", *(f"'sha256-{digest}'" for digest in hashes)])
    page.headers["Content-Security-Policy"] = "; ".join(["default-src 'none'", script_src, *directives, POLICY])
    page.headers["Referrer-Policy"] = "no-referrer"
    return page


def _root(request: Request) -> str:
    """The prefix a proxy serves the app under, as FastAPI's own docs routes use it."""
    return request.scope.get("root_path", "").rstrip("/")


@router.get("/docs", response_class=HTMLResponse)
async def swagger_ui(request: Request):
    root, app = _root(request), request.app
    return _with_policy(get_swagger_ui_html(
        openapi_url=root + app.openapi_url, title=f"{app.title} - Swagger UI",
        swagger_js_url=f"{root}{STATIC_URL}/swagger-ui-bundle.js", swagger_css_url=f"{root}{STATIC_URL}/swagger-ui.css",
        swagger_favicon_url=f"{root}{STATIC_URL}/favicon.png", oauth2_redirect_url=root + OAUTH2_REDIRECT_URL,
        init_oauth=app.swagger_ui_init_oauth, swagger_ui_parameters=app.swagger_ui_parameters), "style-src 'self'")


@router.get(OAUTH2_REDIRECT_URL, response_class=HTMLResponse)
async def swagger_ui_oauth2_redirect():
    return _with_policy(get_swagger_ui_oauth2_redirect_html())


@router.get("/redoc", response_class=HTMLResponse)
async def redoc(request: Request):
    root, app = _root(request), request.app
    return _with_policy(get_redoc_html(
        openapi_url=root + app.openapi_url, title=f"{app.title} - ReDoc",
        redoc_js_url=f"{root}{STATIC_URL}/redoc.standalone.js", redoc_favicon_url=f"{root}{STATIC_URL}/favicon.png",
        with_google_fonts=False), *REDOC_POLICY)


@router.get(STATIC_URL + "/{name}", response_class=Response)
async def docs_file(name: str):
    """Only the files named in ASSET_TYPES."""
    if name not in ASSET_TYPES:
        raise ApiError(404, f"no docs file named {name!r}")
    return Response((ASSETS / name).read_bytes(), media_type=ASSET_TYPES[name], headers=ASSET_HEADERS)
