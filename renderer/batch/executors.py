"""Choosing an executor by name: `local` (local.py) or `ray` (ray_executor.py)."""

from __future__ import annotations

from pathlib import Path

from ..errors import BadOption
from .local import LocalExecutor
from .ray_executor import RayExecutor
from .scheduler import Executor

EXECUTORS = ("local", "ray")


def make_executor(name: str, workers: int | None = None, address: str | None = None,
                  token_file: str | Path | None = None) -> Executor:
    """`workers` None: the executor's default (local 1; ray one per GPU, else per CPU). `address` and
    `token_file`: ray only."""
    if workers is not None and workers < 1:
        raise BadOption(f"workers must be at least 1 (got {workers})")
    if name == "local":
        return LocalExecutor(workers or 1)
    if name == "ray":
        return RayExecutor(address, workers, token_file=token_file)
    raise BadOption(f"executor must be one of {', '.join(EXECUTORS)} (got {name!r})")

