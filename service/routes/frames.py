"""Frames: POST /v1/render and the cacheable GET /v1/scenes/{scene}/frame.{png,exr}."""

from __future__ import annotations

import asyncio
import hashlib
import json
from typing import Annotated, Any

from fastapi import APIRouter, Query, Request, Response

from renderer.gl.timing import FRAME_PHASES
from renderer.options import RenderOptions

from ..deps import ClientGone, RequestId, Services, ServicesDep
from ..errors import error_responses
from ..options import render_options
from ..schemas import FrameFormat, FrameQuery, RenderRequest

router = APIRouter(tags=["frames"])

MEDIA_TYPES = {"png": "image/png", "exr": "image/x-exr"}
IMAGE_RESPONSE: dict[int | str, dict[str, Any]] = {
    200: {"content": {"image/png": {}, "image/x-exr": {}},
          "description": "the frame: PNG (tone-mapped 8-bit sRGB) or EXR (linear half RGBA); "
                         "`Server-Timing` has queue, each render phase and its parts (`phase.part`), encode, worker "
                         "and total (ms); "
                         "`X-Scene-Warnings` counts the scene's warnings (GET /v1/scenes/{scene} lists them)"},
}
FRAME_ERRORS = error_responses(400, 401, 404, 413, 422, 429, 503, 504)


def server_timing(queue_wait_ms: float, stats: dict, worker_ms: float, total_ms: float) -> str:
    """`queue;dur=0.4, load;dur=2.1, …, capture;dur=5.0;desc="gs", capture.shadow_maps;dur=1.2, …,
    worker;dur=14, total;dur=15`: each phase followed by its parts (`phase.part`), which it spans."""
    phases = stats.get("phases_ms", {})
    parts = stats.get("parts_ms", {})
    entries = [f"queue;dur={queue_wait_ms:.2f}"]
    for phase in FRAME_PHASES:
        if isinstance(phases.get(phase), (int, float)):
            entry = f"{phase};dur={phases[phase]:.2f}"
            if phase == "capture" and stats.get("strategy"):
                entry += f';desc="{stats["strategy"]}"'
            entries.append(entry)
            entries += [f"{name};dur={ms:.2f}" for name, ms in parts.items()
                        if name.split(".", 1)[0] == phase and isinstance(ms, (int, float))]
    entries += [f"worker;dur={worker_ms:.2f}", f"total;dur={total_ms:.2f}"]
    return ", ".join(entries)


async def render_frame(services: Services, scene_id: str, options: RenderOptions, image_format: str,
                       request_id: str, client_gone: asyncio.Future, extra_headers: dict | None = None) -> Response:
    ref = services.catalog.resolve(scene_id)
    started = asyncio.get_running_loop().time()
    result = await services.run("render", {"scene": ref.id, "scene_path": str(ref.path), "asset_root": str(ref.asset_root),
                                           "options": options, "format": image_format}, request_id, client_gone)
    total_ms = (asyncio.get_running_loop().time() - started) * 1000.0
    stats = result.value["stats"]
    headers = {"Server-Timing": server_timing(result.queue_wait_ms, stats, result.worker_ms, total_ms),
               "X-Scene-Warnings": str(stats["warnings"])}
    headers.update(extra_headers or {})
    return Response(result.value["body"], media_type=MEDIA_TYPES[image_format], headers=headers)


@router.post("/v1/render", response_class=Response, responses={**IMAGE_RESPONSE, **FRAME_ERRORS},
             summary="Render one frame")
async def render(body: RenderRequest, services: ServicesDep, request_id: RequestId, client_gone: ClientGone) -> Response:
    options = render_options(body, services.settings)
    return await render_frame(services, body.scene, options, body.format, request_id, client_gone)


def frame_etag(scene_id: str, version: str, image_format: str, options: RenderOptions) -> str:
    """Strong ETag over the scene's content version and the normalised options."""
    key = json.dumps({"scene": scene_id, "version": version, "format": image_format, "options": options.as_dict()},
                     sort_keys=True)
    return '"' + hashlib.sha256(key.encode()).hexdigest()[:32] + '"'


def etag_matches(if_none_match: str | None, etag: str) -> bool:
    if not if_none_match:
        return False
    candidates = [tag.strip().removeprefix("W/") for tag in if_none_match.split(",")]
    return "*" in candidates or etag in candidates


@router.get("/v1/scenes/{scene}/frame.{image_format}", response_class=Response,
            responses={**IMAGE_RESPONSE, 304: {"description": "If-None-Match matched the ETag"}, **FRAME_ERRORS},
            summary="Render one frame (cacheable)")
async def frame(scene: str, image_format: FrameFormat, query: Annotated[FrameQuery, Query()],
                services: ServicesDep, request_id: RequestId, request: Request, client_gone: ClientGone) -> Response:
    options = render_options(query, services.settings)
    ref = services.catalog.resolve(scene)
    version = await asyncio.to_thread(services.catalog.version, ref)
    etag = frame_etag(ref.id, version, image_format, options)
    cache_headers = {"ETag": etag,
                     "Cache-Control": ("private" if services.settings.api_key else "public") + ", no-cache"}
    if etag_matches(request.headers.get("if-none-match"), etag):
        return Response(status_code=304, headers=cache_headers)
    return await render_frame(services, scene, options, image_format, request_id, client_gone, cache_headers)
