"""Instanced drawing, shared by every pass that draws meshes (frame, shadow map, shadow cubes,
probe captures in all three strategies).

A pass's draws are put in an order where the draws that bind alike (one geometry at one level of
detail, one material and draw state, one set of probes: the instances of one prototype) stand
together, and each draw's object -> world and normal matrix become row `k` of one buffer, k its
index in that order: frames, six-pass captures and shadow maps read it as per-instance vertex
attributes (gpu_scene.py INSTANCE_ATTRIBUTES), layered captures as a shader storage buffer
(mesh_transform.vert `instances[row]`). A group of such
draws is then one GL call: an instanced draw of rows [first, first + n) in a frame, or one
indirect multi-draw whose commands name their rows in baseInstance in a capture (culling/plan.py).
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass
from typing import TypeVar

import moderngl
import numpy as np

from ..gl.constants import INSTANCE_BINDING
from ..scene.types import INSTANCE_ROW_FLOATS, DrawItem
from .draws import CaptureDraw, is_transparent
from .programs import DepthPrograms

T = TypeVar("T")


class StreamBuffer:
    """A GL buffer rewritten for each pass: grown by doubling, orphaned before each write."""

    def __init__(self, ctx: moderngl.Context, minimum: int = 4096):
        self.ctx = ctx
        self.minimum = minimum
        self.buffer: moderngl.Buffer | None = None

    def write(self, data: bytes) -> moderngl.Buffer:
        if self.buffer is None or self.buffer.size < len(data):
            if self.buffer is not None:
                self.buffer.release()
            self.buffer = self.ctx.buffer(reserve=max(1 << max(len(data) - 1, 0).bit_length(), self.minimum))
        else:
            self.buffer.orphan()
        self.buffer.write(data)
        return self.buffer

    def release(self) -> None:
        if self.buffer is not None:
            self.buffer.release()
            self.buffer = None


class InstanceRows(StreamBuffer):
    """The instance rows of one pass, bound at INSTANCE_BINDING."""

    def upload(self, items: Sequence[DrawItem]) -> None:
        rows = np.stack([item.instance_row for item in items]) if items else np.zeros((1, INSTANCE_ROW_FLOATS), np.float32)
        self.write(rows.tobytes()).bind_to_storage_buffer(INSTANCE_BINDING)


@dataclass(frozen=True)
class Group:
    """Draws [first, first + count) of a grouped list: they bind alike and draw as one call."""

    first: int
    count: int


def grouped(draws: list[T], key: Callable[[T], Hashable], transparent: Callable[[T], bool]) -> tuple[list[T], list[Group]]:
    """`draws` reordered so that opaque draws of one key stand together (groups in the order of
    their first draw, draws in their order within), transparent draws kept in their order (only
    neighbours of one key merge: blending needs back to front), and the groups. Deterministic, so
    every capture strategy draws one order."""
    opaque: dict[Hashable, list[T]] = {}
    blended: list[tuple[Hashable, list[T]]] = []
    for draw in draws:
        k = key(draw)
        if not transparent(draw):
            opaque.setdefault(k, []).append(draw)
        elif blended and blended[-1][0] == k:
            blended[-1][1].append(draw)
        else:
            blended.append((k, [draw]))
    ordered: list[T] = []
    groups = []
    for members in list(opaque.values()) + [members for _, members in blended]:
        groups.append(Group(len(ordered), len(members)))
        ordered += members
    return ordered, groups


def group_index(groups: list[Group]) -> np.ndarray:
    """(D,) the group of each draw of a grouped list."""
    return np.repeat(np.arange(len(groups)), [g.count for g in groups]).astype(np.int64)


def bind_key(draw: CaptureDraw) -> tuple:
    """What a shaded draw binds besides its instance row: geometry (at its level), material, draw
    state, probes and shadow inset (DrawItem materials are shared objects: FrameBuilder interns them)."""
    item = draw.item
    probes = tuple((p.cube.glo, p.influence is None) for p in draw.probes)
    return (id(draw.geometry), id(item.material), item.double_sided, item.mirrored, item.reflection_amount,
            probes, draw.shadow_inset)


def depth_key(draw: CaptureDraw, textures) -> tuple:
    """What a depth-only draw binds besides its instance row: its geometry (at its level) and, for
    a cutout (DepthPrograms), its material and vertex colours."""
    if DepthPrograms.variant(draw.item.material, textures) is None:
        return (id(draw.geometry),)
    return id(draw.geometry), id(draw.item.material), draw.geometry.has_colors


def group_shaded(draws: list[CaptureDraw], instancing: bool = True) -> tuple[list[CaptureDraw], list[Group]]:
    """grouped() by bind_key; without `instancing` one group per draw (one call each, the scheme
    before instancing, for benchmarks)."""
    if not instancing:
        return draws, [Group(k, 1) for k in range(len(draws))]
    return grouped(draws, bind_key, lambda d: is_transparent(d.item))


def instanced_commands(groups: list[Group], triangle_counts: Sequence[int]) -> np.ndarray:
    """(G, 5) uint32 DrawElementsIndirectCommands, one per group: all triangles of its geometry
    (`triangle_counts` per group), one instance per draw, baseInstance its first row."""
    commands = np.zeros((len(groups), 5), np.uint32)
    commands[:, 0] = 3 * np.asarray(triangle_counts, np.int64)
    commands[:, 1] = [g.count for g in groups]
    commands[:, 4] = [g.first for g in groups]
    return commands


@dataclass
class DrawCounts:
    """What a pass submitted: GL calls, instances (draws of one object) and triangles."""

    calls: int = 0
    instances: int = 0
    triangles: int = 0

    def add(self, instances: int, triangles: int) -> None:
        self.calls += 1
        self.instances += instances
        self.triangles += triangles
