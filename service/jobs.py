"""Batch jobs (`/v1/jobs`): a frames or bakes batch of renderer/batch/ run in the background, one job
at a time in the order they were accepted, on the service's render workers (PROBE_JOBS_EXECUTOR=local,
the default: each chunk is one pool request and the worker commits every item itself) or on Ray actors
(`ray`: the cluster at $RAY_ADDRESS; items stream back as EXR bytes and this process commits them).

On disk, under the data folder:

  data/jobs/<32 hex>/job.json             the plan (scene, times, options, probes), state, per-item
                                          errors and retries; rewritten atomically on every change
  data/jobs/<32 hex>/.items/<n>.json      a finished item's record: its commit (renderer/batch/store.py)
  data/jobs/<32 hex>/frame_0007.exr       a frames item;  <probe>/t<time>/…  a bakes item
  data/jobs/<32 hex>/stop                 present while the job must start no new item
  data/jobs/.staging-*/                   a job being created; renamed into place with its job.json

At start-up every job left queued or running resumes with the items that have no record (so nothing
finished is rendered again), or is marked failed with the reason (its scene is gone).
"""

from __future__ import annotations

import asyncio
import hashlib
import json
import logging
import os
import re
import secrets
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from pydantic import BaseModel

from renderer.batch import BatchSpec, ChunkScheduler, ItemOutput, ItemStore, Runner, WorkerLost, plan_chunks
from renderer.errors import RenderError
from renderer.options import BakeOptions, RenderOptions

from .errors import ApiError
from .storage import BAKE_ID_PATTERN, STAGING_PREFIX, remove_tree, write_json_atomically

if TYPE_CHECKING:
    from renderer.batch import RayExecutor

    from .deps import Services

log = logging.getLogger("service.jobs")

JOB_ID_PATTERN = BAKE_ID_PATTERN
STOP_FILE = "stop"
POLL_S = 0.1  # how often a running pool chunk's committed items are looked for
BUSY_RETRY_S = 1.0  # pause before resubmitting a chunk the pool had no room for (429, 503)


def key_digest(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def request_digest(fields: dict[str, Any]) -> str:
    """What an Idempotency-Key is bound to: the request's fields as given."""
    return key_digest(json.dumps(fields, sort_keys=True))


class JobState(StrEnum):
    queued = "queued"
    running = "running"
    done = "done"
    failed = "failed"
    cancelled = "cancelled"


ACTIVE_STATES = (JobState.queued, JobState.running)


class ItemError(BaseModel):
    error: str  # the error code an HTTP answer would carry
    detail: str


class Retry(BaseModel):
    attempt: int
    reason: str


class JobPlan(BaseModel):
    """A validated job request: what the batch renders (the render and bake options as dicts)."""

    kind: Literal["frames", "bakes"]
    scene: str
    times: list[float]
    render: dict[str, Any]
    bake: dict[str, Any] | None
    probes: list[str]


class JobRecord(BaseModel):
    """job.json: the plan, the state and the per-item errors and retries (keys: item indices)."""

    id: str
    kind: Literal["frames", "bakes"]
    scene: str
    total: int
    state: JobState
    executor: str
    created_unix: float
    started_unix: float | None = None
    finished_unix: float | None = None
    error: str | None = None
    errors: dict[str, ItemError] = {}
    retried: dict[str, Retry] = {}
    request_digest: str
    idempotency_key: str | None  # its sha256
    plan: JobPlan


@dataclass(eq=False)
class Job:
    id: str
    folder: Path
    record: JobRecord
    spec: BatchSpec | None = None
    store: ItemStore | None = None
    done: dict[int, dict] = field(default_factory=dict)  # index → record
    scheduler: ChunkScheduler | None = None
    stop_reason: str | None = None  # "cancel" | "shutdown"
    run_started: float | None = None  # time.monotonic() of this run's start
    done_at_run_start: int = 0

    @property
    def state(self) -> JobState:
        return self.record.state

    @property
    def total(self) -> int:
        return self.record.total

    def eta_s(self) -> float | None:
        """Seconds left at this run's rate: remaining items / (items done this run / time this run)."""
        if self.state != JobState.running or self.run_started is None:
            return None
        finished_now = len(self.done) - self.done_at_run_start
        if finished_now <= 0:
            return None
        rate = finished_now / max(time.monotonic() - self.run_started, 1e-6)
        return round((self.total - len(self.done) - len(self.record.errors)) / rate, 3)

    def result_files(self) -> list[str]:
        """Every finished item's files, in item order."""
        return [name for _, record in sorted(self.done.items()) for name in record["files"]]


def spec_from_plan(plan: JobPlan, scene_path: Path, asset_root: Path) -> BatchSpec:
    render = RenderOptions(**plan.render)
    bake = None
    if plan.bake is not None:
        bake = BakeOptions(**{**plan.bake, "render": RenderOptions(**plan.bake["render"])})
    return BatchSpec(plan.kind, str(scene_path), tuple(plan.times), render, bake, tuple(plan.probes), str(asset_root))


def make_plan(kind: Literal["frames", "bakes"], scene: str, times: list[float], render: RenderOptions,
              bake: BakeOptions | None, probes: list[str]) -> JobPlan:
    return JobPlan(kind=kind, scene=scene, times=times, render=asdict(render),
                   bake=asdict(bake) if bake is not None else None, probes=probes)


class PoolRunner:
    """A chunk as one request to the service's render-worker pool; the worker commits each item into
    the job's folder and this runner reports the records as they appear."""

    def __init__(self, manager: JobManager, job: Job):
        self.manager, self.job = manager, job
        self.name = "service worker"

    def stream(self, spec: BatchSpec, indices: list[int], stop: threading.Event, attempt: int) -> Iterator[ItemOutput]:
        pool = self.manager.services.pool
        payload = {"spec": spec, "indices": indices, "out_dir": str(self.job.folder), "attempt": attempt,
                   "stop_file": str(self.job.folder / STOP_FILE), "worker": self.name}
        seen: set[int] = set()
        loop, store = self.manager.loop, self.job.store
        assert loop is not None and store is not None  # a running job: the manager started, the job's store open
        while not stop.is_set():
            future = asyncio.run_coroutine_threadsafe(
                self.manager.services.run("batch", payload, f"job-{self.job.id[:12]}"), loop)
            while True:
                finished = future.done()  # asked before the scan, so the last scan sees every commit
                for index in indices:
                    if index not in seen and (record := store.read(index)) is not None:
                        seen.add(index)
                        yield ItemOutput(index, record=record)
                if finished:
                    break
                if pool.draining:
                    self.manager.request_stop(self.job, "shutdown")
                time.sleep(POLL_S)
            try:
                result = future.result()
            except ApiError as error:
                if error.code == "worker_died" or error.status == 504:
                    raise WorkerLost(error.detail) from None
                if error.status in (429, 503):  # no room in the pool now: try again
                    if pool.draining:
                        self.manager.request_stop(self.job, "shutdown")
                    time.sleep(BUSY_RETRY_S)
                    continue
                failure = {"category": error.code, "message": error.detail}
                for index in indices:
                    if index not in seen:
                        yield ItemOutput(index, error=failure)
                return
            for index, item_error in result.value["failed"].items():
                yield ItemOutput(int(index), error=item_error)
            return

    def interrupt(self) -> None:
        """The job's stop file is written by whoever stops it: the worker stops before its next item."""

    def close(self) -> None:
        pass


class JobManager:
    def __init__(self, services: Services):
        self.services = services
        self.settings = services.settings
        self.root: Path = self.settings.data_dir / "jobs"
        self.jobs: dict[str, Job] = {}
        self.by_key: dict[str, str] = {}  # sha256 of an Idempotency-Key → job id
        self.loop: asyncio.AbstractEventLoop | None = None
        self._queue: asyncio.Queue[str] | None = None
        self._runner: asyncio.Task | None = None
        self._create_lock = asyncio.Lock()
        self._save_lock = threading.Lock()
        self._ray_executor: RayExecutor | None = None

    # ---- lifecycle ----------------------------------------------------------------------------

    async def start(self) -> None:
        self.loop = asyncio.get_running_loop()
        self._queue = asyncio.Queue()
        resumed = await asyncio.to_thread(self._load)
        for job in resumed:
            self._queue.put_nowait(job.id)
        if resumed:
            log.info("resuming %d jobs", len(resumed))
        self._runner = asyncio.create_task(self._run_jobs(), name="jobs")

    async def stop(self) -> None:
        """Start no new item; a job in progress stays `running` on disk and resumes at the next start."""
        for job in self.jobs.values():
            if job.scheduler is not None:
                self.request_stop(job, "shutdown")
        if self._runner is not None:
            self._runner.cancel()
            await asyncio.gather(self._runner, return_exceptions=True)

    def _load(self) -> list[Job]:
        self.root.mkdir(parents=True, exist_ok=True)
        for leftover in self.root.glob(STAGING_PREFIX + "*"):
            remove_tree(leftover)
        resumed = []
        for folder in sorted(self.root.iterdir()):
            if not re.match(JOB_ID_PATTERN, folder.name):
                continue
            try:
                record = JobRecord.model_validate_json((folder / "job.json").read_text())
                store = ItemStore(folder)
                job = Job(folder.name, folder, record, store=store)
                job.done = store.committed()
            except (OSError, ValueError, KeyError) as error:
                log.error("job %s is unreadable and skipped: %s", folder.name, error)
                continue
            self.jobs[job.id] = job
            if record.idempotency_key:
                self.by_key[record.idempotency_key] = job.id
            if job.state in ACTIVE_STATES:
                try:
                    job.spec = self._spec(record.plan)
                except ApiError as error:
                    self._finish(job, JobState.failed, f"cannot resume after a restart: {error.detail}")
                    continue
                resumed.append(job)
        resumed.sort(key=lambda job: job.record.created_unix)
        return resumed

    def _spec(self, plan: JobPlan) -> BatchSpec:
        ref = self.services.catalog.resolve(plan.scene)
        return spec_from_plan(plan, ref.path, ref.asset_root)

    # ---- requests ------------------------------------------------------------------------------

    async def create(self, plan: JobPlan, request_digest: str, idempotency_key: str | None) -> tuple[Job, bool]:
        """A new queued job for a validated plan, or (same key and request) the job made before:
        (job, created)."""
        async with self._create_lock:
            job = self.find_by_key(idempotency_key, request_digest)
            if job is not None:
                return job, False
            key = key_digest(idempotency_key) if idempotency_key is not None else None
            spec = self._spec(plan)
            job = await asyncio.to_thread(self._store_new, plan, spec, request_digest, key)
            self.jobs[job.id] = job
            if key is not None:
                self.by_key[key] = job.id
            assert self._queue is not None  # made by start()
            self._queue.put_nowait(job.id)
            return job, True

    def find_by_key(self, idempotency_key: str | None, request_digest: str) -> Job | None:
        """The job made with this Idempotency-Key; 409 when it was made for another request."""
        if idempotency_key is None:
            return None
        job_id = self.by_key.get(key_digest(idempotency_key))
        if job_id is None:
            return None
        job = self.jobs[job_id]
        if job.record.request_digest != request_digest:
            raise ApiError(409, "this Idempotency-Key was used for a different job request", code="idempotency_conflict")
        return job

    def _store_new(self, plan: JobPlan, spec: BatchSpec, request_digest: str, key: str | None) -> Job:
        job_id = secrets.token_hex(16)
        staging = self.root / f"{STAGING_PREFIX}{job_id}"
        record = JobRecord(id=job_id, kind=plan.kind, scene=plan.scene, total=spec.total, state=JobState.queued,
                           executor=self.settings.jobs_executor, created_unix=round(time.time(), 3),
                           request_digest=request_digest, idempotency_key=key, plan=plan)
        staging.mkdir(parents=True)
        try:
            write_json_atomically(staging / "job.json", record.model_dump(mode="json"))
            os.rename(staging, self.root / job_id)
        except BaseException:
            remove_tree(staging)
            raise
        folder = self.root / job_id
        return Job(job_id, folder, record, spec, ItemStore(folder))

    def get(self, job_id: str) -> Job:
        job = self.jobs.get(job_id) if re.match(JOB_ID_PATTERN, job_id) else None
        if job is None:
            raise ApiError(404, f"no job {job_id}")
        return job

    def cancel(self, job: Job) -> None:
        """No new item starts; finished items stay. A queued job is cancelled at once, a running one
        when its items in flight end."""
        if job.state == JobState.queued:
            self._finish(job, JobState.cancelled, None)
        elif job.state == JobState.running:
            self.request_stop(job, "cancel")

    def request_stop(self, job: Job, reason: str) -> None:
        if job.stop_reason is None:
            job.stop_reason = reason
            (job.folder / STOP_FILE).write_text(reason)
        if job.scheduler is not None:
            job.scheduler.stop()

    # ---- running -------------------------------------------------------------------------------

    async def _run_jobs(self) -> None:
        assert self._queue is not None  # made by start()
        while True:
            job = self.jobs[await self._queue.get()]
            if job.state in ACTIVE_STATES:
                try:
                    await self._run(job)
                except Exception as error:  # a bug must fail the job, not the job loop
                    log.exception("job %s failed", job.id)
                    self._finish(job, JobState.failed, f"internal error: {type(error).__name__}: {error}")

    async def _run(self, job: Job) -> None:
        (job.folder / STOP_FILE).unlink(missing_ok=True)
        job.stop_reason = None
        job.record.state, job.record.started_unix = JobState.running, round(time.time(), 3)
        self._save(job)
        try:
            slots, make_runner = await self._executor(job)
        except RenderError as error:
            self._finish(job, JobState.failed, error.message)
            return
        todo = [index for index in range(job.total) if index not in job.done and str(index) not in job.record.errors]
        attempts = {int(index): entry.attempt - 1 for index, entry in job.record.retried.items()}
        # the scheduler's threads report through the event loop: job state changes on this thread only
        assert self.loop is not None and job.spec is not None and job.store is not None  # started; the job's spec read
        on_loop = self.loop.call_soon_threadsafe
        job.scheduler = ChunkScheduler(job.spec, job.store, make_runner, slots,
                                       on_item=lambda record: on_loop(job.done.__setitem__, record["index"], record),
                                       on_retry=lambda indices, attempt, reason: on_loop(self._retried, job, indices, attempt, reason),
                                       on_failure=lambda index, error: on_loop(self._failed_item, job, index, error))
        job.run_started, job.done_at_run_start = time.monotonic(), len(job.done)
        if job.stop_reason is not None:  # cancelled or shutting down before the scheduler existed
            job.scheduler.stop()
        try:
            await asyncio.to_thread(job.scheduler.run, plan_chunks(todo, slots, self.settings.jobs_chunk_items), attempts)
        finally:
            job.scheduler = None
        if job.stop_reason == "shutdown":
            log.info("job %s paused with %d of %d items done; it resumes at the next start", job.id, len(job.done), job.total)
        elif job.stop_reason == "cancel":
            self._finish(job, JobState.cancelled, None)
        elif job.record.errors:
            index, entry = min(job.record.errors.items(), key=lambda pair: int(pair[0]))
            self._finish(job, JobState.failed, f"{len(job.record.errors)} of {job.total} items failed; item {index}: {entry.detail}")
        else:
            missing = job.total - len(job.done)
            if missing == 0:
                self._finish(job, JobState.done, None)
            else:
                self._finish(job, JobState.failed, f"{missing} items were not rendered")

    async def _executor(self, job: Job) -> tuple[int, Callable[[int], Runner]]:
        """(slots, runner factory) of the configured executor."""
        if self.settings.jobs_executor == "local":
            return self.settings.workers, lambda slot: PoolRunner(self, job)
        if self._ray_executor is None:
            from renderer.batch import RayExecutor

            self._ray_executor = await asyncio.to_thread(RayExecutor, None, self.settings.jobs_ray_actors or None,
                                                         token_file=self.settings.jobs_ray_token_file)
        return self._ray_executor.workers, self._ray_executor.runner

    def _retried(self, job: Job, indices: list[int], attempt: int, reason: str) -> None:
        for index in indices:
            job.record.retried[str(index)] = Retry(attempt=attempt, reason=reason)
        log.warning("job %s: items %s retried (attempt %d): %s", job.id, indices, attempt, reason)
        self._save(job)

    def _failed_item(self, job: Job, index: int, error: dict[str, str]) -> None:
        answer = ApiError.from_worker(error["category"], error["message"], None)
        job.record.errors[str(index)] = ItemError(error=answer.code, detail=answer.detail)
        self._save(job)

    def _finish(self, job: Job, state: JobState, error: str | None) -> None:
        job.record.state, job.record.error, job.record.finished_unix = state, error, round(time.time(), 3)
        self._save(job)
        log.info("job %s %s: %d of %d items done%s", job.id, state, len(job.done), job.total, f" ({error})" if error else "")

    def _save(self, job: Job) -> None:
        with self._save_lock:
            write_json_atomically(job.folder / "job.json", job.record.model_dump(mode="json"))

    # ---- answers -------------------------------------------------------------------------------

    def view(self, job: Job) -> dict[str, Any]:
        base = f"/v1/jobs/{job.id}"
        record = job.record
        items = [{"index": index, "time": record["time"], "probe": record["probe"], "url": f"{base}/items/{index}",
                  "attempt": record["attempt"], "worker": record["worker"], "timings_ms": _timings(record["timings"])}
                 for index, record in sorted(job.done.items())]
        return {
            "id": job.id, "url": base, "state": job.state.value, "kind": record.kind, "scene": record.scene,
            "executor": record.executor,
            "progress": {"done": len(job.done), "failed": len(record.errors), "total": job.total},
            "eta_s": job.eta_s(), "error": record.error, "cancel_requested": job.stop_reason == "cancel",
            "created_unix": record.created_unix, "started_unix": record.started_unix,
            "finished_unix": record.finished_unix,
            "results_url": f"{base}/results.zip",
            "items": items,
            "errors": _by_index(record.errors),
            "retried": _by_index(record.retried),
        }

    def item(self, job: Job, index: int) -> dict[str, Any]:
        if not 0 <= index < job.total:
            raise ApiError(404, f"job {job.id} has no item {index} (items 0 to {job.total - 1})")
        record = job.done.get(index)
        if record is None:
            raise ApiError(404, f"item {index} of job {job.id} is not finished (the job is {job.state})")
        return record


def _by_index(entries: dict[str, ItemError] | dict[str, Retry]) -> list[dict[str, Any]]:
    return [{"index": int(index), **entry.model_dump()} for index, entry in sorted(entries.items(), key=lambda p: int(p[0]))]


def _timings(timings: dict[str, Any]) -> dict[str, Any]:
    """An item's headline timings, ms: item (render + encode as the worker saw it), frame, encode."""
    return {name: timings[key] for name, key in (("item", "item_ms"), ("frame", "frame_ms"), ("encode", "encode_ms"))
            if key in timings}
