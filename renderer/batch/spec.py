"""What a batch is: its time codes, its items and how they are named, and their grouping into chunks.

- Items. A `frames` batch has one item per time code: `frame_%04d.exr` (the index in the batch).
  A `bakes` batch has one item per (time, probe), index = time index · probes + probe index, in
  `<probe-name>/t<time>/` (the files and manifest.json of `bake`).
- Chunks. The items left to do are split into contiguous runs, at least one per worker and at
  most `max_chunk` items each. A chunk renders as one `render_sequence`: its first frame captures
  every probe whole and the update schedules count frames from there, so a batch rendered in one
  chunk equals `render --time A:B:STEP` frame for frame.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from ..errors import BadOption, TooLarge
from ..options import BakeOptions, RenderOptions

KINDS = ("frames", "bakes")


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

    def __post_init__(self) -> None:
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


def plan_chunks(indices: Iterable[int], workers: int, max_chunk: int | None = None) -> list[list[int]]:
    """Sorted item indices → contiguous chunks: k = max(workers, ⌈n / max_chunk⌉) (at most n) near-equal
    parts, the first n mod k one item longer; a part is cut again where the indices have a gap (items
    already done), since a chunk must be a contiguous run of the sequence."""
    ordered = sorted(indices)
    if workers < 1:
        raise BadOption(f"workers must be at least 1 (got {workers})")
    if max_chunk is not None and max_chunk < 1:
        raise BadOption(f"the chunk size limit must be at least 1 (got {max_chunk})")
    n = len(ordered)
    if n == 0:
        return []
    k = min(n, max(workers, math.ceil(n / max_chunk) if max_chunk else 1))
    base, longer = divmod(n, k)
    chunks: list[list[int]] = []
    start = 0
    for part in range(k):
        length = base + (1 if part < longer else 0)
        run = [ordered[start]]
        for index in ordered[start + 1:start + length]:
            if index != run[-1] + 1:
                chunks.append(run)
                run = []
            run.append(index)
        chunks.append(run)
        start += length
    return chunks


@dataclass
class ItemOutput:
    """One rendered item: its files (path relative to the batch folder → bytes) and timings, or
    the error that stopped it. `record` is set instead when the worker committed the item itself."""

    index: int
    files: dict[str, bytes] = field(default_factory=dict)
    timings: dict[str, Any] = field(default_factory=dict)
    error: dict[str, str] | None = None  # {"category", "message"}
    record: dict[str, Any] | None = None
