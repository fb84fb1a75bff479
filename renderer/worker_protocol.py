"""The protocol between a process and the render worker processes it spawns (the service's worker
pool, the local batch executor): typed messages, pickled over a duplex multiprocessing Pipe.

  worker → parent, once:  Ready(pid, gl_renderer, gl_vendor, warm_up_ms), or StartFailed(message)
                          when the worker could not open its engine (it exits after)
  parent → worker:        Request(kind, payload), one at a time; Evict(scene_path); Stop()
  worker → parent:        per Request, any number of Partial(value) (a batch chunk's items as they
                          finish), then one Reply(result, error, resources)

A request that fails is a Reply with `error` ({category, message, problems}) and the worker carries
on; an exception out of a worker's handler ends the worker. On the parent's side a worker that
exited, closed its end or gave no answer within a timeout is WorkerGone. The worker ends at Stop or
when the parent's end is gone (EOF, a broken pipe), after its current request, closing its engine.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    from .engine import RenderEngine

SPAWN = multiprocessing.get_context("spawn")


@dataclass(frozen=True)
class Ready:
    pid: int
    gl_renderer: str
    gl_vendor: str
    warm_up_ms: float  # opening the handler: the engine, its context and any warm-up


@dataclass(frozen=True)
class StartFailed:
    message: str


@dataclass(frozen=True)
class Request:
    kind: str
    payload: Any


@dataclass(frozen=True)
class Evict:
    """Drop a scene from the worker's cache (between requests)."""

    scene_path: str


@dataclass(frozen=True)
class Stop:
    """End the worker after its current request."""


@dataclass(frozen=True)
class Partial:
    value: Any


@dataclass(frozen=True)
class Reply:
    result: Any = None
    error: dict[str, Any] | None = None  # {category, message, problems}
    resources: dict[str, Any] | None = None  # what the worker holds after the request


Message = Ready | StartFailed | Request | Evict | Stop | Partial | Reply


class WorkerGone(Exception):
    """The worker process exited, closed its end of the pipe, or gave no answer in time."""


class Handler(Protocol):
    """What a worker process runs: its engine, and the answer to each request (`emit` sends a Partial)."""

    engine: RenderEngine

    def handle(self, request: Request, emit: Callable[[Any], None]) -> Reply: ...


def serve(conn: Connection, open_handler: Callable[[], Handler]) -> None:
    """A worker process's life: open its handler (StartFailed when that raises), Ready, then answer
    requests one at a time until Stop or the parent is gone; the engine is closed at the end."""
    os.environ.setdefault("EGL_PLATFORM", "surfaceless")
    started = time.perf_counter()
    try:
        handler = open_handler()
    except Exception as error:
        conn.send(StartFailed(f"{type(error).__name__}: {error}"))
        conn.close()
        return
    engine = handler.engine
    conn.send(Ready(os.getpid(), engine.gl_renderer, engine.gl_vendor, (time.perf_counter() - started) * 1000.0))
    try:
        while True:
            try:
                message = conn.recv()
            except EOFError:  # the parent is gone
                break
            if isinstance(message, Stop):
                break
            if isinstance(message, Evict):
                engine.evict(message.scene_path)
                continue
            conn.send(handler.handle(message, lambda value: conn.send(Partial(value))))
    except (BrokenPipeError, ConnectionResetError):
        pass
    finally:
        engine.close()


class WorkerProcess:
    """A spawned worker process (`target(conn, *args)`, which runs `serve`) and this process's end of
    its pipe. Blocking calls: run them off an event loop."""

    def __init__(self, target: Callable[..., None], *args: Any, name: str | None = None):
        self.conn, self._child_end = SPAWN.Pipe(duplex=True)
        self.process = SPAWN.Process(target=target, args=(self._child_end, *args), name=name, daemon=True)

    def start(self) -> None:
        self.process.start()
        self._child_end.close()  # only the child holds it now, so its death reads as EOF here

    @property
    def pid(self) -> int | None:
        return self.process.pid

    def send(self, message: Message) -> None:
        try:
            self.conn.send(message)
        except OSError as error:
            raise WorkerGone(f"connection closed ({type(error).__name__})") from None

    def receive(self, timeout: float | None = None) -> Message:
        """The next message; WorkerGone at EOF or after `timeout` seconds without one."""
        try:
            if timeout is not None and not self.conn.poll(timeout):
                raise WorkerGone(f"no answer within {timeout:g} s")
            message: Message = self.conn.recv()
        except WorkerGone:
            raise
        except Exception as error:  # EOF, a closed pipe, or a message cut short by the worker's death
            raise WorkerGone(f"connection closed ({type(error).__name__})") from None
        return message

    def ready(self, timeout: float | None = None) -> Ready:
        """The worker's Ready; WorkerGone when it failed to start, exited or took longer than `timeout`."""
        message = self.receive(timeout)
        if isinstance(message, Ready):
            return message
        raise WorkerGone(message.message if isinstance(message, StartFailed) else _unexpected(message, "Ready"))

    def reply(self) -> Reply:
        """The Reply to a request that sends no Partial."""
        message = self.receive()
        if isinstance(message, Reply):
            return message
        raise WorkerGone(_unexpected(message, "a Reply"))

    def stop(self) -> None:
        """Ask the worker to end after its current request (nothing when it is gone already)."""
        try:
            self.send(Stop())
        except WorkerGone:
            pass

    def kill(self) -> None:
        self.process.kill()

    def end(self, grace_s: float = 0.0) -> str:
        """Give the process `grace_s` seconds to exit, kill it if it has not, close the pipe; how it ended."""
        self.process.join(timeout=grace_s)
        if self.process.is_alive():
            self.process.kill()
        self.process.join(timeout=5)
        self.conn.close()
        code = self.process.exitcode
        if code is None:
            return "did not exit"
        return f"killed by {signal.Signals(-code).name}" if code < 0 else f"exit code {code}"


def _unexpected(message: Message, due: str) -> str:
    return f"the worker sent {type(message).__name__} where {due} was due"
