"""The render-worker pool: N spawned worker processes behind one bounded queue.

- submit() answers 429 (Retry-After) when `queue_size` requests already wait, 503 when no worker can
  take work (none starting or ready, or the pool drains), 504 when the request's deadline passes
  (counted from acceptance; a worker still busy with it is killed and replaced, since a GL render
  cannot be interrupted), 503 when the worker holding it dies.
- Each worker slot runs an asyncio task: start the process, wait for its warm-up, then take jobs one
  at a time. A dead worker (crash, SIGKILL) is noticed at once through its process sentinel, costs
  only the job it held, and is replaced; a worker that fails to start is retried with backoff.
- A client that disconnects abandons its job: a queued job is dropped; a running one may finish
  within a grace period as long as starting a worker takes, after which its worker is killed and
  replaced, so an abandoned long render holds the worker at most about twice a worker's start time.
- The server process never touches GL: it only pickles jobs and results through pipes
  (renderer/worker_protocol.py).
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

from renderer.worker_protocol import Evict, Request, WorkerGone, WorkerProcess

from .errors import ApiError
from .settings import Settings
from .worker import WorkerConfig, worker_main

log = logging.getLogger("service.pool")

MAX_START_BACKOFF_S = 30.0
DEFAULT_START_S = 2.0  # a worker's start time (spawn, context, shaders, warm-up) until one is measured


class ClientGone(ApiError):
    """The client disconnected before its answer was ready (logged as nginx's 499; nobody reads it)."""

    def __init__(self):
        super().__init__(499, "the client closed the connection", code="client_closed_request")


@dataclass(eq=False)
class Job:
    kind: str
    payload: dict
    request_id: str
    accepted_at: float  # time.monotonic()
    deadline_at: float
    future: asyncio.Future
    started_at: float | None = None
    slot: WorkerSlot | None = None

    @property
    def queue_wait_ms(self) -> float:
        return ((self.started_at or time.monotonic()) - self.accepted_at) * 1000.0


@dataclass(eq=False)
class WorkerSlot:
    index: int
    device: int | None
    state: str = "starting"  # starting | ready | busy | backoff | stopped
    worker: WorkerProcess | None = None
    exited: asyncio.Future | None = None  # resolves when the process ends
    pid: int | None = None
    gl_renderer: str | None = None
    gl_vendor: str | None = None
    starts: int = 0
    deaths: int = 0
    last_error: str | None = None
    job: Job | None = None
    start_s: float = DEFAULT_START_S  # how long the last start took
    resources: dict | None = None  # what the worker reported holding after its last job

    def describe(self) -> dict:
        return {"index": self.index, "state": self.state, "pid": self.pid, "device": self.device,
                "gl_renderer": self.gl_renderer, "restarts": max(self.starts - 1, 0), "deaths": self.deaths,
                "last_error": self.last_error, **(self.resources or {})}


@dataclass
class JobResult:
    value: dict
    queue_wait_ms: float
    worker_ms: float


class WorkerPool:
    def __init__(self, settings: Settings, on_worker_event=None):
        self.settings = settings
        self.slots = [WorkerSlot(index=i, device=settings.device_for_worker(i)) for i in range(settings.workers)]
        self._queue: deque[Job] = deque()
        self._queue_changed: asyncio.Condition | None = None
        self._tasks: list[asyncio.Task] = []
        self._executor = ThreadPoolExecutor(max_workers=settings.workers + 2, thread_name_prefix="worker-io")
        self._draining = False
        self._closing = False
        self._running_jobs = 0
        self._recent_job_s: deque[float] = deque(maxlen=32)
        self._on_worker_event = on_worker_event or (lambda event, slot: None)

    # ---- lifecycle -------------------------------------------------------------------------------

    async def start(self) -> None:
        self._queue_changed = asyncio.Condition()
        self._tasks = [asyncio.create_task(self._run_slot(slot), name=f"worker-slot-{slot.index}") for slot in self.slots]

    def begin_drain(self) -> None:
        """Refuse new work (503); queued and running jobs still finish."""
        self._draining = True

    @property
    def draining(self) -> bool:
        return self._draining

    async def wait_idle(self, timeout: float) -> bool:
        """Wait until no job is queued or running; False when `timeout` passed first."""
        give_up = time.monotonic() + timeout
        while self._queue or self._running_jobs:
            if time.monotonic() > give_up:
                return False
            await asyncio.sleep(0.05)
        return True

    async def close(self) -> None:
        """Drain (up to shutdown_timeout_s), then stop every worker."""
        self.begin_drain()
        if not await self.wait_idle(self.settings.shutdown_timeout_s):
            log.warning("shutdown: %d queued and %d running jobs abandoned", len(self._queue), self._running_jobs)
        self._closing = True
        for job in list(self._queue):
            self._fail(job, ApiError(503, "the server is shutting down", code="unavailable"))
        self._queue.clear()
        assert self._queue_changed is not None  # made by start()
        async with self._queue_changed:
            self._queue_changed.notify_all()
        for task in self._tasks:
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        await asyncio.get_running_loop().run_in_executor(self._executor, self._stop_all_processes)
        self._executor.shutdown(wait=False, cancel_futures=True)

    def _stop_all_processes(self) -> None:
        for slot in self.slots:
            if slot.worker is not None:
                slot.worker.stop()
        for slot in self.slots:
            if slot.worker is not None:
                slot.worker.end(grace_s=10)
            slot.state = "stopped"

    # ---- introspection ---------------------------------------------------------------------------

    @property
    def queue_depth(self) -> int:
        return len(self._queue)

    @property
    def workers_alive(self) -> int:
        return sum(1 for slot in self.slots if slot.state in ("ready", "busy"))

    @property
    def ready(self) -> bool:
        """Every worker has a context and rendered its warm-up frame, and the pool takes work."""
        return not self._draining and all(slot.state in ("ready", "busy") for slot in self.slots)

    def gl_identity(self) -> tuple[str | None, str | None]:
        for slot in self.slots:
            if slot.gl_renderer:
                return slot.gl_vendor, slot.gl_renderer
        return None, None

    def retry_after_s(self) -> int:
        """Seconds until a queue place is likely free: the waiting jobs' expected time over the workers."""
        typical_job_s = sorted(self._recent_job_s)[len(self._recent_job_s) // 2] if self._recent_job_s else 1.0
        return max(1, min(60, math.ceil(typical_job_s * (len(self._queue) + 1) / len(self.slots))))

    # ---- submitting work -------------------------------------------------------------------------

    async def submit(self, kind: str, payload: dict, request_id: str,
                     client_gone: asyncio.Future | None = None) -> JobResult:
        """Run a job in a worker. `client_gone` resolves when the client disconnects: the job is
        then abandoned (ClientGone)."""
        if self._draining:
            raise ApiError(503, "the server is shutting down", code="unavailable", headers={"Retry-After": "5"})
        if not any(slot.state in ("starting", "ready", "busy") for slot in self.slots):
            errors = "; ".join(sorted({slot.last_error for slot in self.slots if slot.last_error})) or "none started"
            raise ApiError(503, f"no render worker is ready ({errors})", code="unavailable",
                           headers={"Retry-After": str(self.retry_after_s())})
        if len(self._queue) >= self.settings.queue_size and not self._idle_worker_waiting():
            raise ApiError(429, f"the render queue is full ({self.settings.queue_size} waiting)",
                           headers={"Retry-After": str(self.retry_after_s())})
        now = time.monotonic()
        job = Job(kind, payload, request_id, now, now + self.settings.deadline_s,
                  asyncio.get_running_loop().create_future())
        assert self._queue_changed is not None  # made by start()
        async with self._queue_changed:
            self._queue.append(job)
            self._queue_changed.notify()
        try:
            value = await self._outcome(job, client_gone)
        except ClientGone:
            self._abandon(job)
            raise
        except TimeoutError:
            self._expire(job)
            raise ApiError(504, f"the render deadline of {self.settings.deadline_s:g} s passed "
                                f"({'in a worker' if job.started_at else 'while queued'})") from None
        except asyncio.CancelledError:
            if job in self._queue:  # the client went away before a worker took it
                self._queue.remove(job)
            raise
        assert job.started_at is not None  # a job with an outcome was taken by a worker
        worker_ms = (time.monotonic() - job.started_at) * 1000.0
        return JobResult(value, job.queue_wait_ms, worker_ms)

    async def _outcome(self, job: Job, client_gone: asyncio.Future | None):
        """The job's result; TimeoutError past the deadline, ClientGone when the client left first."""
        waiting = {job.future} | ({client_gone} if client_gone is not None else set())
        await asyncio.wait(waiting, timeout=job.deadline_at - time.monotonic(), return_when=asyncio.FIRST_COMPLETED)
        if job.future.done():
            return job.future.result()
        if client_gone is not None and client_gone.done():
            raise ClientGone()
        raise TimeoutError

    def _abandon(self, job: Job) -> None:
        """Drop a queued job; give a running one its worker's start time to finish, then replace the
        worker (a GL render cannot be interrupted, and waiting longer costs more than a restart)."""
        self._fail(job, ClientGone())
        if job in self._queue:
            self._queue.remove(job)
            return
        slot = job.slot
        if slot is not None and slot.job is job:
            asyncio.get_running_loop().call_later(slot.start_s, self._replace_if_still_running, slot, job)

    def _replace_if_still_running(self, slot: WorkerSlot, job: Job) -> None:
        if slot.job is job and slot.worker is not None:
            log.warning("worker %d still renders abandoned request %s after %.1f s; replacing it", slot.index,
                        job.request_id, slot.start_s)
            slot.worker.kill()

    def _idle_worker_waiting(self) -> bool:
        """A job may pass a full (or zero-size) queue when a worker is idle and about to take it."""
        idle = sum(1 for slot in self.slots if slot.state == "ready" and slot.job is None)
        return idle > len(self._queue)

    def broadcast_evict(self, scene_path: str) -> None:
        """Ask every live worker to drop a scene from its cache (after its current job)."""
        for slot in self.slots:
            if slot.worker is not None and slot.state in ("ready", "busy"):
                try:
                    slot.worker.send(Evict(scene_path))
                except WorkerGone:
                    pass

    def _expire(self, job: Job) -> None:
        if job in self._queue:
            self._queue.remove(job)
        elif job.slot is not None and job.slot.job is job and job.slot.worker is not None:
            log.warning("worker %d passed the deadline on request %s; replacing it", job.slot.index, job.request_id)
            job.slot.worker.kill()
        self._fail(job, ApiError(504, "deadline passed"))

    @staticmethod
    def _fail(job: Job, error: ApiError) -> None:
        if not job.future.done():
            job.future.set_exception(error)
            job.future.exception()  # the submitter may be gone: mark it retrieved

    # ---- worker slots ----------------------------------------------------------------------------

    async def _run_slot(self, slot: WorkerSlot) -> None:
        backoff = 1.0
        while not self._closing:
            try:
                worker = await self._start_worker(slot)
            except (WorkerGone, OSError) as error:
                slot.state, slot.last_error = "backoff", str(error)
                log.error("worker %d failed to start: %s (retrying in %.0f s)", slot.index, error, backoff)
                await asyncio.sleep(backoff)
                backoff = min(backoff * 2, MAX_START_BACKOFF_S)
                continue
            backoff = 1.0
            try:
                await self._serve(slot, worker)
            except Exception:  # a bug here must not cost the pool a worker slot
                log.exception("worker %d: slot failed; replacing the worker", slot.index)
                self._reap(slot)
            if not self._closing:
                slot.deaths += 1
                self._on_worker_event("died", slot)

    async def _start_worker(self, slot: WorkerSlot) -> WorkerProcess:
        slot.state, slot.job = "starting", None
        slot.starts += 1
        started = time.monotonic()
        loop = asyncio.get_running_loop()
        config = WorkerConfig(index=slot.index, device=slot.device, log_level=self.settings.log_level,
                              max_triangles=self.settings.max_triangles,
                              max_texture_size=self.settings.max_texture_size,
                              scene_cache_bytes=self.settings.scene_cache_bytes,
                              max_width=self.settings.max_width, max_height=self.settings.max_height,
                              disk_cache_dir=str(self.settings.data_dir / "cache") if self.settings.disk_cache_bytes else None,
                              disk_cache_bytes=self.settings.disk_cache_bytes)
        worker = WorkerProcess(worker_main, config, name=f"render-worker-{slot.index}")
        await loop.run_in_executor(self._executor, worker.start)
        slot.worker, slot.pid, slot.resources = worker, worker.pid, None
        slot.exited = loop.create_future()
        loop.add_reader(worker.process.sentinel, self._on_exit, slot, worker)
        try:
            ready = await loop.run_in_executor(self._executor, worker.ready, self.settings.worker_start_timeout_s)
        except WorkerGone:
            self._reap(slot)
            raise
        slot.gl_renderer, slot.gl_vendor, slot.last_error = ready.gl_renderer, ready.gl_vendor, None
        slot.start_s = time.monotonic() - started
        slot.state = "ready"
        log.info("worker %d ready: pid %d, %s, warm-up %.0f ms", slot.index, ready.pid, slot.gl_renderer,
                 ready.warm_up_ms)
        self._on_worker_event("ready", slot)
        return worker

    def _on_exit(self, slot: WorkerSlot, worker: WorkerProcess) -> None:
        asyncio.get_running_loop().remove_reader(worker.process.sentinel)
        if slot.worker is worker and slot.exited is not None and not slot.exited.done():
            slot.exited.set_result(worker.process.exitcode)

    def _reap(self, slot: WorkerSlot) -> str:
        """Make sure the slot's process is gone; returns how it ended."""
        worker = slot.worker
        if worker is None:
            return "not started"
        try:
            asyncio.get_running_loop().remove_reader(worker.process.sentinel)
        except (ValueError, OSError):
            pass
        slot.worker = None
        return worker.end()

    async def _next_job(self) -> Job | None:
        assert self._queue_changed is not None  # made by start()
        async with self._queue_changed:
            await self._queue_changed.wait_for(lambda: self._queue or self._closing)
            return self._queue.popleft() if self._queue else None

    async def _serve(self, slot: WorkerSlot, worker: WorkerProcess) -> None:
        """Take jobs until the worker dies or the pool closes. A job taken in the instant the worker
        died goes back to the front of the queue."""
        loop = asyncio.get_running_loop()
        while not self._closing:
            exited = slot.exited
            assert exited is not None  # made when the worker started
            taking = asyncio.ensure_future(self._next_job())
            await asyncio.wait({taking, exited}, return_when=asyncio.FIRST_COMPLETED)
            if exited.done():
                taking.cancel()
                job = await _result_or_none(taking)
                if job is not None:
                    self._queue.appendleft(job)
                how = self._reap(slot)
                slot.state, slot.last_error = "starting", f"worker exited while idle ({how})"
                log.error("worker %d exited while idle (%s); replacing it", slot.index, how)
                return
            job = taking.result()
            if job is None:
                return
            if job.future.done():  # expired or cancelled while queued
                continue
            await self._execute(slot, worker, job, loop)
            if slot.worker is None:  # died with the job
                return

    async def _execute(self, slot: WorkerSlot, worker: WorkerProcess, job: Job, loop: asyncio.AbstractEventLoop) -> None:
        job.started_at, job.slot = time.monotonic(), slot
        slot.job, slot.state = job, "busy"
        self._running_jobs += 1
        try:
            worker.send(Request(job.kind, job.payload))
            reply = await loop.run_in_executor(self._executor, worker.reply)
        except WorkerGone:
            how = self._reap(slot)
            slot.state, slot.last_error = "starting", f"worker died during request {job.request_id} ({how})"
            log.error("worker %d died during request %s (%s); replacing it", slot.index, job.request_id, how)
            self._fail(job, ApiError(503, f"the render worker died while handling this request ({how}); retry",
                                     code="worker_died", headers={"Retry-After": "1"}))
            return
        finally:
            self._running_jobs -= 1
            slot.job = None
        slot.resources = reply.resources
        self._recent_job_s.append(time.monotonic() - job.started_at)
        slot.state = "ready"
        if job.future.done():
            return
        if reply.error is None:
            job.future.set_result(reply.result)
        else:
            self._fail(job, ApiError.from_worker(reply.error["category"], reply.error["message"],
                                                 reply.error.get("problems")))


async def _result_or_none(task: asyncio.Future):
    try:
        return await task
    except asyncio.CancelledError:
        return None
