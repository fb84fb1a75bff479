"""The local executor: worker processes of this machine, one RenderEngine each (one worker: this
process); a worker process streams each finished item back over the worker protocol."""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Iterator
from multiprocessing.connection import Connection
from typing import TYPE_CHECKING, Any

from ..errors import BadOption
from ..worker_protocol import Message, Partial, Reply, Request, WorkerGone, WorkerProcess, serve
from .render import render_chunk
from .scheduler import WorkerLost
from .spec import BatchSpec, ItemOutput

if TYPE_CHECKING:
    from ..engine import RenderEngine


class InProcessRunner:
    """Chunks rendered by a RenderEngine in this process."""

    def __init__(self, engine: RenderEngine | None = None, device_index: int | None = None):
        """`engine`: a RenderEngine of this thread that the caller keeps (None: a new one on
        `device_index`, closed with the runner)."""
        self.owns_engine = engine is None
        if engine is None:
            from ..engine import RenderEngine

            engine = RenderEngine(device_index)
        self.engine = engine
        self.name = f"local pid {os.getpid()}"

    def stream(self, spec: BatchSpec, indices: list[int], stop: threading.Event, attempt: int) -> Iterator[ItemOutput]:
        return render_chunk(self.engine, spec, indices, stop.is_set)

    def interrupt(self) -> None:
        """The stop event is asked before every item."""

    def close(self) -> None:
        if self.owns_engine:
            self.engine.close()


class ChunkHandler:
    """A local worker process's engine: a request (spec, indices) → one Partial per item."""

    def __init__(self, device_index: int | None):
        from ..engine import RenderEngine

        self.engine = RenderEngine(device_index)

    def handle(self, request: Request, emit: Callable[[Any], None]) -> Reply:
        spec, indices = request.payload
        for output in render_chunk(self.engine, spec, indices):
            emit(output)
        return Reply()


def _chunk_worker_main(conn: Connection, device_index: int | None) -> None:
    serve(conn, lambda: ChunkHandler(device_index))


class ProcessRunner:
    """Chunks rendered by a spawned worker process that streams each finished item back."""

    def __init__(self, device_index: int | None = None):
        self.worker = WorkerProcess(_chunk_worker_main, device_index)
        self.worker.start()
        self.name = f"local pid {self.worker.pid}"
        try:
            self.worker.ready()
        except WorkerGone as error:
            self.worker.end()
            raise WorkerLost(f"{self.name} did not start: {error}") from error

    def stream(self, spec: BatchSpec, indices: list[int], stop: threading.Event, attempt: int) -> Iterator[ItemOutput]:
        try:
            self.worker.send(Request("chunk", (spec, indices)))
        except WorkerGone as error:
            raise WorkerLost(f"{self.name} is gone") from error
        while isinstance(message := self._receive(), Partial):
            yield message.value

    def _receive(self) -> Message:
        try:
            return self.worker.receive()
        except WorkerGone as error:
            raise WorkerLost(f"{self.name} exited (exit code {self.worker.process.exitcode})") from error

    def interrupt(self) -> None:
        self.worker.kill()

    def close(self) -> None:
        self.worker.stop()
        self.worker.end(grace_s=10)


class LocalExecutor:
    """`workers` local worker processes (one: this process), one RenderEngine each."""

    name = "local"

    def __init__(self, workers: int = 1, device_index: int | None = None):
        if workers < 1:
            raise BadOption(f"workers must be at least 1 (got {workers})")
        self.workers = workers
        self.device_index = device_index

    def runner(self, slot: int) -> InProcessRunner | ProcessRunner:
        return InProcessRunner(device_index=self.device_index) if self.workers == 1 else ProcessRunner(self.device_index)

    def close(self) -> None:
        pass

