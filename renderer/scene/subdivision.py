"""Uniform subdivision of a mesh cage, vectorised: Catmull-Clark (any polygons -> quads) and Loop
(triangles -> triangles), with smooth interior rules, USD's default `edgeAndCorner` boundaries
(boundary edges become cubic B-splines, boundary vertices of one face stay put) and face-varying
data refined bilinearly. Each step is a sparse linear map (a Stencil) applied to points and primvars.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

REFINE_LEVEL = 2  # each level splits a Catmull-Clark n-gon into n quads (then 4), a Loop triangle into 4


class CannotRefine(Exception):
    """A cage the rules here do not cover (non-manifold edges, Loop on polygons); drawn as it is."""


@dataclass
class Stencil:
    """out[rows[i]] += weights[i] · values[cols[i]], `count` outputs."""

    rows: np.ndarray
    cols: np.ndarray
    weights: np.ndarray
    count: int

    def apply(self, values: np.ndarray) -> np.ndarray:
        out = np.zeros((self.count,) + values.shape[1:], np.float64)
        np.add.at(out, self.rows, self.weights.reshape((-1,) + (1,) * (values.ndim - 1)) * values[self.cols])
        return out


# (rows, columns, weights) of one rule, each an index array or a scalar that broadcasts against them
StencilPart = tuple[np.ndarray | int, np.ndarray | int, np.ndarray | float]


def _stencil(parts: list[StencilPart], count: int) -> Stencil:
    rows, cols, weights = (np.concatenate([np.broadcast_to(p[i], np.broadcast(*p).shape) for p in parts]) for i in range(3))
    return Stencil(rows.astype(np.int64), cols.astype(np.int64), weights.astype(np.float64), count)


@dataclass
class Step:
    """One level: refined faces and the maps from the cage's points, corners and faces to theirs.
    Points: face points first (`faces`, Catmull-Clark only), then `points` from [cage points; face points]."""

    counts: np.ndarray  # (F',) corners per refined face
    indices: np.ndarray  # (N',) refined point per refined corner
    parent_face: np.ndarray  # (F',) cage face of each refined face
    faces: Stencil  # cage points -> face points
    points: Stencil  # [cage points; face points] -> refined points
    corners: Stencil  # cage corners -> refined corners (face-varying, bilinear)

    def refine_points(self, values: np.ndarray) -> np.ndarray:
        return self.points.apply(np.concatenate([values, self.faces.apply(values)]))


def refine(counts: np.ndarray, indices: np.ndarray, point_count: int, scheme: str, levels: int,
           edge_only: bool = False) -> list[Step]:
    """`levels` steps of `scheme` ("catmullClark" | "loop"); CannotRefine for what they do not cover."""
    steps = []
    for _ in range(levels):
        step = _step(np.asarray(counts, np.int64), np.asarray(indices, np.int64), point_count, scheme, edge_only)
        steps.append(step)
        counts, indices, point_count = step.counts, step.indices, step.points.count
    return steps


def _step(counts: np.ndarray, indices: np.ndarray, point_count: int, scheme: str, edge_only: bool) -> Step:
    loop = scheme == "loop"
    if loop and (counts != 3).any():
        raise CannotRefine("loop on faces other than triangles")
    face_count, corner_count = counts.size, indices.size
    face_start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    corner_face = np.repeat(np.arange(face_count), counts)
    local = np.arange(corner_count) - face_start[corner_face]
    nxt = face_start[corner_face] + (local + 1) % counts[corner_face]
    prv = face_start[corner_face] + (local - 1) % counts[corner_face]
    # edges: corner c runs from indices[c] to indices[nxt[c]]
    ends = np.sort(np.stack([indices, indices[nxt]], axis=1), axis=1)
    edges, corner_edge = np.unique(ends, axis=0, return_inverse=True)
    corner_edge = corner_edge.reshape(-1)
    edge_faces = np.bincount(corner_edge, minlength=len(edges))
    if (edge_faces > 2).any():
        raise CannotRefine("non-manifold edges")
    boundary_edge = edge_faces == 1
    edge_count = len(edges)
    f0 = 0 if loop else face_count  # face points in the new point list: after the P vertex points
    e0 = point_count + f0  # edge points after them

    # face points (Catmull-Clark): centroids, 1/n each
    no_faces: StencilPart = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0))
    faces = _stencil([no_faces if loop else (corner_face, indices, 1.0 / counts[corner_face])], f0)

    # edge points: boundary midpoints; interior (v0 + v1 + fp0 + fp1)/4 (CC), 3/8 (v0 + v1) + 1/8 opposite (Loop)
    inner = ~boundary_edge[corner_edge]  # corners whose edge is interior, one per adjacent face
    rows = e0 + np.arange(edge_count)
    end_weight = np.where(boundary_edge, 0.5, 0.375 if loop else 0.25)
    parts: list[StencilPart] = [(rows, edges[:, 0], end_weight), (rows, edges[:, 1], end_weight)]
    if loop:
        parts.append((e0 + corner_edge[inner], indices[prv[inner]], 0.125))
    else:
        parts.append((e0 + corner_edge[inner], point_count + corner_face[inner], 0.25))

    # vertex points
    valence = np.bincount(edges.ravel(), minlength=point_count)  # edges at each point
    boundary_ends = edges[boundary_edge].ravel()
    boundary_valence = np.bincount(boundary_ends, minlength=point_count)
    face_valence = np.bincount(indices, minlength=point_count)
    interior = (boundary_valence == 0) & (valence > 0)
    n = np.maximum(valence, 1).astype(np.float64)
    if loop:
        beta = (0.625 - (0.375 + 0.25 * np.cos(2.0 * np.pi / n)) ** 2) / n  # Loop's weights
        self_weight, ring_weight, face_weight = 1.0 - n * beta, beta, None
    else:
        self_weight, ring_weight, face_weight = (n - 2.0) / n, 1.0 / n**2, 1.0 / n**2  # (F + 2R + (n-3)V)/n
    # boundary: 3/4 V + 1/8 (its two boundary neighbours); corners (one face, edgeAndCorner) and
    # non-manifold vertices stay put
    fixed = (boundary_valence > 2) | ((boundary_valence == 2) & (face_valence == 1) & (not edge_only))
    smooth_boundary = (boundary_valence == 2) & ~fixed
    ids = np.arange(point_count)
    self_w = np.where(interior, self_weight, np.where(smooth_boundary, 0.75, 1.0))
    parts.append((ids, ids, self_w))
    kept = point_count + np.arange(f0)  # face points carry over as they are
    parts.append((kept, kept, 1.0))
    for a, b in ((0, 1), (1, 0)):  # each edge's far end joins its near end's ring
        near, far = edges[:, a], edges[:, b]
        ring = interior[near]
        parts.append((near[ring], far[ring], np.broadcast_to(ring_weight, (point_count,))[near[ring]]))
        side = boundary_edge & smooth_boundary[near]
        parts.append((near[side], far[side], 0.125))
    if face_weight is not None:
        at = interior[indices]
        parts.append((indices[at], point_count + corner_face[at], face_weight[indices[at]]))
    points = _stencil(parts, e0 + edge_count)

    # refined faces: per corner c (v_c, e_c, [fp,] e_prev); Loop adds the middle (e_c0, e_c1, e_c2)
    v, e, ep = indices, e0 + corner_edge, e0 + corner_edge[prv]
    c = np.arange(corner_count)
    half = 0.5 * np.ones(corner_count)
    if loop:
        new = np.concatenate([np.stack([v, e, ep], axis=1).ravel(), e.reshape(-1, 3).ravel()])
        corner_parts: list[StencilPart] = [(3 * c, c, 1.0), (3 * c + 1, c, half), (3 * c + 1, nxt, half), (3 * c + 2, prv, half),
                        (3 * c + 2, c, half), (3 * corner_count + c, c, half), (3 * corner_count + c, nxt, half)]
        parent = np.concatenate([corner_face, np.arange(face_count)])
        return Step(np.full(parent.size, 3), new, parent, faces, points,
                    _stencil(corner_parts, 4 * corner_count))
    fp = point_count + corner_face
    new = np.stack([v, e, fp, ep], axis=1).ravel()
    # face-varying: the face corner is the face's mean corner: 1/n over every corner of the face
    member = np.repeat(c, counts[corner_face])  # each refined face-point corner ...
    of_face = face_start[corner_face][member] + (np.arange(member.size) - np.repeat(np.cumsum(counts[corner_face])
                                                                                   - counts[corner_face], counts[corner_face]))
    corner_parts = [(4 * c, c, 1.0), (4 * c + 1, c, half), (4 * c + 1, nxt, half),
                    (4 * member + 2, of_face, 1.0 / counts[corner_face][member]),
                    (4 * c + 3, prv, half), (4 * c + 3, c, half)]
    return Step(np.full(corner_count, 4), new, corner_face, faces, points, _stencil(corner_parts, 4 * corner_count))
