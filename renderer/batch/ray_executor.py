"""The ray executor: one Ray actor per worker (num_gpus=1 where the cluster has GPUs, else
num_cpus=1), each owning one RenderEngine and its EGL context; an actor streams each finished item
back as its encoded files (EXR bytes) through a Ray streaming generator and the driver commits it,
so nodes need no shared folder. An actor that dies costs only its unfinished items (scheduler.py).

Ray token authentication (RAY_AUTH_MODE=token, Ray ≥ 2.52; the default for every cluster from 2.61):
every node and the driver need the cluster's token, from $RAY_AUTH_TOKEN, else the file
$RAY_AUTH_TOKEN_PATH names, else ~/.ray/auth_token. The ray executor's `token_file` sets
RAY_AUTH_TOKEN_PATH for this process; actors take the token of the node they run on.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ..errors import BadOption
from .render import render_chunk
from .scheduler import WorkerLost
from .spec import BatchSpec, ItemOutput

RAY_OBJECT_STORE_BYTES = 200_000_000  # a local Ray instance started by the driver: its object store
ACTOR_START_TIMEOUT_S = 300.0  # placing an actor and creating its RenderEngine


class RenderActor:
    """A Ray actor (see RayExecutor): one RenderEngine and its EGL context for the actor's life."""

    def __init__(self, device_index: int | None = None):
        os.environ.setdefault("EGL_PLATFORM", "surfaceless")
        from ..engine import RenderEngine

        self.engine = RenderEngine(device_index)

    def identity(self) -> dict[str, Any]:
        import ray

        return {"pid": os.getpid(), "node": ray.get_runtime_context().get_node_id(), "gl_renderer": self.engine.gl_renderer}

    def render(self, spec: BatchSpec, indices: list[int]) -> Iterator[ItemOutput]:
        yield from render_chunk(self.engine, spec, indices)


class RayRunner:
    """Chunks rendered by one Ray actor, each item streamed back as it finishes."""

    def __init__(self, actor_class: Any, options: dict[str, Any]):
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
            local: dict[str, Any] = {} if address else {"num_cpus": workers or 1, "object_store_memory": RAY_OBJECT_STORE_BYTES,
                                        "include_dashboard": False}
            try:
                if node_ip:  # the driver's address on a cluster whose nodes run on this machine
                    local["_node_ip_address"] = node_ip
                ray.init(address=address, log_to_driver=False, configure_logging=False, **local)
            except (ConnectionError, RuntimeError, ValueError) as error:
                raise BadOption(f"cannot reach the Ray cluster at {address}: {error}") from None
        resources = ray.cluster_resources()
        gpus = int(resources.get("GPU", 0))
        self.actor_options: dict[str, Any] = {"num_gpus": 1, "num_cpus": 0} if gpus else {"num_cpus": 1}
        self.actor_options["scheduling_strategy"] = "SPREAD"
        capacity = max(1, gpus or int(resources.get("CPU", 1)))  # actors the cluster can place now
        self.workers = min(workers or capacity, capacity)
        self._actor_class = ray.remote(max_restarts=0, max_task_retries=0)(RenderActor)

    def runner(self, slot: int) -> RayRunner:
        return RayRunner(self._actor_class, self.actor_options)

    def close(self) -> None:
        pass

