"""Bakes: create (a worker writes into a staging folder that is renamed into place), list, delete,
and download the manifest, one face, any listed file, or everything as a streamed zip."""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, Path as PathParam, Response
from fastapi.responses import FileResponse, JSONResponse, StreamingResponse

from ..deps import ClientGone, RequestId, ServicesDep
from ..errors import error_responses
from ..options import bake_options
from ..schemas import BakeList, BakeManifest, BakeRequest, BakeSummary, FaceName
from ..storage import BAKE_ID_PATTERN, remove_tree, zip_stream

router = APIRouter(tags=["bakes"])

BakeId = Annotated[str, PathParam(pattern=BAKE_ID_PATTERN, description="32 hex digits",
                                  examples=["0123456789abcdef0123456789abcdef"])]
FILE_TYPES = {".exr": "image/x-exr", ".png": "image/png", ".hdr": "image/vnd.radiance", ".json": "application/json",
              ".txt": "text/plain; charset=utf-8"}
ZIP_CHUNK = 1024 * 1024


@router.post("/v1/bakes", status_code=201, response_model=BakeManifest, summary="Bake a probe's cubemap",
             description="`X-Scene-Warnings` counts the scene's warnings (GET /v1/scenes/{scene} lists them).",
             responses=error_responses(400, 401, 404, 413, 422, 429, 503, 504, 507))
async def create_bake(body: BakeRequest, services: ServicesDep, request_id: RequestId, response: Response,
                      client_gone: ClientGone):
    ref = services.catalog.resolve(body.scene)
    options = bake_options(body, services.settings)
    bake_id, staging = await asyncio.to_thread(services.bakes.new_staging)
    try:
        result = await services.run("bake", {"scene_path": str(ref.path), "asset_root": str(ref.asset_root),
                                             "options": options, "out_dir": str(staging)}, request_id, client_gone)
    except BaseException:
        await asyncio.to_thread(remove_tree, staging)
        raise
    manifest = await asyncio.to_thread(services.bakes.commit, bake_id, staging, result.value["manifest"])
    response.headers["Location"] = manifest["urls"]["manifest"]
    response.headers["Server-Timing"] = f"queue;dur={result.queue_wait_ms:.2f}, worker;dur={result.worker_ms:.2f}"
    response.headers["X-Scene-Warnings"] = str(manifest["options"]["scene_warnings"])
    return manifest


@router.get("/v1/bakes", response_model=BakeList, summary="List bakes, newest first",
            responses=error_responses(401))
async def list_bakes(services: ServicesDep):
    entries = await asyncio.to_thread(services.bakes.list)
    return BakeList(bakes=[BakeSummary(**entry) for entry in entries])


@router.get("/v1/bakes/{bake_id}/manifest.json", response_model=BakeManifest, summary="A bake's manifest",
            responses=error_responses(400, 401, 404))
async def bake_manifest(bake_id: BakeId, services: ServicesDep):
    return JSONResponse(services.bakes.manifest(bake_id))


@router.get("/v1/bakes/{bake_id}/faces/{face}.exr", response_class=FileResponse, summary="One cubemap face",
            responses={200: {"content": {"image/x-exr": {}}, "description": "the face, EXR RGBA (half unless float32)"},
                       **error_responses(400, 401, 404)})
async def bake_face(bake_id: BakeId, face: FaceName, services: ServicesDep):
    return FileResponse(services.bakes.file(bake_id, f"{face}.exr"), media_type="image/x-exr")


@router.get("/v1/bakes/{bake_id}/files/{name}", response_class=FileResponse, summary="Any file the manifest lists",
            responses={200: {"content": {media_type: {} for media_type in sorted(set(FILE_TYPES.values()))},
                             "description": "the file: EXR, PNG or the manifest (JSON)"},
                       **error_responses(400, 401, 404)})
async def bake_file(bake_id: BakeId, name: str, services: ServicesDep):
    path = services.bakes.file(bake_id, name)
    return FileResponse(path, media_type=FILE_TYPES.get(Path(name).suffix, "application/octet-stream"))


@router.get("/v1/bakes/{bake_id}.zip", response_class=StreamingResponse, summary="Everything, as a zip",
            responses={200: {"content": {"application/zip": {}}}, **error_responses(400, 401, 404)})
async def bake_zip(bake_id: BakeId, services: ServicesDep):
    manifest = services.bakes.manifest(bake_id)
    names = list(manifest.get("files", []))
    for name in names:  # each one a plain file of the bake, before the answer starts
        services.bakes.file(bake_id, name)
    return StreamingResponse(zip_stream(services.bakes.folder(bake_id), names), media_type="application/zip",
                             headers={"Content-Disposition": f'attachment; filename="{bake_id}.zip"'})


@router.delete("/v1/bakes/{bake_id}", status_code=204, response_class=Response, summary="Delete a bake",
               responses=error_responses(400, 401, 404))
async def delete_bake(bake_id: BakeId, services: ServicesDep):
    await asyncio.to_thread(services.bakes.delete, bake_id)
    return Response(status_code=204)
