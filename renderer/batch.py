"""Batch rendering: a frame sequence or a set of probe bakes, split into items, items grouped into
contiguous chunks, chunks run by an executor, each finished item committed exactly once.

- Items. A `frames` batch has one item per time code: `frame_%04d.exr` (the index in the batch).
  A `bakes` batch has one item per (time, probe), index = time index · probes + probe index, in
  `<probe-name>/t<time>/` (the files and manifest.json of `bake`).
- Chunks. The items left to do are split into contiguous runs, at least one per worker and at
  most `max_chunk` items each. A chunk renders as one `render_sequence`: its first frame captures
  every probe whole and the update schedules count frames from there, so a batch rendered in one
  chunk equals `render --time A:B:STEP` frame for frame.
- Commit. A finished item's files are written atomically (temporary name, then rename) into the
  output folder, then its record `.items/<index>.json` is created exclusively (a hard link, which
  fails when it exists): the record is the commit, so an item is committed once even when two
  workers raced to it, and a rerun or a restarted job skips every committed item.
- Executors. `local`: worker processes of this machine, one RenderEngine each (one worker: this
  process). `ray`: one Ray actor per worker (num_gpus=1 where the cluster has GPUs, else
  num_cpus=1), each owning one RenderEngine and its EGL context; an actor streams each finished
  item back as its encoded files (EXR bytes) through a Ray streaming generator and the driver
  commits it, so nodes need no shared folder. A worker or actor that dies costs only its
  unfinished items: they go back to the queue as a new chunk (attempt + 1) on a fresh worker.
- Ray token authentication (RAY_AUTH_MODE=token, Ray ≥ 2.52; the default for every cluster from 2.61):
  every node and the driver need the cluster's token, from $RAY_AUTH_TOKEN, else the file
  $RAY_AUTH_TOKEN_PATH names, else ~/.ray/auth_token. The ray executor's `token_file` sets
  RAY_AUTH_TOKEN_PATH for this process; actors take the token of the node they run on.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import os
import tempfile
import threading
import time
from collections import deque
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Iterator

from .errors import BadOption, RenderError, TooLarge
from .options import BakeOptions, RenderOptions

KINDS = ("frames", "bakes")
EXECUTORS = ("local", "ray")
RECORDS_DIR = ".items"
MAX_ATTEMPTS = 3  # an item whose worker died this many times fails
RAY_OBJECT_STORE_BYTES = 200_000_000  # a local Ray instance started by the driver: its object store
ACTOR_START_TIMEOUT_S = 300.0  # placing an actor and creating its RenderEngine
SPAWN = multiprocessing.get_context("spawn")


# ---------------------------------------------------------------------------- what a batch is


def time_codes(start: float, end: float, step: float, max_count: int | None = None, name: str = "time range") -> list[float]:
    """start, start + step, … up to and including end (within 1e-9 of a step's rounding)."""
    if not all(math.isfinite(v) for v in (start, end, step)):
        raise BadOption(f"{name} must be finite numbers (got {start}:{end}:{step})")
    if step <= 0:
        raise BadOption(f"{name} step must be positive (got {step:g})")
    if end < start:
        raise BadOption(f"{name} is empty: end {end:g} < start {start:g}")
    steps = (end - start) / step + 1e-9  # infinite when the span overflows a double
    if not math.isfinite(steps):
        raise TooLarge(f"{name} {start:g}:{end:g}:{step:g} has too many time codes")
    count = int(math.floor(steps)) + 1
    if max_count is not None and count > max_count:
        raise TooLarge(f"{name} has {count} time codes, more than the limit of {max_count}")
    return [start + k * step for k in range(count)]


def time_label(time_code: float) -> str:
    """A time code as a folder name part: 12 → "12", 0.5 → "0.5" (6 decimals at most)."""
    text = f"{time_code:.6f}".rstrip("0").rstrip(".")
    return "0" if text in ("", "-0") else text


def probe_folders(probes: list[str]) -> dict[str, str]:
    """Probe prim path → folder name: the prim's name, or the whole path with `/` → `_` where two
    probes share a name."""
    names = [path.rstrip("/").rsplit("/", 1)[-1] for path in probes]
    return {path: name if names.count(name) == 1 else path.strip("/").replace("/", "_")
            for path, name in zip(probes, names)}


def frame_name(index: int) -> str:
    return f"frame_{index:04d}.exr"


@dataclass(frozen=True)
class Item:
    index: int
    time: float
    probe: str | None  # bakes only
    path: str  # output path relative to the batch folder: a frame file or a bake folder


@dataclass(frozen=True)
class BatchSpec:
    """Everything a worker needs to render any item of the batch (picklable)."""

    kind: str
    scene_path: str
    times: tuple[float, ...]
    render: RenderOptions = field(default_factory=RenderOptions)  # frames
    bake: BakeOptions | None = None  # bakes: the options of every item but probe and time
    probes: tuple[str, ...] = ()
    asset_root: str | None = None

    def __post_init__(self):
        if self.kind not in KINDS:
            raise BadOption(f"kind must be one of {', '.join(KINDS)} (got {self.kind!r})")
        if not self.times:
            raise BadOption("a batch needs at least one time code")
        if self.kind == "bakes":
            if not self.probes:
                raise BadOption("a bakes batch needs at least one probe")
            if len(set(self.probes)) != len(self.probes):
                raise BadOption("a probe is listed twice")
            if len({time_label(t) for t in self.times}) != len(self.times):
                raise BadOption("two time codes of a bakes batch are closer than 1e-6")

    @property
    def total(self) -> int:
        return len(self.times) * (len(self.probes) if self.kind == "bakes" else 1)

    def item(self, index: int) -> Item:
        if not 0 <= index < self.total:
            raise BadOption(f"item {index} is outside the batch (0 to {self.total - 1})")
        if self.kind == "frames":
            return Item(index, self.times[index], None, frame_name(index))
        time_index, probe_index = divmod(index, len(self.probes))
        probe = self.probes[probe_index]
        time_code = self.times[time_index]
        return Item(index, time_code, probe, f"{probe_folders(list(self.probes))[probe]}/t{time_label(time_code)}")


def plan_chunks(indices, workers: int, max_chunk: int | None = None) -> list[list[int]]:
    """Sorted item indices → contiguous chunks: k = max(workers, ⌈n / max_chunk⌉) (at most n) near-equal
    parts, the first n mod k one item longer; a part is cut again where the indices have a gap (items
    already done), since a chunk must be a contiguous run of the sequence."""
    indices = sorted(indices)
    if workers < 1:
        raise BadOption(f"workers must be at least 1 (got {workers})")
    if max_chunk is not None and max_chunk < 1:
        raise BadOption(f"the chunk size limit must be at least 1 (got {max_chunk})")
    n = len(indices)
    if n == 0:
        return []
    k = min(n, max(workers, math.ceil(n / max_chunk) if max_chunk else 1))
    base, longer = divmod(n, k)
    chunks, start = [], 0
    for part in range(k):
        length = base + (1 if part < longer else 0)
        run = [indices[start]]
        for index in indices[start + 1:start + length]:
            if index != run[-1] + 1:
                chunks.append(run)
                run = []
            run.append(index)
        chunks.append(run)
        start += length
    return chunks


# ---------------------------------------------------------------------------- rendering items


@dataclass
class ItemOutput:
    """One rendered item: its files (path relative to the batch folder → bytes) and timings, or
    the error that stopped it. `record` is set instead when the worker committed the item itself."""

    index: int
    files: dict[str, bytes] = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    error: dict | None = None  # {"category", "message"}
    record: dict | None = None


def render_chunk(engine, spec: BatchSpec, indices: list[int], stop: Callable[[], bool] = lambda: False) -> Iterator[ItemOutput]:
    """Render a chunk's items in order, one ItemOutput each; `stop()` is asked before every item.
    A frames chunk is one render_sequence. A RenderError fails the item it happened on (and, in a
    frames chunk, the rest of the chunk with it)."""
    if spec.kind == "frames":
        yield from _frames_chunk(engine, spec, indices, stop)
    else:
        yield from _bakes_chunk(engine, spec, indices, stop)


def _frames_chunk(engine, spec: BatchSpec, indices: list[int], stop) -> Iterator[ItemOutput]:
    from .encode import encode_exr

    times = [spec.times[i] for i in indices]
    frames = engine.render_sequence(spec.scene_path, times, replace(spec.render), spec.asset_root)
    position = 0
    try:
        while position < len(indices) and not stop():
            started = time.perf_counter()
            result = next(frames)
            encode_start = time.perf_counter()
            attributes = {"probe:scene": Path(spec.scene_path).name, "probe:time": float(result.stats["time"]),
                          "probe:camera": result.stats["camera"], "probe:gl_renderer": engine.gl_renderer}
            data = encode_exr(result.image, attributes)
            encode_ms = (time.perf_counter() - encode_start) * 1e3
            index = indices[position]
            yield ItemOutput(index, {frame_name(index): data}, {
                "item_ms": round((time.perf_counter() - started) * 1e3, 3), "frame_ms": result.stats["frame_ms"],
                "encode_ms": round(encode_ms, 3), "phases_ms": {**result.stats["phases_ms"], "encode": round(encode_ms, 3)},
                "captured_faces": result.stats["captured_faces"]})
            position += 1
    except RenderError as error:
        failure = {"category": error.category, "message": error.message}
        for index in indices[position:]:
            yield ItemOutput(index, error=failure)
    finally:
        frames.close()


def _bakes_chunk(engine, spec: BatchSpec, indices: list[int], stop) -> Iterator[ItemOutput]:
    for index in indices:
        if stop():
            return
        item = spec.item(index)
        started = time.perf_counter()
        options = replace(spec.bake, probe=item.probe, position=None, time=item.time, render=replace(spec.bake.render))
        try:
            with tempfile.TemporaryDirectory(prefix="batch-bake-") as folder:
                manifest = engine.bake(spec.scene_path, options, Path(folder), spec.asset_root)
                files = {f"{item.path}/{name}": (Path(folder) / name).read_bytes() for name in manifest["files"]}
        except RenderError as error:
            yield ItemOutput(index, error={"category": error.category, "message": error.message})
            continue
        yield ItemOutput(index, files, {"item_ms": round((time.perf_counter() - started) * 1e3, 3),
                                        "phases_ms": manifest["phases_ms"]})


# ---------------------------------------------------------------------------- committing items


class ItemStore:
    """The committed items of a batch folder: item files, then `.items/<index>.json` (the commit)."""

    def __init__(self, folder):
        self.folder = Path(folder)
        (self.folder / RECORDS_DIR).mkdir(parents=True, exist_ok=True)

    def record_path(self, index: int) -> Path:
        return self.folder / RECORDS_DIR / f"{index:06d}.json"

    def read(self, index: int) -> dict | None:
        try:
            return json.loads(self.record_path(index).read_text())
        except FileNotFoundError:
            return None

    def committed(self) -> dict[int, dict]:
        records = {}
        for path in (self.folder / RECORDS_DIR).glob("[0-9]*.json"):
            record = json.loads(path.read_text())
            records[record["index"]] = record
        return records

    def commit(self, spec: BatchSpec, output: ItemOutput, **details) -> dict | None:
        """Write the item's files, then create its record; None (and nothing changed but identical
        files rewritten) when the item was committed already."""
        from .encode import atomic_target

        target = self.record_path(output.index)
        if target.exists():
            return None
        for name, data in output.files.items():
            path = self.folder / name
            path.parent.mkdir(parents=True, exist_ok=True)
            with atomic_target(path) as temporary, open(temporary, "wb") as out:
                out.write(data)
        item = spec.item(output.index)
        record = {"index": item.index, "time": item.time, "probe": item.probe, "path": item.path,
                  "files": sorted(output.files), "timings": output.timings, **details,
                  "finished_unix": round(time.time(), 3)}
        temporary = target.with_name(f".{target.name}.{os.getpid()}.{threading.get_ident()}")
        temporary.write_text(json.dumps(record, indent=1))
        try:
            os.link(temporary, target)  # exclusive: fails when another commit got there first
        except FileExistsError:
            return None
        finally:
            temporary.unlink()
        return record


# ---------------------------------------------------------------------------- workers


class WorkerLost(Exception):
    """The worker (process, actor) running a chunk died or became unreachable."""


class InProcessRunner:
    """Chunks rendered by a RenderEngine in this process."""

    def __init__(self, engine=None, device_index: int | None = None):
        """`engine`: a RenderEngine of this thread that the caller keeps (None: a new one on
        `device_index`, closed with the runner)."""
        self.owns_engine = engine is None
        if engine is None:
            from .engine import RenderEngine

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
    from .engine import RenderEngine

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


class RenderActor:
    """A Ray actor (see RayExecutor): one RenderEngine and its EGL context for the actor's life."""

    def __init__(self, device_index: int | None = None):
        os.environ.setdefault("EGL_PLATFORM", "surfaceless")
        from .engine import RenderEngine

        self.engine = RenderEngine(device_index)

    def identity(self) -> dict:
        import ray

        return {"pid": os.getpid(), "node": ray.get_runtime_context().get_node_id(), "gl_renderer": self.engine.gl_renderer}

    def render(self, spec: BatchSpec, indices: list[int]):
        yield from render_chunk(self.engine, spec, indices)


class RayRunner:
    """Chunks rendered by one Ray actor, each item streamed back as it finishes."""

    def __init__(self, actor_class, options: dict):
        import ray

        self.actor = actor_class.options(**options).remote()
        try:
            self.identity = ray.get(self.actor.identity.remote(), timeout=ACTOR_START_TIMEOUT_S)
        except (ray.exceptions.RayActorError, ray.exceptions.GetTimeoutError) as error:
            ray.kill(self.actor, no_restart=True)
            raise WorkerLost(f"a Ray actor did not start: {type(error).__name__}") from error
        self.name = f"ray node {self.identity['node'][:12]} pid {self.identity['pid']}"

    def stream(self, spec: BatchSpec, indices: list[int], stop: threading.Event, attempt: int) -> Iterator[ItemOutput]:
        import ray
        from ray.exceptions import ObjectLostError, RayActorError, WorkerCrashedError

        try:
            for ref in self.actor.render.options(num_returns="streaming").remote(spec, indices):
                yield ray.get(ref)
        except (RayActorError, WorkerCrashedError, ObjectLostError) as error:
            raise WorkerLost(f"{self.name} died: {type(error).__name__}") from error

    def interrupt(self) -> None:
        import ray

        ray.kill(self.actor, no_restart=True)

    def close(self) -> None:
        self.interrupt()


class LocalExecutor:
    """`workers` local worker processes (one: this process), one RenderEngine each."""

    name = "local"

    def __init__(self, workers: int = 1, device_index: int | None = None):
        if workers < 1:
            raise BadOption(f"workers must be at least 1 (got {workers})")
        self.workers = workers
        self.device_index = device_index

    def runner(self, slot: int):
        return InProcessRunner(device_index=self.device_index) if self.workers == 1 else ProcessRunner(self.device_index)

    def close(self) -> None:
        pass


def ray_token_path(path: str | Path) -> str:
    """The absolute path of a Ray token file, after checking that it can be read and is not blank
    (its contents never go into a message)."""
    try:
        token = Path(path).read_bytes()
    except OSError as error:
        raise BadOption(f"cannot read the Ray token file {path}: {error.strerror or error}") from None
    if not token.strip():
        raise BadOption(f"the Ray token file {path} is empty")
    return str(Path(path).resolve())


class RayExecutor:
    """Ray actors, one RenderEngine each, on the cluster at `address` (None: $RAY_ADDRESS, else a
    local Ray instance with `workers` CPUs and a small object store). `workers` None: one actor per
    GPU of the cluster, or per CPU where it has none (and never more). `node_ip`: this driver's address where it
    must not be the machine's default one (a test cluster on loopback addresses). `token_file`: the
    cluster's authentication token (None: Ray's own sources, see the module docstring); Ray reads it
    once per process, at its first connection."""

    name = "ray"

    def __init__(self, address: str | None = None, workers: int | None = None, node_ip: str | None = None,
                 token_file: str | Path | None = None):
        if token_file is not None:
            os.environ["RAY_AUTH_TOKEN_PATH"] = ray_token_path(token_file)
            os.environ.pop("RAY_AUTH_TOKEN", None)  # Ray prefers it to the file
        try:
            import ray
        except ImportError as error:
            raise BadOption(f"the ray executor needs Ray (pip install 'probe-render[ray]'): {error}") from None
        self._ray = ray
        address = address or os.environ.get("RAY_ADDRESS")
        if not ray.is_initialized():
            local = {} if address else {"num_cpus": workers or 1, "object_store_memory": RAY_OBJECT_STORE_BYTES,
                                        "include_dashboard": False}
            try:
                if node_ip:  # the driver's address on a cluster whose nodes run on this machine
                    local["_node_ip_address"] = node_ip
                ray.init(address=address, log_to_driver=False, configure_logging=False, **local)
            except (ConnectionError, RuntimeError, ValueError) as error:
                raise BadOption(f"cannot reach the Ray cluster at {address}: {error}") from None
        resources = ray.cluster_resources()
        gpus = int(resources.get("GPU", 0))
        self.actor_options = {"num_gpus": 1, "num_cpus": 0} if gpus else {"num_cpus": 1}
        self.actor_options["scheduling_strategy"] = "SPREAD"
        capacity = max(1, gpus or int(resources.get("CPU", 1)))  # actors the cluster can place now
        self.workers = min(workers or capacity, capacity)
        self._actor_class = ray.remote(max_restarts=0, max_task_retries=0)(RenderActor)

    def runner(self, slot: int) -> RayRunner:
        return RayRunner(self._actor_class, self.actor_options)

    def close(self) -> None:
        pass


def make_executor(name: str, workers: int | None = None, address: str | None = None,
                  token_file: str | Path | None = None):
    """`workers` None: the executor's default (local 1; ray one per GPU, else per CPU). `address` and
    `token_file`: ray only."""
    if workers is not None and workers < 1:
        raise BadOption(f"workers must be at least 1 (got {workers})")
    if name == "local":
        return LocalExecutor(workers or 1)
    if name == "ray":
        return RayExecutor(address, workers, token_file=token_file)
    raise BadOption(f"executor must be one of {', '.join(EXECUTORS)} (got {name!r})")


# ---------------------------------------------------------------------------- scheduling


@dataclass
class Chunk:
    indices: list[int]
    attempt: int = 1


@dataclass
class BatchReport:
    committed: dict[int, dict] = field(default_factory=dict)  # index → record, this run
    failed: dict[int, dict] = field(default_factory=dict)  # index → error
    retried: dict[int, dict] = field(default_factory=dict)  # index → {"attempt", "reason"}
    duplicates: int = 0  # items rendered again after they were committed (must stay 0)
    stopped: bool = False
    elapsed_s: float = 0.0


class ChunkScheduler:
    """Runs a batch's chunks on `slots` workers (one thread each, a runner from `make_runner(slot)`),
    commits what they stream back, and puts the unfinished items of a worker that died back at the
    front of the queue as a new chunk on a fresh worker. `stop()`: no new item starts; what is
    committed stays.

    A runner has `name`, `stream(spec, indices, stop, attempt)` → ItemOutputs in order (raising
    WorkerLost when its worker dies), `interrupt()` (stop now, from another thread) and `close()`."""

    def __init__(self, spec: BatchSpec, store: ItemStore, make_runner, slots: int, max_attempts: int = MAX_ATTEMPTS,
                 on_item=None, on_retry=None, on_failure=None):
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
        self._runners: dict[int, object] = {}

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

    def runners(self) -> dict[int, object]:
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
        runner = None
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

    def _fail(self, index: int, error: dict) -> None:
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


def run_batch(spec: BatchSpec, out_dir, executor, max_chunk: int | None = None, on_item=None,
              on_start=None) -> BatchReport:
    """Render every item of `spec` not yet committed in `out_dir` with `executor` (LocalExecutor,
    RayExecutor). `on_start(scheduler)` is called before the chunks start."""
    store = ItemStore(out_dir)
    todo = [index for index in range(spec.total) if store.read(index) is None]
    chunks = plan_chunks(todo, executor.workers, max_chunk)
    scheduler = ChunkScheduler(spec, store, executor.runner, executor.workers, on_item=on_item)
    if on_start is not None:
        on_start(scheduler)
    return scheduler.run(chunks)


def run_chunk_into(engine, payload: dict) -> dict:
    """A chunk run by a service render worker, which commits each item itself into the job's folder:
    payload {spec, indices, out_dir, attempt, worker, stop_file}. Stops before the next item when
    `stop_file` exists or the process that started this worker is gone."""
    spec, store = payload["spec"], ItemStore(payload["out_dir"])
    stop_file, parent = Path(payload["stop_file"]), os.getppid()
    failed = {}
    for output in render_chunk(engine, spec, payload["indices"], lambda: stop_file.exists() or os.getppid() != parent):
        if output.error is not None:
            failed[output.index] = output.error
        else:
            store.commit(spec, output, worker=f"{payload['worker']} pid {os.getpid()}", attempt=payload["attempt"])
    return {"failed": failed}

