"""Scenes: list bundled and uploaded scenes with their `info`, upload (validated in a worker, confined
to its own folder) and delete uploads."""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, File, Form, Response, UploadFile

from ..deps import ClientGone, RequestId, ServicesDep
from ..errors import ApiError, error_responses
from ..scene_info import public_info, scene_entries, scene_entry
from ..schemas import SceneEntry, SceneList, UploadAnswer
from ..storage import UPLOAD_EXTENSIONS, remove_tree, upload_name

router = APIRouter(tags=["scenes"])


@router.get("/v1/scenes", response_model=SceneList, response_model_exclude_none=True,
            summary="Bundled and uploaded scenes with what `info` prints",
            responses=error_responses(401, 429, 503, 504))
async def list_scenes(services: ServicesDep, request_id: RequestId):
    return SceneList(scenes=await scene_entries(services, services.catalog.all(), request_id))


@router.get("/v1/scenes/{scene}", response_model=SceneEntry, response_model_exclude_none=True,
            summary="One scene's info", responses=error_responses(401, 404, 422, 429, 503, 504))
async def get_scene(scene: str, services: ServicesDep, request_id: RequestId):
    return await scene_entry(scene, services, request_id)


@router.post("/v1/scenes", status_code=201, response_model=UploadAnswer, response_model_exclude_none=True,
             summary="Upload a scene (.usd, .usda, .usdc, .usdz, or a .zip of an asset folder)",
             description="The id is `u-` and the first 16 hex digits of the file's SHA-256. A new upload answers "
                         "201; the same file again answers 200 with `created: false`. The scene may only reach "
                         "files in its own folder: a lone file must be self-contained (a .usdz may package "
                         "its textures and layers); a .zip is unpacked into that folder and its root layer is "
                         "the one USD layer at its top, or `root`. Every asset path must name a file there "
                         "(422 lists those that do not).",
             responses={200: {"model": UploadAnswer, "description": "this file was uploaded before"},
                        **error_responses(400, 401, 413, 422, 429, 503, 504, 507)})
async def upload_scene(file: Annotated[UploadFile, File(description="the USD file or .zip archive")],
                       services: ServicesDep, request_id: RequestId, response: Response, client_gone: ClientGone,
                       root: Annotated[str | None, Form(description="a .zip's root layer, as named in the archive")] = None):
    extension = Path(file.filename or "").suffix.lower()
    if extension not in UPLOAD_EXTENSIONS:
        raise ApiError(400, f"the file must end in {', '.join(UPLOAD_EXTENSIONS)} (got {file.filename!r})")
    limit = services.settings.max_upload_bytes
    upload_id, staging, scene_file = await asyncio.to_thread(services.uploads.receive, file.file, extension, limit)
    existing = services.uploads.find(upload_id)
    if existing is not None:
        await asyncio.to_thread(remove_tree, staging)
        response.status_code = 200
        return UploadAnswer(id=upload_id, source="uploaded", created=False, **existing[1])
    if extension == ".zip":
        scene_file = await asyncio.to_thread(services.uploads.unpack, staging, scene_file, root, limit)
    try:
        result = await services.run("validate", {"scene_path": str(scene_file), "asset_root": str(staging)}, request_id,
                                    client_gone)
    except ApiError as error:
        await asyncio.to_thread(remove_tree, staging)
        if error.code == "worker_died":  # the USD reader crashed on this file: it is not readable USD
            raise ApiError(422, "the USD reader crashed on this file", code="invalid_scene",
                           problems=[error.detail]) from None
        raise
    except BaseException:
        await asyncio.to_thread(remove_tree, staging)
        raise
    info = {**public_info(result.value["info"], staging), "name": upload_name(file.filename or "")}
    created = await asyncio.to_thread(services.uploads.commit, upload_id, staging, scene_file, info)
    if not created:
        response.status_code = 200
    return UploadAnswer(id=upload_id, source="uploaded", created=created, **info)


@router.delete("/v1/scenes/{scene}", status_code=204, response_class=Response, summary="Delete an uploaded scene",
               description="Bundled scenes cannot be deleted: 400 `read_only`.",
               responses=error_responses(400, 401, 404))
async def delete_scene(scene: str, services: ServicesDep):
    ref = services.catalog.resolve(scene)
    if ref.source == "bundled":
        raise ApiError(400, f"{scene} is a bundled scene; only uploads can be deleted", code="read_only")
    scene_path = await asyncio.to_thread(services.uploads.delete, scene)
    services.pool.broadcast_evict(str(scene_path))
    return Response(status_code=204)
