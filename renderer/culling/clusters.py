"""Triangle clusters for finer per-face culling in captures, built once per mesh.

A mesh's triangles are reordered so that clusters of at most CLUSTER_SIZE consecutive triangles
are compact in orientation and in space: sorted by an octahedral bin of the face normal
(NORMAL_BINS^2 bins), then by the Morton code of the centroid, and cut so that no cluster straddles
two bins. A smaller mesh is one cluster in its own order. Each cluster keeps a bounding sphere and
a normal cone (axis a, half-angle alpha, all in object space). From a capture position c a cluster with centre x and
radius r is wholly back-facing when, with v = x - c, d = |v|:
    angle(a, v) + alpha + asin(r / d) < 90 deg   <=>   a . v / d > sin(alpha + asin(r / d))
and then the rasteriser would cull all of it anyway (single-sided geometry only).

What it buys (bench/capture.py, llvmpipe): the clusters of every draw are culled together in numpy
and their surviving runs are submitted as one indirect multi-draw per object (culling.py), so a
finer split costs no extra draw calls. Meshes of MIN_CLUSTERED_TRIANGLES or more are clustered;
for the stress scene's probe a third of its 316k triangles is culled before the vertex shader
(back-facing cones and clusters outside every face), and nearly every surviving run reaches a
single face, which the `gs` strategy draws without its geometry shader. Cluster sizes
of 128, 256 and 512 triangles measured within noise of each other.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CLUSTER_SIZE = 256  # triangles per cluster
NORMAL_BINS = 8  # octahedral normal bins per axis (64 in all)
MIN_CLUSTERED_TRIANGLES = 2 * CLUSTER_SIZE  # smaller meshes are one cluster


@dataclass
class Clusters:
    """Clusters of a reordered index buffer (object space)."""

    first: np.ndarray  # (K,) first triangle
    count: np.ndarray  # (K,) triangles
    centre: np.ndarray  # (K, 3)
    radius: np.ndarray  # (K,)
    cone_axis: np.ndarray  # (K, 3) unit mean normal
    cone_angle: np.ndarray  # (K,) half-angle, radians (pi: no cone, never back-face culled)


def _morton_keys(points: np.ndarray) -> np.ndarray:
    """30-bit Morton code of points quantised to 1024 steps per axis of their bounding box."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    q = ((points - lo) / np.maximum(hi - lo, 1e-12) * 1023.0).astype(np.uint64)

    def spread(v: np.ndarray) -> np.ndarray:
        v = (v | (v << 16)) & 0x030000FF
        v = (v | (v << 8)) & 0x0300F00F
        v = (v | (v << 4)) & 0x030C30C3
        return (v | (v << 2)) & 0x09249249

    return spread(q[:, 0]) | (spread(q[:, 1]) << 1) | (spread(q[:, 2]) << 2)


def _normal_bins(unit: np.ndarray) -> np.ndarray:
    """Bin of each unit normal on an octahedral map quantised to NORMAL_BINS x NORMAL_BINS cells
    (cells span at most about 180 / NORMAL_BINS degrees, which bounds the clusters' cones)."""
    octahedral = unit[:, :2] / np.maximum(np.abs(unit).sum(axis=1), 1e-20)[:, None]
    lower = unit[:, 2] < 0
    folded = (1.0 - np.abs(octahedral[:, ::-1])) * np.where(octahedral >= 0, 1.0, -1.0)
    octahedral = np.where(lower[:, None], folded, octahedral)
    cells = np.clip(((octahedral + 1.0) * 0.5 * NORMAL_BINS).astype(np.int64), 0, NORMAL_BINS - 1)
    return cells[:, 0] * NORMAL_BINS + cells[:, 1]


def build_clusters(positions: np.ndarray, indices: np.ndarray) -> tuple[np.ndarray, Clusters]:
    """(reordered indices, clusters); a mesh below MIN_CLUSTERED_TRIANGLES keeps its order as one
    cluster."""
    triangles = np.asarray(indices, np.int64).reshape(-1, 3)
    corners = np.asarray(positions, np.float64)[triangles]  # (T, 3 corners, 3)
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    lengths = np.linalg.norm(normals, axis=1)
    unit = normals / np.maximum(lengths, 1e-20)[:, None]
    if triangles.shape[0] < MIN_CLUSTERED_TRIANGLES:
        first, count = np.zeros(1, np.int64), np.full(1, triangles.shape[0], np.int64)
    else:
        bins = _normal_bins(unit)
        order = np.lexsort((_morton_keys(corners.mean(axis=1)), bins))
        triangles, corners, unit, lengths, bins = triangles[order], corners[order], unit[order], lengths[order], bins[order]
        # clusters never straddle two normal bins: each bin's run is cut into CLUSTER_SIZE pieces
        bin_starts = np.flatnonzero(np.diff(bins, prepend=-1))
        bin_ends = np.append(bin_starts[1:], triangles.shape[0])
        first = np.concatenate([np.arange(a, b, CLUSTER_SIZE) for a, b in zip(bin_starts, bin_ends)])
        ends = np.concatenate([np.minimum(np.arange(a, b, CLUSTER_SIZE) + CLUSTER_SIZE, b) for a, b in zip(bin_starts, bin_ends)])
        count = ends - first
    k = first.size
    centre = np.zeros((k, 3))
    radius = np.zeros(k)
    axis = np.tile((0.0, 1.0, 0.0), (k, 1))
    angle = np.full(k, np.pi)
    filled = np.flatnonzero(count > 0)
    if filled.size:
        # per cluster at once (reduceat over each cluster's run of triangles, corners 3 per triangle)
        points = corners.reshape(-1, 3)
        starts = 3 * first[filled]
        centre[filled] = 0.5 * (np.minimum.reduceat(points, starts, axis=0) + np.maximum.reduceat(points, starts, axis=0))
        owner = np.repeat(np.arange(k), count)  # each triangle's cluster
        distances = np.linalg.norm(points - np.repeat(centre[owner], 3, axis=0), axis=1)
        radius[filled] = np.maximum.reduceat(distances, starts)
        valid = lengths > 0
        sums = np.add.reduceat(np.where(valid[:, None], unit, 0.0), first[filled], axis=0)
        norms = np.linalg.norm(sums, axis=1)
        has_normals = np.add.reduceat(valid.astype(np.int64), first[filled]) > 0
        cone = filled[has_normals & (norms >= 1e-9)]  # the others: no cone, never back-face culled
        axis[cone] = (sums / np.maximum(norms, 1e-300)[:, None])[has_normals & (norms >= 1e-9)]
        dots = np.where(valid, np.einsum("ij,ij->i", unit, axis[owner]), np.inf)
        lowest = np.minimum.reduceat(dots, first[filled])
        angle[cone] = np.arccos(np.clip(lowest[has_normals & (norms >= 1e-9)], -1.0, 1.0))
    clusters = Clusters(first.astype(np.int64), count.astype(np.int64), centre, radius, axis, angle)
    return triangles.astype(np.uint32), clusters
