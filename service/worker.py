"""The render worker process: owns one RenderEngine (and so the only GL context), answers jobs sent
by the server over renderer/worker_protocol.py, one at a time. Everything GL and every encode happens
here.

  Request(kind, payload)  kind render | bake | batch | info | validate
  Reply                   result, or error {category, message, problems}; resources {gl_objects,
                          scene_cache_bytes, scenes_cached} after every job
  Evict(scene_path)       drop the scene from the cache;  Stop(): exit
"""

from __future__ import annotations

import errno
import logging
import logging.config
import os
import signal
import traceback
from collections.abc import Callable
from dataclasses import dataclass, replace
from multiprocessing.connection import Connection
from pathlib import Path
from typing import TYPE_CHECKING, Any

from renderer.worker_protocol import Reply, Request, serve

from .logs import log_config

if TYPE_CHECKING:
    from renderer.engine import RenderEngine

log = logging.getLogger("service.worker")

NEARLY_FULL_BYTES = 16 * 1024 * 1024
METADATA_BYTES = 1024 * 1024
MIPMAPPED_LAYOUTS = ("cube", "latlong", "cross")  # single files that carry the mip chain as EXR MIP levels
DEFAULT_BAKE_SIZE = 256  # face size of a bake at a position without `size` (the engine's default)


@dataclass(frozen=True)
class WorkerConfig:
    index: int
    device: int | None
    log_level: str
    max_triangles: int
    max_texture_size: int
    scene_cache_bytes: int
    max_width: int
    max_height: int
    disk_cache_dir: str | None = None  # processed scenes kept for later workers (renderer/scene/cache.py)
    disk_cache_bytes: int = 0


class JobRunner:
    """Runs one job on the engine. The engine caches scenes (reloading a file that changed, dropping
    the least recently used past its byte budget); uploads are checked without being cached."""

    def __init__(self, engine: RenderEngine, config: WorkerConfig):
        from renderer.encode import encode_frame

        self.engine = engine
        self.config = config
        self._encode_frame = encode_frame

    def render(self, payload: dict) -> dict:
        options = payload["options"]
        result = self.engine.render(payload["scene_path"], options, asset_root=payload["asset_root"])
        attributes = {"probe:scene": payload["scene"], "probe:time": float(result.stats.get("time") or 0.0),
                      "probe:gl_renderer": self.engine.gl_renderer}
        body = self._encode_frame(result.image, result.stats, payload["format"], options.exposure, options.tonemap,
                                  attributes)
        return {"body": body, "stats": result.stats}

    def bake(self, payload: dict) -> dict:
        options = payload["options"]
        if options.mips and options.layout in MIPMAPPED_LAYOUTS:
            # refused before writing when it might not fit: OpenEXR's tiled MIP writer hangs on a full disk
            needed = bake_bytes_bound(options.size or self._probe_resolution(payload, options.probe), options.float32)
            free = _free_bytes(payload["out_dir"])
            if free is not None and free < needed:
                raise OSError(errno.ENOSPC, f"the bake needs up to {needed} bytes and {free} are free")
        manifest = self.engine.bake(payload["scene_path"], options, Path(payload["out_dir"]),
                                    asset_root=payload["asset_root"])
        return {"manifest": manifest}

    def _probe_resolution(self, payload: dict, probe: str | None) -> int:
        """The face size a bake without `size` gets: the probe's probe:resolution, 256 for a position."""
        if probe is not None:
            for entry in self.engine.info(payload["scene_path"], asset_root=payload["asset_root"])["probes"]:
                if entry["path"] == probe and entry.get("resolution"):
                    return int(entry["resolution"])
        return DEFAULT_BAKE_SIZE

    def batch(self, payload: dict) -> dict:
        """A chunk of a batch job: each finished item is committed into the job's folder here."""
        from renderer.batch import run_chunk_into

        return run_chunk_into(self.engine, payload)

    def info(self, payload: dict) -> dict:
        """Info for several scenes in one job; a scene that fails carries its error instead."""
        from renderer.errors import RenderError

        answers = []
        for scene in payload["scenes"]:
            try:
                answers.append({"key": scene["key"], "info": self.engine.info(scene["scene_path"], asset_root=scene["asset_root"])})
            except RenderError as error:
                answers.append({"key": scene["key"], "error": _error_fields(error)})
        return {"scenes": answers}

    def validate(self, payload: dict) -> dict:
        """Open an upload under the configured limits, confined to its folder and with every asset path
        naming a file; the stage is not kept
        (it lives in a staging folder until it is accepted)."""
        path = payload["scene_path"]
        try:
            self.engine.load(path, payload["asset_root"]).stage.require_assets()
            return {"info": self.engine.info(path, asset_root=payload["asset_root"])}
        finally:
            self.engine.evict(path)

    def handle(self, request: Request, emit: Callable[[Any], None]) -> Reply:
        """A job's answer, with what the worker holds after it."""
        return replace(self.run(request.kind, request.payload), resources=resources(self.engine))

    def run(self, kind: str, payload: dict[str, Any]) -> Reply:
        from renderer.errors import RenderError

        handler = {"render": self.render, "bake": self.bake, "batch": self.batch, "info": self.info,
                   "validate": self.validate}.get(kind)
        if handler is None:
            return Reply(error={"category": "internal", "message": f"unknown job kind {kind!r}", "problems": []})
        try:
            return Reply(result=handler(payload))
        except RenderError as error:
            return Reply(error=_error_fields(error))
        except OSError as error:
            if error.errno == errno.ENOSPC or (kind == "bake" and _nearly_full(payload["out_dir"])):
                return Reply(error={"category": "no_space", "message": f"no space left on the device: {error}", "problems": []})
            return Reply(error=_unexpected(self.config.index, kind, error))
        except Exception as error:  # a renderer bug: reported, and the worker carries on
            return Reply(error=_unexpected(self.config.index, kind, error))


def bake_bytes_bound(size: int, float32: bool) -> int:
    """An upper bound of what a bake with mips writes, uncompressed: the six RGBA faces and a layout
    file of up to twice their texels (the cross's 4×3 cells), mip levels adding a third, plus
    METADATA_BYTES for headers and the manifest."""
    faces = 6 * size * size * 4 * (4 if float32 else 2)
    return faces * 3 * 4 // 3 + METADATA_BYTES


def _free_bytes(folder: str) -> int | None:
    try:
        usage = os.statvfs(folder)
    except OSError:
        return None
    return usage.f_bavail * usage.f_frsize


def resources(engine: RenderEngine) -> dict[str, int]:
    """What the worker holds after a job: live GL objects (a glIs* scan, about 1 ms on llvmpipe) and
    the scene cache's GPU bytes and scene count, for /v1/stats and /readyz (leak checks)."""
    return {"gl_objects": engine.live_gl_objects(), "scene_cache_bytes": sum(s.nbytes for s in engine.scenes.values()),
            "scenes_cached": len(engine.scenes)}


def _nearly_full(folder: str) -> bool:
    """Image writers report a full disk as a plain write failure (no errno): call a failed write on a
    device with under NEARLY_FULL_BYTES left a full disk."""
    free = _free_bytes(folder)
    return free is not None and free < NEARLY_FULL_BYTES


def _unexpected(worker_index: int, kind: str, error: Exception) -> dict:
    log.error("worker %d: %s job failed:\n%s", worker_index, kind, traceback.format_exc())
    return {"category": "internal", "message": f"{type(error).__name__}: {error}", "problems": []}


def _error_fields(error) -> dict:
    return {"category": error.category, "message": error.message, "problems": list(error.problems)}


def open_runner(config: WorkerConfig) -> JobRunner:
    """A warmed-up engine under the configured limits, and its JobRunner."""
    from renderer.engine import RenderEngine

    engine = RenderEngine(device_index=config.device, scene_cache_bytes=config.scene_cache_bytes,
                          max_texture_size=config.max_texture_size, max_triangles=config.max_triangles,
                          max_width=config.max_width, max_height=config.max_height,
                          cache_dir=config.disk_cache_dir, cache_bytes=config.disk_cache_bytes)
    engine.warm_up()
    return JobRunner(engine, config)


def worker_main(conn: Connection, config: WorkerConfig) -> None:
    """Entry point of a spawned worker process."""
    # Ctrl-C reaches the whole process group; the server decides when its workers stop.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    logging.config.dictConfig(log_config(config.log_level))
    serve(conn, lambda: open_runner(config))
