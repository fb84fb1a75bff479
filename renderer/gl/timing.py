"""Per-phase timing: CPU wall time (perf_counter) and GPU time (GL timer queries), in ms.

A phase may be split into parts, named `phase.part` (capture.shadow_maps, shade.opaque, …): the
parts of a phase are timed inside it, one after another, and cover it, so that the frame's time is
the sum of its phases and each split phase's time the sum of its parts up to the few Python lines
between them. GL allows one timer query at a time, so a split phase's GPU time is its parts' sum."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import AbstractContextManager, contextmanager, nullcontext

import moderngl

from .context import check_gl

RENDER_PHASES = ("load", "animate", "prepare", "capture", "shade", "readback")  # a frame's, timed by the engine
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
    """Accumulates phase and part times for one frame. A phase ends with ctx.finish() (its wall
    time includes its GPU work), so its timer query is read then, without a further stall, and
    goes back to the pool: a frame holds one query at a time however many parts it times."""

    def __init__(self, ctx: moderngl.Context | None, queries: QueryPool | None = None):
        self.ctx = ctx
        self.queries = queries
        self.cpu_ms: dict[str, float] = {}  # phases and parts (dotted names)
        self.gpu_ms: dict[str, float] = {}
        self._query_active = False

    @contextmanager
    def phase(self, name: str, gl_pass: bool = True, split: bool = False) -> Iterator[None]:
        """Time a phase or a part; with `gl_pass`, also its GPU time, and check GL errors after it.
        A `split` phase takes no query itself: its parts do, and its GPU time is theirs."""
        query = None
        if self.queries is not None and gl_pass and not split and not self._query_active:
            query = self.queries.take()
        start = time.perf_counter()
        if query is not None:
            self._query_active = True
            try:
                with query:
                    yield
            finally:
                self._query_active = False
        else:
            yield
        if gl_pass and self.ctx is not None:
            self.ctx.finish()
            check_gl(self.ctx, name)
        self.add(name, (time.perf_counter() - start) * 1e3)
        if query is not None:
            assert self.queries is not None  # the query came from this pool
            ms = query.elapsed / 1e6  # timer queries report ns
            for key in {name, name.split(".", 1)[0]}:  # a part counts towards its phase
                self.gpu_ms[key] = self.gpu_ms.get(key, 0.0) + ms
            self.queries.give_back(query)

    def add(self, name: str, ms: float) -> None:
        self.cpu_ms[name] = self.cpu_ms.get(name, 0.0) + ms

    def phases(self, names: tuple[str, ...] = RENDER_PHASES) -> dict[str, float]:
        """ms of each of `names` (0 for one not timed), rounded to µs."""
        return {name: round(self.cpu_ms.get(name, 0.0), 3) for name in names}

    def parts(self) -> dict[str, float]:
        """ms of each part (`phase.part`), rounded to µs."""
        return {name: round(ms, 3) for name, ms in self.cpu_ms.items() if "." in name}

    def finish(self) -> dict[str, float]:
        """GPU ms per phase and part."""
        return dict(self.gpu_ms)


def part(timer: PhaseTimer | None, name: str) -> AbstractContextManager[None]:
    """timer.phase(name), or nothing without a timer (captures outside a frame's clock)."""
    return timer.phase(name) if timer is not None else nullcontext()
