"""Batch jobs: POST /v1/jobs (202), GET and DELETE (cancel) /v1/jobs/{id}, each finished item at
/v1/jobs/{id}/items/{n} as it completes, everything finished as /v1/jobs/{id}/results.zip. The jobs
run in service/jobs.py; this router's lifespan starts and stops them inside the app's."""

from __future__ import annotations

import contextlib
import math
from collections.abc import AsyncIterator
from typing import Annotated, Literal

from fastapi import APIRouter, FastAPI, Header, Path as PathParam, Request
from fastapi.responses import FileResponse, JSONResponse, StreamingResponse
from pydantic import ConfigDict, Field

from renderer.batch import time_codes
from renderer.options import BAKE_TONEMAP

from ..deps import RequestId, Services, ServicesDep
from ..errors import ApiError, error_responses
from ..jobs import JOB_ID_PATTERN, JobManager, JobPlan, make_plan, request_digest
from ..options import bake_options, render_options
from ..scene_info import scene_entry
from ..schemas import PRESET_HELP, BakeFormat, BakeRequest, Layout, Preset, RenderParameters
from ..storage import zip_stream


@contextlib.asynccontextmanager
async def lifespan(app: FastAPI) -> AsyncIterator[None]:
    manager = JobManager(app.state.services)
    app.state.jobs = manager
    await manager.start()
    try:
        yield
    finally:
        await manager.stop()


router = APIRouter(tags=["jobs"], lifespan=lifespan)

JobId = Annotated[str, PathParam(pattern=JOB_ID_PATTERN, description="32 hex digits")]
RENDER_ONLY = ("camera", "width", "height", "probe_size", "debug")
BAKE_ONLY = ("probes", "size", "layout", "format", "mips", "float32", "preset")
MAX_KEY_LENGTH = 255


class JobRequest(RenderParameters):
    """A batch: the time codes (`start`, `end`, `step` or a list `times`), the render options of a
    `frames` job or the bake options of a `bakes` job, and for bakes the probes (default: all)."""

    model_config = ConfigDict(extra="forbid", strict=True, json_schema_extra={"examples": [
        {"scene": "reflections_showcase", "kind": "frames", "start": 0, "end": 47, "step": 1, "width": 640, "height": 360},
        {"scene": "reflections_showcase", "kind": "bakes", "times": [0, 24], "size": 64, "layout": "cross"},
    ]})

    scene: str = Field(description="a bundled scene's file stem or an uploaded scene's id")
    kind: Literal["frames", "bakes"]
    start: float | None = Field(None, description="first time code (with end)")
    end: float | None = Field(None, description="last time code, included")
    step: float | None = Field(None, description="time code step; default 1")
    times: list[float] | None = Field(None, min_length=1, description="the time codes, instead of start/end/step")
    probes: list[str] | None = Field(None, min_length=1, description="bakes: probe prim paths; default every probe")
    size: int | None = Field(None, ge=1, description="bakes: face size")
    layout: Layout = "faces"
    format: BakeFormat = "exr"
    mips: bool = False
    float32: bool = False
    preset: Preset = Field("raw", description=PRESET_HELP)


def job_times(body: JobRequest, max_items: int) -> list[float]:
    if body.time is not None:
        raise ApiError(400, "a job takes start/end/step or times, not time", code="bad_option")
    if body.times is not None:
        if {"start", "end", "step"} & body.model_fields_set:
            raise ApiError(400, "give either times or start/end/step, not both", code="bad_option")
        if not all(math.isfinite(t) for t in body.times):
            raise ApiError(400, "times must be finite numbers", code="bad_option")
        if len(body.times) > max_items:
            raise ApiError(413, f"the job has {len(body.times)} time codes, more than the limit of {max_items}")
        return list(body.times)
    if body.start is None or body.end is None:
        raise ApiError(400, "a job needs start and end (and step), or times", code="bad_option")
    return time_codes(body.start, body.end, 1.0 if body.step is None else body.step, max_items, name="time range")


async def job_plan(body: JobRequest, services: Services, request_id: str) -> JobPlan:
    """The validated plan of a job request: 400 bad options, 404 unknown scene, camera or probe,
    413 too many items or too large an image."""
    settings = services.settings
    times = job_times(body, settings.jobs_max_items)
    wrong = [name for name in (BAKE_ONLY if body.kind == "frames" else RENDER_ONLY) if name in body.model_fields_set]
    if wrong:
        raise ApiError(400, f"{', '.join(wrong)} {'does' if len(wrong) == 1 else 'do'} not apply to a {body.kind} job",
                       code="bad_option")
    info = await scene_entry(body.scene, services, request_id)
    probes = [probe.path for probe in info.probes]
    if body.kind == "frames":
        if body.camera is not None and body.camera not in info.cameras:
            raise ApiError(404, f"no camera prim {body.camera} (cameras: {', '.join(info.cameras) or 'none'})")
        return make_plan("frames", info.id, times, render_options(body, settings), None, [])
    chosen = list(body.probes or probes)
    unknown = [path for path in chosen if path not in probes]
    if unknown:
        raise ApiError(404, f"no probe {unknown[0]} in the scene (probes: {', '.join(probes) or 'none'})")
    if not chosen:
        raise ApiError(400, f"scene {info.id} has no probe to bake", code="bad_option")
    if len(set(chosen)) != len(chosen):
        raise ApiError(400, "a probe is listed twice", code="bad_option")
    if len(times) * len(chosen) > settings.jobs_max_items:
        raise ApiError(413, f"the job has {len(times)} times × {len(chosen)} probes = {len(times) * len(chosen)} items, "
                            f"more than the limit of {settings.jobs_max_items}")
    template = BakeRequest(scene=body.scene, probe=chosen[0], size=body.size, layout=body.layout, format=body.format,
                           mips=body.mips, strategy=body.strategy, float32=body.float32, preset=body.preset,
                           exposure=body.exposure,
                           tonemap=body.tonemap if "tonemap" in body.model_fields_set else BAKE_TONEMAP,
                           reflections=body.reflections,
                           lighting=body.lighting, bounces=body.bounces, fallback_light=body.fallback_light,
                           conform=body.conform, purposes=body.purposes)
    bake = bake_options(template, settings)
    return make_plan("bakes", info.id, times, bake.render, bake, chosen)


@router.post("/v1/jobs", status_code=202, summary="Start a batch job",
             description="Answers `202` and `{id, url}`; the same `Idempotency-Key` again answers the same job.",
             responses={202: {"description": "accepted: `{\"id\", \"url\"}`"},
                        **error_responses(400, 401, 404, 409, 413, 422, 429, 503, 504)})
async def create_job(body: JobRequest, request: Request, services: ServicesDep, request_id: RequestId,
                     idempotency_key: Annotated[str | None, Header(description="same key → same job")] = None):
    if idempotency_key is not None and not 1 <= len(idempotency_key) <= MAX_KEY_LENGTH:
        raise ApiError(400, f"Idempotency-Key must be 1 to {MAX_KEY_LENGTH} characters", code="bad_request")
    digest = request_digest(body.model_dump(exclude_unset=True))
    manager: JobManager = request.app.state.jobs
    job, created = manager.find_by_key(idempotency_key, digest), False
    if job is None:  # a known key answers at once: its scene and options were checked the first time
        job, created = await manager.create(await job_plan(body, services, request_id), digest, idempotency_key)
    url = f"/v1/jobs/{job.id}"
    return JSONResponse({"id": job.id, "url": url, "created": created}, status_code=202, headers={"Location": url})


@router.get("/v1/jobs/{job_id}", summary="A job's state, progress, item timings, errors and retries",
            responses=error_responses(400, 401, 404))
async def get_job(job_id: JobId, request: Request):
    manager: JobManager = request.app.state.jobs
    return JSONResponse(manager.view(manager.get(job_id)))


@router.delete("/v1/jobs/{job_id}", summary="Cancel a job: no new item starts, finished items stay",
               responses=error_responses(400, 401, 404))
async def cancel_job(job_id: JobId, request: Request):
    manager: JobManager = request.app.state.jobs
    job = manager.get(job_id)
    manager.cancel(job)
    return JSONResponse(manager.view(job))


@router.get("/v1/jobs/{job_id}/items/{index}", summary="One finished item",
            description="A frames item is its EXR; a bakes item is a zip of its bake folder (faces, layouts, manifest).",
            responses={200: {"content": {"image/x-exr": {}, "application/zip": {}}}, **error_responses(400, 401, 404)})
async def job_item(job_id: JobId, index: int, request: Request):
    manager: JobManager = request.app.state.jobs
    job = manager.get(job_id)
    record = manager.item(job, index)
    if job.record.kind == "frames":
        return FileResponse(job.folder / record["files"][0], media_type="image/x-exr")
    name = record["path"].replace("/", "_")
    return StreamingResponse(zip_stream(job.folder, record["files"]), media_type="application/zip",
                             headers={"Content-Disposition": f'attachment; filename="{name}.zip"'})


@router.get("/v1/jobs/{job_id}/results.zip", summary="Every finished item, as a zip",
            responses={200: {"content": {"application/zip": {}}}, **error_responses(400, 401, 404)})
async def job_results(job_id: JobId, request: Request):
    manager: JobManager = request.app.state.jobs
    job = manager.get(job_id)
    return StreamingResponse(zip_stream(job.folder, job.result_files()), media_type="application/zip",
                             headers={"Content-Disposition": f'attachment; filename="job-{job_id}.zip"'})
