"""UsdGeom.Mesh -> triangle arrays: fan triangulation, primvar expansion, normals.

Output layout: one vertex per USD point while every attribute is constant/vertex/varying; one
vertex per face corner as soon as any attribute is uniform or faceVarying, so that all attributes
share a single index buffer.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from pxr import UsdGeom

from .skinning import Skin
from .subdivision import REFINE_LEVEL, CannotRefine, Step, refine
from .types import MeshGeometry, SkinBinding, Warnings


class SkipGprim(Exception):
    """A gprim that cannot be drawn; the message is the warning reported for it."""


@dataclass
class GeometryArrays:
    positions: np.ndarray  # (V, 3) float32
    normals: np.ndarray  # (V, 3) float32, unit
    indices: np.ndarray  # (T, 3) uint32, counter-clockwise front faces
    uvs: np.ndarray | None = None  # (V, 2) float32
    colors: np.ndarray | None = None  # (V, 3) float32
    triangle_faces: np.ndarray | None = None  # (T,) the USD face of each triangle (meshes: GeomSubsets)
    segments: int = 0  # implicit round shapes: segments around the axis (shapes.py)
    revolution_radius: float = 0.0  # implicit round shapes: largest distance from the axis
    skin: SkinBinding | None = None  # skinned on the GPU: positions and normals are the rest pose's

    def to_geometry(self, key: str, version: int, triangles: np.ndarray | None = None) -> MeshGeometry:
        """`triangles`: a mask of the triangles to keep (a GeomSubset's faces), with only the vertices
        they use; all of them if None."""
        indices = self.indices
        vertices: slice | np.ndarray = slice(None)
        if triangles is not None:
            vertices, remapped = np.unique(self.indices[triangles], return_inverse=True)
            indices = remapped.reshape(-1, 3).astype(np.uint32)
        positions = self.positions[vertices]
        used = positions[indices.ravel()] if indices.size else positions
        return MeshGeometry(
            key=key,
            positions=positions,
            normals=self.normals[vertices],
            indices=indices,
            uvs=None if self.uvs is None else self.uvs[vertices],
            colors=None if self.colors is None else self.colors[vertices],
            version=version,
            bounds_min=used.min(axis=0).astype(np.float32),
            bounds_max=used.max(axis=0).astype(np.float32),
            segments=self.segments,
            revolution_radius=self.revolution_radius,
            skin=None if self.skin is None else replace(self.skin, vertex_points=self.skin.vertex_points[vertices]),
        )


@dataclass
class Topology:
    """Triangulated face-vertex topology. Corners are face-vertex slots (USD's faceVarying index)."""

    corner_point: np.ndarray  # (N,) point index of each corner
    corner_face: np.ndarray  # (N,) face index of each corner
    triangles: np.ndarray  # (T, 3) corner indices, counter-clockwise
    point_count: int
    face_count: int


@dataclass
class Primvar:
    values: np.ndarray  # flattened (indexed primvars expanded)
    interpolation: str  # constant | uniform | vertex | varying | faceVarying


def triangulate(counts, indices, point_count: int, holes=(), left_handed: bool = False) -> Topology:
    """Fan-triangulate polygons: face f with corners s..s+n-1 gives (s, s+k, s+k+1), k = 1..n-2.
    Faces with fewer than 3 corners, hole faces and triangles repeating a point are dropped;
    leftHanded meshes get their winding reversed."""
    counts = np.asarray(counts, dtype=np.int64).reshape(-1)
    corner_point = np.asarray(indices, dtype=np.int64).reshape(-1)
    if counts.size == 0 or corner_point.size == 0:
        raise SkipGprim("has no faces")
    if (counts < 0).any():
        raise SkipGprim("has negative faceVertexCounts")
    if int(counts.sum()) != corner_point.size:
        raise SkipGprim(f"faceVertexCounts sum to {int(counts.sum())} but there are {corner_point.size} faceVertexIndices")
    if corner_point.min() < 0 or corner_point.max() >= point_count:
        raise SkipGprim(f"faceVertexIndices reach {int(corner_point.max())} (or below 0) with {point_count} points")

    face_start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    tris_per_face = np.maximum(counts - 2, 0)
    hole_list = np.asarray(holes, dtype=np.int64).reshape(-1)
    hole_list = hole_list[(hole_list >= 0) & (hole_list < counts.size)]
    tris_per_face[hole_list] = 0
    face_of_tri = np.repeat(np.arange(counts.size), tris_per_face)
    first_tri_of_face = np.concatenate([[0], np.cumsum(tris_per_face)[:-1]])
    k = np.arange(face_of_tri.size) - first_tri_of_face[face_of_tri] + 1
    start = face_start[face_of_tri]
    triangles = np.stack([start, start + k, start + k + 1], axis=1)

    p = corner_point[triangles]
    distinct = (p[:, 0] != p[:, 1]) & (p[:, 1] != p[:, 2]) & (p[:, 0] != p[:, 2])
    triangles = triangles[distinct]
    if triangles.size == 0:
        raise SkipGprim("has no non-degenerate faces")
    if left_handed:
        triangles = triangles[:, [0, 2, 1]]
    return Topology(
        corner_point=corner_point,
        corner_face=np.repeat(np.arange(counts.size), counts),
        triangles=triangles,
        point_count=point_count,
        face_count=int(counts.size),
    )


def _expected_length(interpolation: str, topo: Topology) -> int:
    return {
        "constant": 1,
        "uniform": topo.face_count,
        "vertex": topo.point_count,
        "varying": topo.point_count,
        "faceVarying": topo.corner_point.size,
    }[interpolation]


def read_primvar(primvar: UsdGeom.Primvar, time, topo: Topology, warnings: Warnings, where: str) -> Primvar | None:
    """A primvar's values at `time`, indices applied, checked against the topology."""
    if not primvar or not primvar.HasValue():
        return None
    values = primvar.Get(time)
    if values is None or len(values) == 0:
        return None
    values = np.asarray(values, dtype=np.float64)
    name = primvar.GetPrimvarName()
    if primvar.IsIndexed():
        indices = np.asarray(primvar.GetIndices(time), dtype=np.int64)
        if indices.size and (indices.min() < 0 or indices.max() >= len(values)):
            warnings.add(where, _feature(name), f"primvar {name} has indices outside its {len(values)} values; ignored")
            return None
        values = values[indices]
    return _checked(values, primvar.GetInterpolation(), topo, warnings, where, name)


def _feature(name: str) -> str:
    """The warning feature of a primvar's problem: normals have their own."""
    return "normals" if name == "normals" else "primvar"


def _checked(values: np.ndarray, interpolation: str, topo: Topology, warnings: Warnings, where: str,
             name: str) -> Primvar | None:
    if interpolation not in ("constant", "uniform", "vertex", "varying", "faceVarying"):
        warnings.add(where, _feature(name), f"{name} has unknown interpolation {interpolation!r}; ignored")
        return None
    expected = _expected_length(interpolation, topo)
    if len(values) != expected:
        warnings.add(where, _feature(name), f"{name} has {len(values)} {interpolation} values, expected {expected}; ignored")
        return None
    if not np.isfinite(values).all():
        warnings.add(where, _feature(name), f"{name} has NaN or infinite values; ignored")
        return None
    return Primvar(values, interpolation)


def area_weighted_normals(points: np.ndarray, point_triangles: np.ndarray) -> np.ndarray:
    """Per-point normals: sum of the adjacent triangles' cross products (|cross| = 2·area), normalised."""
    a, b, c = (points[point_triangles[:, i]] for i in range(3))
    face_normals = np.cross(b - a, c - a)
    normals = np.zeros_like(points)
    for i in range(3):
        np.add.at(normals, point_triangles[:, i], face_normals)
    return normalized(normals)


def normalized(vectors: np.ndarray, fallback=(0.0, 1.0, 0.0)) -> np.ndarray:
    length = np.linalg.norm(vectors, axis=1, keepdims=True)
    safe = length[:, 0] > 1e-20
    out = np.tile(np.asarray(fallback, dtype=vectors.dtype), (len(vectors), 1))
    out[safe] = vectors[safe] / length[safe]
    return out


def _per_vertex(primvar: Primvar, topo: Topology, per_corner: bool) -> np.ndarray:
    """Values for each output vertex: a point (point layout) or a corner (corner layout)."""
    interp = primvar.interpolation
    if not per_corner:
        if interp == "constant":
            return np.repeat(primvar.values[:1], topo.point_count, axis=0)
        return primvar.values  # vertex / varying
    source = {
        "constant": np.zeros_like(topo.corner_point),
        "uniform": topo.corner_face,
        "vertex": topo.corner_point,
        "varying": topo.corner_point,
        "faceVarying": np.arange(topo.corner_point.size),
    }[interp]
    return primvar.values[source]


def read_normals(mesh: UsdGeom.Mesh, time, topo: Topology, warnings: Warnings, where: str) -> Primvar | None:
    """`primvars:normals` wins over the `normals` attribute (USD's rule); normals that are not three
    numbers each are ignored (computed normals are drawn)."""
    primvar = UsdGeom.PrimvarsAPI(mesh.GetPrim()).GetPrimvar("normals")
    if primvar and primvar.HasAuthoredValue():
        type_name = primvar.GetTypeName()
        normals = read_primvar(primvar, time, topo, warnings, where)
    else:
        attr = mesh.GetNormalsAttr()
        values = attr.Get(time) if attr.HasAuthoredValue() else None
        if values is None or len(values) == 0:
            return None
        type_name = attr.GetTypeName()
        normals = _checked(np.asarray(values, np.float64), mesh.GetNormalsInterpolation(), topo, warnings, where,
                           "normals")
    if normals is not None and normals.values.shape[1:] != (3,):
        warnings.add(where, "normals", f"normals of type {type_name} are not three numbers each; computed normals used")
        return None
    return normals


REFINED_SCHEMES = ("catmullClark", "loop")


def vertex_tangents(positions: np.ndarray, normals: np.ndarray, uvs: np.ndarray | None,
                    indices: np.ndarray) -> np.ndarray:
    """(V, 4) float32 tangents of st in the MikkTSpace manner: each triangle's unit dP/ds and dP/dt
    (from its edges e1, e2 and st deltas d1, d2: [dP/ds dP/dt] = [e1 e2] [d1 d2]^-1), summed at its
    corners weighted by its area, T Gram-Schmidt orthogonalised against N, and w = ±1 the sign of
    dot(cross(N, T), dP/dt), so that B = w cross(N, T). Vertices without st (or with degenerate st)
    get any unit T perpendicular to N and w = 1."""
    count = positions.shape[0]
    tangent_sum, bitangent_sum = np.zeros((count, 3)), np.zeros((count, 3))
    if uvs is not None and indices.size:
        p = positions.astype(np.float64)[indices]
        w = uvs.astype(np.float64)[indices]
        e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
        d1, d2 = w[:, 1] - w[:, 0], w[:, 2] - w[:, 0]
        det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
        inverse = np.divide(1.0, det, out=np.zeros_like(det), where=np.abs(det) > 1e-20)[:, None]
        area = 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1)[:, None]
        ds = normalized(inverse * (e1 * d2[:, 1:] - e2 * d1[:, 1:]), (0.0, 0.0, 0.0)) * area
        dt = normalized(inverse * (e2 * d1[:, :1] - e1 * d2[:, :1]), (0.0, 0.0, 0.0)) * area
        for corner in range(3):
            np.add.at(tangent_sum, indices[:, corner], ds)
            np.add.at(bitangent_sum, indices[:, corner], dt)
    n = normals.astype(np.float64)
    tangent = tangent_sum - n * np.sum(n * tangent_sum, axis=1, keepdims=True)
    # where st gives no tangent: the axis least along N, made perpendicular
    axis = np.eye(3)[np.argmin(np.abs(n), axis=1)]
    missing = np.linalg.norm(tangent, axis=1) < 1e-12
    tangent[missing] = (axis - n * np.sum(n * axis, axis=1, keepdims=True))[missing]
    tangent = normalized(tangent)
    sign = np.where(np.sum(np.cross(n, tangent) * bitangent_sum, axis=1) < 0.0, -1.0, 1.0)
    return np.hstack([tangent, sign[:, None]]).astype(np.float32)


def subdivision_scheme(mesh: UsdGeom.Mesh) -> str | None:
    """The scheme a mesh is refined with: an authored catmullClark or loop. An unauthored scheme
    (USD's fallback catmullClark) leaves the cage, as usdview's default complexity draws it (README)."""
    attr = mesh.GetSubdivisionSchemeAttr()
    scheme = attr.Get() if attr.HasAuthoredValue() else None
    return scheme if scheme in REFINED_SCHEMES else None


def _refined_primvar(primvar: Primvar | None, steps: list[Step]) -> Primvar | None:
    """A cage primvar on the refined mesh: vertex and varying by the scheme's rules, faceVarying
    bilinearly, uniform from the parent face, constant as it is."""
    if primvar is None:
        return None
    values = primvar.values
    for step in steps:
        if primvar.interpolation in ("vertex", "varying"):
            values = step.refine_points(values)
        elif primvar.interpolation == "faceVarying":
            values = step.corners.apply(values)
        elif primvar.interpolation == "uniform":
            values = values[step.parent_face]
    return Primvar(values, primvar.interpolation)


def _three(values: np.ndarray) -> np.ndarray | None:
    """(N, 3) from a primvar of 1 to 4 numbers each: a scalar in all three, the first three of
    four, zero after two; None for anything else."""
    values = values.reshape(len(values), -1)
    if values.shape[1] == 1:
        return np.repeat(values, 3, axis=1)
    if values.shape[1] in (2, 3, 4):
        return np.pad(values, ((0, 0), (0, 1)))[:, :3] if values.shape[1] == 2 else values[:, :3]
    return None


def build_mesh(mesh: UsdGeom.Mesh, time, uv_primvar: str, warnings: Warnings,
               color_primvar: str = "displayColor", skin: Skin | None = None) -> GeometryArrays:
    """Triangulated arrays of a Mesh at `time`, carrying `color_primvar` (the primvar a material
    reads, or displayColor) per vertex unless it is constant; raises SkipGprim when it cannot be
    drawn. A skinned mesh keeps its rest points and normals and carries its SkinBinding (skinning.py;
    skinned on the GPU at each time), unless it is refined: a catmullClark or loop mesh is refined
    REFINE_LEVEL times (subdivision.py) after its points are skinned in numpy, its normals computed
    from the refined points."""
    points = mesh.GetPointsAttr().Get(time)
    if points is None or len(points) == 0:
        raise SkipGprim("has no points")
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if not np.isfinite(points).all():
        raise SkipGprim("has NaN or infinite points")
    scheme = subdivision_scheme(mesh)
    binding = None
    if skin is not None and scheme is not None:
        points = skin.points(points, time, warnings)
    elif skin is not None:
        binding = skin.bind(points, time, warnings)
    holes = mesh.GetHoleIndicesAttr().Get(time) or []
    left_handed = mesh.GetOrientationAttr().Get(time) == UsdGeom.Tokens.leftHanded
    topo = triangulate(
        mesh.GetFaceVertexCountsAttr().Get(time) or [],
        mesh.GetFaceVertexIndicesAttr().Get(time) or [],
        len(points),
        holes=holes,
        left_handed=left_handed,
    )
    where = str(mesh.GetPath())
    primvars = UsdGeom.PrimvarsAPI(mesh.GetPrim())
    skinned_here = skin is not None and scheme is not None  # authored normals hold the rest pose
    normals = None if skinned_here else read_normals(mesh, time, topo, warnings, where)
    uvs = read_primvar(primvars.GetPrimvar(uv_primvar), time, topo, warnings, where)
    if uvs is None and uv_primvar != "st":
        uvs = read_primvar(primvars.GetPrimvar("st"), time, topo, warnings, where)
    if uvs is not None and uvs.values.shape[1:] != (2,):
        warnings.add(where, "primvar", f"primvar {uv_primvar} is not float2; ignored")
        uvs = None
    colors = read_primvar(primvars.FindPrimvarWithInheritance(color_primvar), time, topo, warnings, where)
    if colors is not None and colors.interpolation != "constant":
        three = _three(colors.values)
        colors = Primvar(three, colors.interpolation) if three is not None else None
    if colors is not None and colors.interpolation == "constant":
        colors = None  # a constant primvar is the material's value (materials.py)
    if scheme is not None:
        counts = np.bincount(topo.corner_face, minlength=topo.face_count)
        edge_only = mesh.GetInterpolateBoundaryAttr().Get(time) == UsdGeom.Tokens.edgeOnly
        try:
            steps = refine(counts, topo.corner_point, len(points), scheme, REFINE_LEVEL, edge_only)
        except CannotRefine:
            warnings.add(where, "subdivision", f"{scheme} drawn as its cage")
        else:
            hole = np.isin(np.arange(topo.face_count), np.asarray(holes, np.int64))
            for step in steps:
                points, hole = step.refine_points(points), hole[step.parent_face]
            topo = triangulate(steps[-1].counts, steps[-1].indices, len(points), np.flatnonzero(hole), left_handed)
            normals, uvs, colors = None, _refined_primvar(uvs, steps), _refined_primvar(colors, steps)

    attributes = [a for a in (normals, uvs, colors) if a is not None]
    per_corner = any(a.interpolation in ("uniform", "faceVarying") for a in attributes)
    point_triangles = topo.corner_point[topo.triangles]
    if per_corner:
        positions = points[topo.corner_point]
        indices = topo.triangles
    else:
        positions = points
        indices = point_triangles
    if normals is not None:
        vertex_normals = normalized(_per_vertex(normals, topo, per_corner))
    else:
        smooth = area_weighted_normals(points, point_triangles)
        vertex_normals = smooth[topo.corner_point] if per_corner else smooth
    if binding is not None:
        binding = replace(binding, point_triangles=point_triangles.astype(np.int32), authored_normals=normals is not None,
                          vertex_points=(topo.corner_point if per_corner else np.arange(len(points))).astype(np.int32))
    return GeometryArrays(
        positions=positions.astype(np.float32),
        normals=vertex_normals.astype(np.float32),
        indices=indices.astype(np.uint32),
        uvs=None if uvs is None else _per_vertex(uvs, topo, per_corner).astype(np.float32),
        colors=None if colors is None else _per_vertex(colors, topo, per_corner).astype(np.float32),
        triangle_faces=topo.corner_face[topo.triangles[:, 0]],
        skin=binding,
    )


def estimated_triangles(mesh: UsdGeom.Mesh, time) -> int:
    """The triangle count before building anything: Σ max(n − 2, 0) over faceVertexCounts; refined,
    2·Σn·4^(L−1) for catmullClark (level 1 makes n quads of an n-gon) and 4^L·Σ(n − 2) for loop."""
    counts = mesh.GetFaceVertexCountsAttr().Get(time)
    if counts is None:
        return 0
    counts = np.asarray(counts, dtype=np.int64)
    scheme = subdivision_scheme(mesh)
    if scheme == "catmullClark":
        return int(2 * counts.sum() * 4 ** (REFINE_LEVEL - 1))
    return int(np.maximum(counts - 2, 0).sum()) * (4**REFINE_LEVEL if scheme == "loop" else 1)

