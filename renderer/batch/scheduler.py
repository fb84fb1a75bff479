"""Scheduling: a batch's chunks run on an executor's workers, each finished item committed once, the
unfinished items of a worker that died retried on a fresh one."""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from .spec import BatchSpec, ItemOutput, plan_chunks
from .store import ItemStore

MAX_ATTEMPTS = 3  # an item whose worker died this many times fails


class WorkerLost(Exception):
    """The worker (process, actor) running a chunk died or became unreachable."""


class Runner(Protocol):
    """One worker of an executor, running one chunk at a time."""

    name: str

    def stream(self, spec: BatchSpec, indices: list[int], stop: threading.Event, attempt: int) -> Iterator[ItemOutput]:
        """The chunk's ItemOutputs in order; WorkerLost when the worker dies."""

    def interrupt(self) -> None:
        """Stop now (called from another thread)."""

    def close(self) -> None: ...


class Executor(Protocol):
    name: str
    workers: int

    def runner(self, slot: int) -> Runner: ...

    def close(self) -> None: ...


Record = dict[str, Any]
OnItem = Callable[[Record], object]


@dataclass
class Chunk:
    indices: list[int]
    attempt: int = 1


@dataclass
class BatchReport:
    committed: dict[int, Record] = field(default_factory=dict)  # index → record, this run
    failed: dict[int, dict[str, str]] = field(default_factory=dict)  # index → error
    retried: dict[int, dict[str, Any]] = field(default_factory=dict)  # index → {"attempt", "reason"}
    duplicates: int = 0  # items rendered again after they were committed (must stay 0)
    stopped: bool = False
    elapsed_s: float = 0.0


class ChunkScheduler:
    """Runs a batch's chunks on `slots` workers (one thread each, a runner from `make_runner(slot)`),
    commits what they stream back, and puts the unfinished items of a worker that died back at the
    front of the queue as a new chunk on a fresh worker. `stop()`: no new item starts; what is
    committed stays."""

    def __init__(self, spec: BatchSpec, store: ItemStore, make_runner: Callable[[int], Runner], slots: int,
                 max_attempts: int = MAX_ATTEMPTS, on_item: OnItem | None = None,
                 on_retry: Callable[[list[int], int, str], object] | None = None,
                 on_failure: Callable[[int, dict[str, str]], object] | None = None):
        self.spec, self.store, self.make_runner, self.slots = spec, store, make_runner, slots
        self.max_attempts = max_attempts
        self.on_item = on_item or (lambda record: None)
        self.on_retry = on_retry or (lambda indices, attempt, reason: None)
        self.on_failure = on_failure or (lambda index, error: None)
        self.report = BatchReport()
        self._queue: deque[Chunk] = deque()
        self._busy = 0
        self._changed = threading.Condition()
        self._stop = threading.Event()
        self._runners: dict[int, Runner] = {}

    def run(self, chunks: list[list[int]], attempts: dict[int, int] | None = None) -> BatchReport:
        """Run until every chunk is done, failed or stopped. `attempts`: earlier tries per item."""
        started = time.monotonic()
        attempts = attempts or {}
        self._queue.extend(Chunk(c, 1 + max(attempts.get(i, 0) for i in c)) for c in chunks)
        slots = min(self.slots, len(chunks))
        if slots == 1:  # in this thread: an in-process engine stays on the thread that made it
            self._serve(0)
        threads = [threading.Thread(target=self._serve, args=(slot,), name=f"batch-slot-{slot}", daemon=True)
                   for slot in range(slots)] if slots > 1 else []
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        self.report.stopped = self._stop.is_set()
        self.report.elapsed_s = time.monotonic() - started
        return self.report

    def stop(self) -> None:
        self._stop.set()
        with self._changed:
            self._changed.notify_all()
            runners = list(self._runners.values())
        for runner in runners:
            runner.interrupt()

    def runners(self) -> dict[int, Runner]:
        """Slot → the runner working for it now."""
        with self._changed:
            return dict(self._runners)

    def _take(self) -> Chunk | None:
        with self._changed:
            while not self._queue and self._busy and not self._stop.is_set():
                self._changed.wait()
            if self._stop.is_set() or not self._queue:
                self._changed.notify_all()
                return None
            self._busy += 1
            return self._queue.popleft()

    def _serve(self, slot: int) -> None:
        runner: Runner | None = None
        try:
            while (chunk := self._take()) is not None:
                pending = list(chunk.indices)
                try:
                    if runner is None:
                        runner = self.make_runner(slot)
                        with self._changed:
                            self._runners[slot] = runner
                    for output in runner.stream(self.spec, chunk.indices, self._stop, chunk.attempt):
                        pending.remove(output.index)
                        self._settle(output, chunk.attempt, runner.name)
                except WorkerLost as lost:
                    with self._changed:
                        self._runners.pop(slot, None)
                    if runner is not None:
                        runner.close()
                    runner = None
                    if not self._stop.is_set():
                        self._requeue(pending, chunk.attempt + 1, str(lost))
                except Exception as error:  # a bug or an unreachable cluster: fail the chunk, keep the batch going
                    for index in pending:
                        self._fail(index, {"category": "internal", "message": f"{type(error).__name__}: {error}"})
                finally:
                    with self._changed:
                        self._busy -= 1
                        self._changed.notify_all()
        finally:
            with self._changed:
                self._runners.pop(slot, None)
            if runner is not None:
                runner.close()

    def _settle(self, output: ItemOutput, attempt: int, worker: str) -> None:
        if output.error is not None:
            self._fail(output.index, output.error)
            return
        record = output.record or self.store.commit(self.spec, output, worker=worker, attempt=attempt)
        if record is None:
            self.report.duplicates += 1
            return
        self.report.committed[output.index] = record
        self.on_item(record)

    def _fail(self, index: int, error: dict[str, str]) -> None:
        self.report.failed[index] = error
        self.on_failure(index, error)

    def _requeue(self, indices: list[int], attempt: int, reason: str) -> None:
        if not indices:
            return
        if attempt > self.max_attempts:
            for index in indices:
                self._fail(index, {"category": "worker_lost", "message": f"the worker died {self.max_attempts} times: {reason}"})
            return
        for index in indices:
            self.report.retried[index] = {"attempt": attempt, "reason": reason}
        self.on_retry(indices, attempt, reason)
        with self._changed:
            for part in reversed(plan_chunks(indices, 1)):
                self._queue.appendleft(Chunk(part, attempt))
            self._changed.notify_all()


def run_batch(spec: BatchSpec, out_dir: str | Path, executor: Executor, max_chunk: int | None = None,
              on_item: OnItem | None = None, on_start: Callable[[ChunkScheduler], None] | None = None) -> BatchReport:
    """Render every item of `spec` not yet committed in `out_dir` with `executor` (LocalExecutor,
    RayExecutor). `on_start(scheduler)` is called before the chunks start."""
    store = ItemStore(out_dir)
    todo = [index for index in range(spec.total) if store.read(index) is None]
    chunks = plan_chunks(todo, executor.workers, max_chunk)
    scheduler = ChunkScheduler(spec, store, executor.runner, executor.workers, on_item=on_item)
    if on_start is not None:
        on_start(scheduler)
    return scheduler.run(chunks)
