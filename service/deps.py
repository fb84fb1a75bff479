"""What routes share: the services container and `Annotated` dependency aliases."""

from __future__ import annotations

import asyncio
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, Request

from .errors import ApiError, strip_folder
from .pool import JobResult, WorkerPool
from .scenes import SceneCatalog
from .settings import Settings
from .stats import ServiceStats
from .storage import BakeStore, UploadStore


@dataclass
class Services:
    settings: Settings
    pool: WorkerPool
    stats: ServiceStats
    bakes: BakeStore
    uploads: UploadStore
    catalog: SceneCatalog

    async def run(self, kind: str, payload: dict, request_id: str, client_gone: asyncio.Future | None = None) -> JobResult:
        """Run one job in a worker and record its timings; abandoned if `client_gone` resolves first."""
        try:
            result = await self.pool.submit(kind, payload, request_id, client_gone)
        except ApiError as error:
            raise self._without_server_paths(error, payload) from None
        if kind == "render":
            self.stats.record_frame(result.value["stats"], result.queue_wait_ms)
        else:
            self.stats.record_job(kind, result.queue_wait_ms, result.worker_ms)
        return result


    def _without_server_paths(self, error: ApiError, payload: dict) -> ApiError:
        """Worker messages name files by absolute path; answer them relative to the scene's folder
        (an upload's staging folder, the scenes folder) so no server path leaks."""
        roots = {payload.get("asset_root"), payload.get("out_dir"), str(self.settings.data_dir),
                 str(self.settings.scenes_dir)} | {scene.get("asset_root") for scene in payload.get("scenes", [])}
        for root in sorted(filter(None, roots), key=len, reverse=True):
            error.detail = strip_folder(error.detail, root)
            if error.problems:
                error.problems = [strip_folder(problem, root) for problem in error.problems]
        return error


async def _client_gone(request: Request):
    """A future that resolves when the client disconnects, watched while the route runs. Routes take
    it after their body is read, so whatever the server receives from here on is the disconnect."""
    gone = asyncio.get_running_loop().create_future()

    async def watch():
        while (await request.receive())["type"] != "http.disconnect":
            pass
        gone.set_result(True)

    watcher = asyncio.create_task(watch())
    try:
        yield gone
    finally:
        watcher.cancel()


def _services(request: Request) -> Services:
    return request.app.state.services


def _request_id(request: Request) -> str:
    return request.state.request_id


ServicesDep = Annotated[Services, Depends(_services)]
RequestId = Annotated[str, Depends(_request_id)]
ClientGone = Annotated[asyncio.Future, Depends(_client_gone)]
