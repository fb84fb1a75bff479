"""The render worker process: owns one RenderEngine (and so the only GL context), answers jobs sent
by the server over a pipe, one at a time. Everything GL and every encode happens here.

Protocol (pickled tuples over a multiprocessing Pipe):
  worker → server once:  ("ready", {pid, gl_renderer, gl_vendor, warm_up_ms}) or ("failed", message)
  server → worker:       (kind, payload) with kind render | bake | batch | info | validate, or ("evict", path),
                         or ("stop", None)
  worker → server:       ("ok", result, resources) or ("error", {category, message, problems}, resources)
                         for each job; resources: {gl_objects, scene_cache_bytes, scenes_cached} after it
"""

from __future__ import annotations

import errno
import logging
import logging.config
import os
import signal
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

from .logs import log_config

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


class JobRunner:
    """Runs one job on the engine. The engine caches scenes (reloading a file that changed, dropping
    the least recently used past its byte budget); uploads are checked without being cached."""

    def __init__(self, engine, config: WorkerConfig):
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
        """Open an upload under the configured limits, confined to its folder; the stage is not kept
        (it lives in a staging folder until it is accepted)."""
        path = payload["scene_path"]
        try:
            return {"info": self.engine.info(path, asset_root=payload["asset_root"])}
        finally:
            self.engine.evict(path)

    def run(self, kind: str, payload: dict) -> tuple[str, dict]:
        from renderer.errors import RenderError

        handler = {"render": self.render, "bake": self.bake, "batch": self.batch, "info": self.info,
                   "validate": self.validate}.get(kind)
        if handler is None:
            return "error", {"category": "internal", "message": f"unknown job kind {kind!r}", "problems": []}
        try:
            return "ok", handler(payload)
        except RenderError as error:
            return "error", _error_fields(error)
        except OSError as error:
            if error.errno == errno.ENOSPC or (kind == "bake" and _nearly_full(payload["out_dir"])):
                return "error", {"category": "no_space", "message": f"no space left on the device: {error}", "problems": []}
            return "error", _unexpected(self.config.index, kind, error)
        except Exception as error:  # a renderer bug: reported, and the worker carries on
            return "error", _unexpected(self.config.index, kind, error)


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


def resources(engine) -> dict:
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


def worker_main(conn, config: WorkerConfig) -> None:
    """Entry point of a spawned worker process."""
    os.environ.setdefault("EGL_PLATFORM", "surfaceless")
    # Ctrl-C reaches the whole process group; the server decides when its workers stop.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    logging.config.dictConfig(log_config(config.log_level))
    started = time.perf_counter()
    try:
        from renderer.engine import RenderEngine

        engine = RenderEngine(device_index=config.device, scene_cache_bytes=config.scene_cache_bytes,
                              max_texture_size=config.max_texture_size, max_triangles=config.max_triangles)
        engine.warm_up()
        runner = JobRunner(engine, config)
    except Exception as error:
        conn.send(("failed", f"{type(error).__name__}: {error}"))
        conn.close()
        return
    conn.send(("ready", {"pid": os.getpid(), "gl_renderer": engine.gl_renderer, "gl_vendor": engine.gl_vendor,
                         "warm_up_ms": (time.perf_counter() - started) * 1000.0}))
    try:
        while True:
            try:
                kind, payload = conn.recv()
            except EOFError:  # the server is gone
                break
            if kind == "stop":
                break
            if kind == "evict":
                engine.evict(payload)
                continue
            conn.send((*runner.run(kind, payload), resources(engine)))
    except (BrokenPipeError, ConnectionResetError):
        pass
    finally:
        engine.close()
