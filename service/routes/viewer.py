"""The web viewer: `GET /` answers the page, `GET /static/{name}` its script, style sheet and icon.
The page only talks to this server's /v1 API; its Content-Security-Policy forbids anything from
elsewhere."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from fastapi import APIRouter
from fastapi.responses import FileResponse

from ..errors import ApiError

router = APIRouter(tags=["viewer"], include_in_schema=False)

STATIC_DIR = Path(str(resources.files("service") / "static"))  # shipped inside the package
MEDIA_TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8",
               ".css": "text/css; charset=utf-8", ".svg": "image/svg+xml"}
# Frames, crosses and downloads arrive through fetch() as blob: URLs.
CONTENT_SECURITY_POLICY = ("default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' blob:; "
                           "connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'")
PAGE_HEADERS = {"Content-Security-Policy": CONTENT_SECURITY_POLICY, "Cache-Control": "no-cache",
                "Referrer-Policy": "no-referrer"}


def _static_file(name: str) -> FileResponse:
    """Only the files shipped in service/static/, by plain name: no folders, nothing else on disk."""
    path = STATIC_DIR / name
    if "/" in name or name.startswith(".") or path.suffix not in MEDIA_TYPES or not path.is_file():
        raise ApiError(404, f"no viewer file named {name!r}")
    return FileResponse(path, media_type=MEDIA_TYPES[path.suffix], headers=PAGE_HEADERS)


@router.api_route("/", methods=["GET", "HEAD"], response_class=FileResponse, summary="The web viewer")
async def viewer_page():
    return _static_file("index.html")


@router.get("/static/{name}", response_class=FileResponse, summary="The viewer's script, style sheet and icon")
async def viewer_file(name: str):
    return _static_file(name)
