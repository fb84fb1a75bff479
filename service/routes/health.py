"""Liveness, readiness, timing statistics and Prometheus metrics."""

from __future__ import annotations

from fastapi import APIRouter, Response
from fastapi.responses import JSONResponse
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest

from ..deps import ServicesDep
from ..errors import error_responses
from ..schemas import HealthAnswer, ReadyAnswer, StatsAnswer

router = APIRouter(tags=["health"])


@router.get("/healthz", response_model=HealthAnswer, summary="Liveness: the server answers")
async def healthz():
    return HealthAnswer(status="ok")


@router.get("/readyz", response_model=ReadyAnswer, summary="Readiness: every worker has a context and rendered a warm-up frame",
            responses={503: {"model": ReadyAnswer, "description": "not ready (starting, a worker restarting, or draining)"}})
async def readyz(services: ServicesDep):
    pool = services.pool
    vendor, renderer = pool.gl_identity()
    answer = ReadyAnswer(ready=pool.ready, draining=pool.draining, gl_renderer=renderer, gl_vendor=vendor,
                         workers=[slot.describe() for slot in pool.slots])
    return JSONResponse(answer.model_dump(), status_code=200 if answer.ready else 503)


@router.get("/v1/stats", response_model=StatsAnswer, summary="Per-phase timings over a rolling window (ms)",
            responses=error_responses(401))
async def stats(services: ServicesDep):
    return services.stats.summary()


@router.get("/metrics", response_class=Response, summary="Prometheus text format",
            responses={200: {"content": {CONTENT_TYPE_LATEST: {}}}})
async def metrics(services: ServicesDep):
    return Response(generate_latest(services.stats.registry), media_type=CONTENT_TYPE_LATEST)
