"""Rendering a chunk's items on a RenderEngine, one ItemOutput each."""

from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import RenderError
from .spec import BatchSpec, ItemOutput, frame_name
from .store import ItemStore

if TYPE_CHECKING:
    from ..engine import RenderEngine


def render_chunk(engine: RenderEngine, spec: BatchSpec, indices: list[int], stop: Callable[[], bool] = lambda: False) -> Iterator[ItemOutput]:
    """Render a chunk's items in order, one ItemOutput each; `stop()` is asked before every item.
    A frames chunk is one render_sequence. A RenderError fails the item it happened on (and, in a
    frames chunk, the rest of the chunk with it)."""
    if spec.kind == "frames":
        yield from _frames_chunk(engine, spec, indices, stop)
    else:
        yield from _bakes_chunk(engine, spec, indices, stop)


def _frames_chunk(engine: RenderEngine, spec: BatchSpec, indices: list[int], stop: Callable[[], bool]) -> Iterator[ItemOutput]:
    from ..encode import encode_frame

    times = [spec.times[i] for i in indices]
    frames = engine.render_sequence(spec.scene_path, times, replace(spec.render), spec.asset_root)
    position = 0
    try:
        while position < len(indices) and not stop():
            started = time.perf_counter()
            result = next(frames)
            attributes = {"probe:scene": Path(spec.scene_path).name, "probe:time": float(result.stats["time"]),
                          "probe:camera": result.stats["camera"], "probe:gl_renderer": engine.gl_renderer}
            data = encode_frame(result.image, result.stats, "exr", attributes=attributes)
            encode_ms = result.stats["phases_ms"]["encode"]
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


def _bakes_chunk(engine: RenderEngine, spec: BatchSpec, indices: list[int], stop: Callable[[], bool]) -> Iterator[ItemOutput]:
    for index in indices:
        if stop():
            return
        item = spec.item(index)
        started = time.perf_counter()
        assert spec.bake is not None  # a bakes batch has its bake options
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


def run_chunk_into(engine: RenderEngine, payload: dict[str, Any]) -> dict[str, Any]:
    """A chunk run by a service render worker, which commits each item itself into the job's folder:
    payload {spec, indices, out_dir, attempt, worker, stop_file}. Stops before the next item when
    `stop_file` exists or the process that started this worker is gone."""
    spec, store = payload["spec"], ItemStore(payload["out_dir"])
    stop_file, parent = Path(payload["stop_file"]), os.getppid()
    failed: dict[int, dict[str, str]] = {}
    for output in render_chunk(engine, spec, payload["indices"], lambda: stop_file.exists() or os.getppid() != parent):
        if output.error is not None:
            failed[output.index] = output.error
        else:
            store.commit(spec, output, worker=f"{payload['worker']} pid {os.getpid()}", attempt=payload["attempt"])
    return {"failed": failed}

