"""Per-phase timing: CPU wall time (perf_counter) and GPU time (GL timer queries), in ms."""

from __future__ import annotations

import time
from contextlib import contextmanager

import moderngl

from .context import check_gl

RENDER_PHASES = ("load", "animate", "capture", "shade", "readback")  # a frame's, timed by the engine
FRAME_PHASES = RENDER_PHASES + ("encode",)  # and its encoding (encode.py encode_frame), in report order


class QueryPool:
    """Timer queries reused frame after frame (moderngl queries cannot be released one by one)."""

    def __init__(self, ctx: moderngl.Context):
        self.ctx = ctx
        self._free: list[moderngl.Query] = []

    def take(self) -> moderngl.Query:
        return self._free.pop() if self._free else self.ctx.query(time=True)

    def give_back(self, query: moderngl.Query) -> None:
        self._free.append(query)


class PhaseTimer:
    """Accumulates phase times for one frame. GPU queries are read after the frame, at `finish()`,
    so that reading them does not stall the pipeline between phases."""

    def __init__(self, ctx: moderngl.Context | None, queries: QueryPool | None = None):
        self.ctx = ctx
        self.queries = queries
        self.cpu_ms: dict[str, float] = {}
        self._queries: list[tuple[str, moderngl.Query]] = []

    @contextmanager
    def phase(self, name: str, gl_pass: bool = True):
        """Time a phase; with `gl_pass`, also its GPU time, and check GL errors after it."""
        query = self.queries.take() if (self.queries is not None and gl_pass) else None
        start = time.perf_counter()
        if query is not None:
            with query:
                yield
        else:
            yield
        if gl_pass and self.ctx is not None:
            self.ctx.finish()  # the phase's wall time includes its GPU work
            check_gl(self.ctx, name)
        self.add(name, (time.perf_counter() - start) * 1e3)
        if query is not None:
            self._queries.append((name, query))

    def add(self, name: str, ms: float) -> None:
        self.cpu_ms[name] = self.cpu_ms.get(name, 0.0) + ms

    def finish(self) -> dict[str, float]:
        """GPU ms per phase (timer queries report ns)."""
        gpu: dict[str, float] = {}
        for name, query in self._queries:
            gpu[name] = gpu.get(name, 0.0) + query.elapsed / 1e6
            assert self.queries is not None  # the queries came from this pool
            self.queries.give_back(query)
        self._queries.clear()
        return gpu
