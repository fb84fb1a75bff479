"""Batch rendering: a frame sequence or a set of probe bakes, split into items (spec.py), items grouped
into contiguous chunks, chunks run by an executor (local.py, ray_executor.py) under a scheduler
(scheduler.py), each finished item committed exactly once (store.py). The CLI's `batch` and the
service's `/v1/jobs` use the names below."""

from .executors import EXECUTORS, make_executor
from .local import InProcessRunner, LocalExecutor, ProcessRunner
from .ray_executor import RayExecutor, ray_token_path
from .render import render_chunk, run_chunk_into
from .scheduler import MAX_ATTEMPTS, BatchReport, ChunkScheduler, Runner, WorkerLost, run_batch
from .spec import KINDS, BatchSpec, Item, ItemOutput, plan_chunks, probe_folders, time_codes, time_label
from .store import ItemStore

__all__ = ["EXECUTORS", "KINDS", "MAX_ATTEMPTS", "BatchReport", "BatchSpec", "ChunkScheduler", "InProcessRunner",
           "Item", "ItemOutput", "ItemStore", "LocalExecutor", "ProcessRunner", "RayExecutor", "Runner", "WorkerLost",
           "make_executor", "plan_chunks", "probe_folders", "ray_token_path", "render_chunk", "run_batch",
           "run_chunk_into", "time_codes", "time_label"]
