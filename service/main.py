"""The ASGI app: `service.main:app` (built on first access from the environment's settings) or
`create_app(settings)`. The lifespan starts the render workers and stops them after draining."""

from __future__ import annotations

import asyncio
import contextlib
import logging
from importlib.metadata import PackageNotFoundError, version

from fastapi import FastAPI
from fastapi.middleware.cors import CORSMiddleware

from .deps import Services
from .errors import install_error_handlers
from .middleware import BodyLimitMiddleware, GateMiddleware, RequestContextMiddleware
from .pool import WorkerPool
from .routes import bakes, docs, frames, health, jobs, scenes, viewer
from .scenes import SceneCatalog
from .settings import Settings
from .stats import ServiceStats
from .storage import BakeStore, UploadStore

log = logging.getLogger("service.main")

DESCRIPTION = """Renders animated USD scenes with dynamic reflections from local cubemap probes and bakes
probe cubemaps. Errors are `{"error": CODE, "detail": TEXT}` (422 adds `problems`, USD's diagnostics).
When the server has an API key, every `/v1` route needs `Authorization: Bearer KEY`."""


def _package_version() -> str:
    try:
        return version("probe-render")
    except PackageNotFoundError:
        return "0+unknown"


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()
    stats: ServiceStats  # the pool's event callback counts into the stats made just after it
    pool = WorkerPool(settings, on_worker_event=lambda event, slot: stats.worker_events.labels(event=event).inc())
    stats = ServiceStats(settings.stats_window, pool)
    uploads = UploadStore(settings.data_dir / "uploads")
    services = Services(settings=settings, pool=pool, stats=stats,
                        bakes=BakeStore(settings.data_dir / "bakes", settings.bake_retention_count,
                                        settings.bake_retention_age_s),
                        uploads=uploads, catalog=SceneCatalog(settings.scenes_dir, uploads))

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI):
        await asyncio.to_thread(services.bakes.prepare)
        await asyncio.to_thread(services.uploads.prepare)
        await pool.start()
        retention = asyncio.create_task(_retention_loop(services)) if settings.bake_retention_age_s else None
        log.info("serving", extra={"workers": settings.workers, "queue_size": settings.queue_size,
                                   "data_dir": str(settings.data_dir), "scenes_dir": str(settings.scenes_dir),
                                   "api_key": settings.api_key is not None})
        try:
            yield
        finally:
            if retention is not None:
                retention.cancel()
            await pool.close()

    # /docs and /redoc are routes/docs.py's, with their files served here instead of from a CDN.
    app = FastAPI(title="Probe render service", version=_package_version(), description=DESCRIPTION,
                  lifespan=lifespan, docs_url=None, redoc_url=None)
    app.state.services = services
    install_error_handlers(app)
    for module in (frames, bakes, jobs, scenes, health, viewer, docs):
        app.include_router(module.router)

    def limit_for(scope) -> int:
        if scope["method"] == "POST" and scope["path"] == "/v1/scenes":
            return settings.max_upload_request_bytes
        return settings.max_body_bytes

    # add_middleware wraps the outside: the last added runs first.
    app.add_middleware(BodyLimitMiddleware, limit_for=limit_for)
    app.add_middleware(GateMiddleware, pool=pool,
                       api_key=settings.api_key.get_secret_value() if settings.api_key else None)
    if settings.cors_origins:
        app.add_middleware(CORSMiddleware, allow_origins=settings.cors_origins, allow_methods=["GET", "POST", "DELETE"],
                           allow_headers=["Authorization", "Content-Type", "If-None-Match", "X-Request-ID"],
                           expose_headers=["Server-Timing", "ETag", "X-Request-ID", "Retry-After"])
    app.add_middleware(RequestContextMiddleware, stats=stats)
    if settings.api_key:
        _document_bearer_auth(app)
    return app


async def _retention_loop(services: Services) -> None:
    """Age-based retention also runs between bakes: every quarter of the age limit, at most a minute."""
    period = min(60.0, max(1.0, services.settings.bake_retention_age_s / 4))
    while True:
        await asyncio.sleep(period)
        await asyncio.to_thread(services.bakes.apply_retention)


def _document_bearer_auth(app: FastAPI) -> None:
    """Mark every /v1 operation as needing the bearer key in the OpenAPI document."""
    build = app.openapi

    def openapi():
        if app.openapi_schema is None:
            schema = build()
            schema.setdefault("components", {}).setdefault("securitySchemes", {})["bearer"] = {
                "type": "http", "scheme": "bearer"}
            for path, operations in schema["paths"].items():
                if path.startswith("/v1"):
                    for operation in operations.values():
                        operation["security"] = [{"bearer": []}]
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]  # FastAPI's documented way to extend the schema


def __getattr__(name: str):
    """`service.main:app`: built on first access, so importing this module reads no settings."""
    if name == "app":
        globals()["app"] = create_app()
        return globals()["app"]
    raise AttributeError(name)
