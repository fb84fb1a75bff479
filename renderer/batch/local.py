"""The local executor: worker processes of this machine, one RenderEngine each (one worker: this
process); a worker process streams each finished item back over the worker protocol."""

from __future__ import annotations

import multiprocessing
import os
import threading
from collections.abc import Iterator

from ..errors import BadOption
from .render import render_chunk
from .scheduler import WorkerLost
from .spec import BatchSpec, ItemOutput

SPAWN = multiprocessing.get_context("spawn")


class InProcessRunner:
    """Chunks rendered by a RenderEngine in this process."""

    def __init__(self, engine=None, device_index: int | None = None):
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


def _process_worker_main(conn, device_index) -> None:
    """A local worker process: one RenderEngine; (spec, indices) in, ("item", ItemOutput)… ("done",) out."""
    os.environ.setdefault("EGL_PLATFORM", "surfaceless")
    from ..engine import RenderEngine

    engine = RenderEngine(device_index)
    conn.send(("ready", os.getpid()))
    try:
        while (message := conn.recv()) is not None:
            spec, indices = message
            for output in render_chunk(engine, spec, indices):
                conn.send(("item", output))
            conn.send(("done", None))
    except (EOFError, BrokenPipeError, ConnectionResetError):
        pass
    finally:
        engine.close()


class ProcessRunner:
    """Chunks rendered by a spawned worker process that streams each finished item back."""

    def __init__(self, device_index: int | None = None):
        self.conn, child_end = SPAWN.Pipe()
        self.process = SPAWN.Process(target=_process_worker_main, args=(child_end, device_index), daemon=True)
        self.process.start()
        child_end.close()
        self.name = f"local pid {self.process.pid}"
        self._receive()

    def _receive(self):
        try:
            return self.conn.recv()
        except (EOFError, OSError) as error:
            raise WorkerLost(f"{self.name} exited (exit code {self.process.exitcode})") from error

    def stream(self, spec: BatchSpec, indices: list[int], stop: threading.Event, attempt: int) -> Iterator[ItemOutput]:
        try:
            self.conn.send((spec, indices))
        except OSError as error:
            raise WorkerLost(f"{self.name} is gone") from error
        while (message := self._receive())[0] == "item":
            yield message[1]

    def interrupt(self) -> None:
        self.process.kill()

    def close(self) -> None:
        if self.process.is_alive():
            try:
                self.conn.send(None)
            except OSError:
                pass
            self.process.join(timeout=10)
        if self.process.is_alive():
            self.process.kill()
        self.process.join(timeout=5)
        self.conn.close()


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

