"""Per-face culling of one capture, vectorised over every cluster of every draw, and the indirect
draw commands it leaves.

Every mesh is split into clusters (clusters.py; a small mesh is one cluster), and the clusters of
a capture's draws are carried to world space once (ClusterTable). For a capture at p,
cluster k of draw d gets a face mask: bit f set when its world bounding sphere meets face f's
frustum (faces.py's planes), when draw d's own sphere does too, when face f is being captured, and
when the cluster is not wholly back-facing (single-sided, unmirrored draws of shaded captures).
Masks of consecutive clusters are merged into runs, and each run becomes one
glMultiDrawElementsIndirect command (count, instanceCount, firstIndex, baseVertex, baseInstance),
so a draw costs one GL call however finely it is culled:
  per face (six passes)  runs of the clusters whose mask has bit f, one call per (face, draw);
  layered (gs, instanced) runs of clusters with equal masks, baseInstance = the mask (read by the
                          shaders as gl_BaseInstanceARB) in its low MASK_BITS bits, instanceCount
                          = 1 (gs) or the number of faces in the mask (instanced), one call per
                          draw; for gs, one call per stretch of runs that reach one face or
                          several, since one-face runs skip the geometry shader.
Every command names its draw's instance row (shading/instances.py: the draw's index) in
baseInstance, above the mask in layered captures; draws of one group (instances of one prototype
that bind alike) share their calls. Commands keep the triangles' order, so every face sees its
triangles in one order whichever way they are submitted.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from ..cubemap.faces import Face, face_frustum_planes, spheres_visible
from .bounds import transform_rows, world_spheres

COMMAND_WORDS = 5  # uint32 per DrawElementsIndirectCommand
CONE_MARGIN = 1e-3  # radians added to every normal cone (rounding)
MASK_BITS = len(Face)  # baseInstance bits below a layered command's instance row (CUBE_FACES in GLSL)
FACE_BITS = 1 << np.arange(MASK_BITS)


@dataclass
class Call:
    """One glMultiDrawElementsIndirect: `count` commands from command `first`, `draw` the first
    draw among them (all of its group)."""

    draw: int
    first: int
    count: int
    face: int | None = None  # the face of a per-face pass, None for layered calls
    one_face: bool = False  # every command's mask holds a single face (split out for gs only: no GS)
    triangles: int = 0  # triangles submitted, instances counted


@dataclass
class CapturePlan:
    """The commands of one capture and the calls that submit them, in drawing order."""

    commands: np.ndarray  # (N, 5) uint32
    calls: list[Call]


@dataclass
class ClusterTable:
    """Every cluster of a list of draws in world space, in draw order then triangle order: what
    culling needs that does not depend on the capture position (built once for draws that do not
    move, and shared by every probe that captures them)."""

    draw: np.ndarray  # (K,) index of the cluster's draw
    first: np.ndarray  # (K,) first triangle
    count: np.ndarray  # (K,) triangles
    centres: np.ndarray  # (K, 3) world bounding spheres
    radii: np.ndarray  # (K,)
    axes: np.ndarray  # (K, 3) world normal-cone axes (any length)
    cone_angles: np.ndarray  # (K,) half-angles widened by the draw's anisotropy, radians
    culls_back: np.ndarray  # (K,) the draw is single-sided and unmirrored
    object_centres: np.ndarray  # (D, 3) the draws' world bounding spheres
    object_radii: np.ndarray  # (D,)


def cluster_table(models: np.ndarray, geometries: list, single_sided: np.ndarray) -> ClusterTable:
    """The table of draws with object-to-world `models` (D, 4, 4), `geometries` (GpuGeometry, with
    .clusters, .centre, .radius) and `single_sided` (D,) (back faces culled by the rasteriser)."""
    clusters = [g.clusters for g in geometries]
    draw = np.repeat(np.arange(len(clusters)), [c.first.size for c in clusters])
    centres, radii = world_spheres(models[draw], np.concatenate([c.centre for c in clusters]),
                                   np.concatenate([c.radius for c in clusters]))
    normal_axes, widening = normal_transforms(models)
    object_centres, object_radii = world_spheres(models, np.array([g.centre for g in geometries], np.float64),
                                                 np.array([g.radius for g in geometries], np.float64))
    culls_back = single_sided & (np.linalg.det(models[:, :3, :3]) > 0.0)
    return ClusterTable(
        draw=draw, first=np.concatenate([c.first for c in clusters]), count=np.concatenate([c.count for c in clusters]),
        centres=centres, radii=radii,
        axes=transform_rows(normal_axes[draw], np.concatenate([c.cone_axis for c in clusters])),  # a M^-1
        cone_angles=np.concatenate([c.cone_angle for c in clusters]) + widening[draw], culls_back=culls_back[draw],
        object_centres=object_centres, object_radii=object_radii)


def cluster_masks(table: ClusterTable, position, near: float, far: float, wanted: int, culling: bool, backface: bool):
    """(draw, first, count, mask) per cluster of `table` for a capture at `position`. Without
    `culling` every cluster gets `wanted`; without `backface` no cone test."""
    if not culling:
        return table.draw, table.first, table.count, np.full(table.draw.size, wanted, np.int64)
    planes = face_frustum_planes(position, near, far)
    object_masks = FACE_BITS @ spheres_visible(planes, table.object_centres, table.object_radii) & wanted  # (D,)
    masks = FACE_BITS @ spheres_visible(planes, table.centres, table.radii) & object_masks[table.draw]
    if backface:
        masks[table.culls_back & backfacing(table.centres, table.radii, table.axes, table.cone_angles, position)] = 0
    return table.draw, table.first, table.count, masks


def normal_transforms(models: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per model (D, 4, 4): the matrix that carries object-space normals as rows to world space,
    (M^-1)^T applied as n M^-1 (D, 3, 3), and the angle (radians) by which it may turn a normal
    cone beyond its axis, arccos(smallest / largest axis scale) (0 for a similarity)."""
    m3 = models[:, :3, :3]
    scales = np.linalg.norm(m3, axis=1)
    return np.linalg.inv(m3), np.arccos(np.clip(scales.min(axis=1) / scales.max(axis=1), -1.0, 1.0))


def backfacing(centres: np.ndarray, radii: np.ndarray, axes: np.ndarray, cone_angles: np.ndarray, position) -> np.ndarray:
    """(K,) True where a cluster (world bounding sphere centre x, radius r; world normal cone of
    axis a, any length, and half-angle alpha) is wholly back-facing from `position` p.
    With v = x - p, d = |v|, it is when angle(a, v) + alpha + asin(r / d) < 90 deg, i.e.
        a . v / (|a| d) > sin(alpha + asin(r / d)),
    alpha widened by CONE_MARGIN (rounding)."""
    v = centres - np.asarray(position, np.float64).reshape(3)
    d = np.sqrt(v[:, 0] ** 2 + v[:, 1] ** 2 + v[:, 2] ** 2)
    spread = cone_angles + CONE_MARGIN + np.arcsin(np.clip(radii / np.maximum(d, 1e-20), 0.0, 1.0))
    axis_lengths = np.sqrt(axes[:, 0] ** 2 + axes[:, 1] ** 2 + axes[:, 2] ** 2)
    facing = (axes[:, 0] * v[:, 0] + axes[:, 1] * v[:, 1] + axes[:, 2] * v[:, 2]) / np.maximum(axis_lengths * d, 1e-20)
    return (d > radii) & (spread < 0.5 * np.pi) & (facing > np.sin(np.minimum(spread, 0.5 * np.pi)))


def merge_runs(draw: np.ndarray, first: np.ndarray, count: np.ndarray, key: np.ndarray):
    """Consecutive clusters of one draw with contiguous triangles and equal keys as one run."""
    if draw.size == 0:
        return draw, first, count, key
    new = np.ones(draw.size, bool)
    new[1:] = (draw[1:] != draw[:-1]) | (key[1:] != key[:-1]) | (first[1:] != first[:-1] + count[:-1])
    starts = np.flatnonzero(new)
    return draw[starts], first[starts], np.add.reduceat(count, starts), key[starts]


def plan_capture(clustered, faces: Iterable[int], layered: bool, instanced: bool, split_one_face: bool = False,
                 groups: np.ndarray | None = None) -> CapturePlan:
    """Commands and calls for cluster_masks' output `clustered`, for six passes (`layered` False,
    face by face in `faces` order) or one layered pass (calls split where runs change between
    one face and several with `split_one_face`); `groups` (D,) the group of each draw (None: one
    each), one call per group."""
    draw, first, count, masks = clustered
    group_of = np.arange(int(draw.max()) + 1 if draw.size else 0) if groups is None else np.asarray(groups, np.int64)
    blocks: list[np.ndarray] = []
    calls: list[Call] = []
    total = 0

    def add(block_draw, block_first, block_count, instances, base_instance, face, one_face) -> None:
        nonlocal total
        block = np.empty((block_draw.size, COMMAND_WORDS), np.uint32)
        block[:, 0] = 3 * block_count
        block[:, 1] = instances
        block[:, 2] = 3 * block_first
        block[:, 3] = 0
        block[:, 4] = base_instance
        block_group = group_of[block_draw]
        new_call = np.ones(block_draw.size, bool)
        new_call[1:] = (block_group[1:] != block_group[:-1]) | (one_face[1:] != one_face[:-1])
        starts = np.flatnonzero(new_call)
        ends = np.append(starts[1:], block_draw.size)
        triangles = np.add.reduceat(block_count * instances, starts) if starts.size else starts
        calls.extend(Call(int(block_draw[s]), total + int(s), int(e - s), face, bool(one_face[s]), int(n))
                     for s, e, n in zip(starts, ends, triangles))
        blocks.append(block)
        total += block_draw.size

    if layered:
        keep = masks != 0
        run_draw, run_first, run_count, run_mask = merge_runs(draw[keep], first[keep], count[keep], masks[keep])
        faces_in_mask = ((run_mask[:, None] & FACE_BITS) != 0).sum(axis=1)
        one_face = (faces_in_mask == 1) if split_one_face else np.zeros(run_draw.size, bool)
        add(run_draw, run_first, run_count, faces_in_mask if instanced else 1, run_mask | (run_draw << MASK_BITS), None,
            one_face)
    else:
        for face in faces:
            keep = (masks & (1 << face)) != 0
            run_draw, run_first, run_count, _ = merge_runs(draw[keep], first[keep], count[keep], np.zeros(int(keep.sum()), np.int64))
            add(run_draw, run_first, run_count, 1, run_draw, face, np.zeros(run_draw.size, bool))
    commands = np.concatenate(blocks) if blocks else np.empty((0, COMMAND_WORDS), np.uint32)
    return CapturePlan(commands, calls)
