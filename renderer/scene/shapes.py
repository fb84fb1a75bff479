"""Implicit gprims (Sphere, Cube, Cylinder, Cone, Capsule, Plane) tessellated into triangles.

Round shapes are surfaces of revolution ("lathes") built around a canonical +Z axis, then turned
onto the prim's `axis` by a cyclic permutation of coordinates (which keeps the winding). N
segments around, and rings at the same angular step 2 pi / N along a sphere's or a capsule's
arcs (N / 2 rings pole to pole). N = 128 keeps a mirror sphere's outline smooth at 1080p (a
segment of a 1000-pixel-wide sphere spans under 25 pixels and deviates < 0.04% of the radius);
round shapes are also built at the COARSER_SEGMENTS levels, for captures that see them small
(culling/lod.py).
"""

from __future__ import annotations

import math

import numpy as np

from .mesh import GeometryArrays, SkipGprim

SEGMENTS = 128  # around the axis, in frames
COARSER_SEGMENTS = (64, 32, 16)  # the coarser levels of round shapes

# canonical (a, b, c) with c on the axis -> world coordinates, cyclic so the winding is kept
_AXIS_PERMUTATION = {"X": [2, 0, 1], "Y": [1, 2, 0], "Z": [0, 1, 2]}


def _on_axis(part: GeometryArrays, axis: str) -> GeometryArrays:
    order = _AXIS_PERMUTATION[axis]
    part.positions = np.ascontiguousarray(part.positions[:, order])
    part.normals = np.ascontiguousarray(part.normals[:, order])
    return part


def _lathe(radius, height, normal_radial, normal_axial, segments: int) -> GeometryArrays:
    """Revolve a profile (radius_i, height_i) about +Z, listed so that it climbs the outside of
    the surface; normals come from the profile's (radial, axial) normal. u = θ/2π, v = i/(rings-1).
    Triangles of zero area (at a pole or a cap's centre) are dropped."""
    radius, height = np.asarray(radius, np.float64), np.asarray(height, np.float64)
    normal_radial, normal_axial = np.asarray(normal_radial, np.float64), np.asarray(normal_axial, np.float64)
    rings = radius.size
    theta = np.linspace(0.0, 2.0 * math.pi, segments + 1)
    cos, sin = np.cos(theta)[None, :], np.sin(theta)[None, :]
    cos[:, -1], sin[:, -1] = 1.0, 0.0  # the seam column repeats column 0 exactly
    positions = np.stack(np.broadcast_arrays(radius[:, None] * cos, radius[:, None] * sin, height[:, None]), -1)
    normals = np.stack(np.broadcast_arrays(normal_radial[:, None] * cos, normal_radial[:, None] * sin, normal_axial[:, None]), -1)
    u, v = np.meshgrid(theta / (2.0 * math.pi), np.linspace(0.0, 1.0, rings))
    uvs = np.stack([u, v], -1)

    grid = np.arange(rings * (segments + 1)).reshape(rings, segments + 1)
    a, b = grid[:-1, :-1], grid[:-1, 1:]  # ring i, columns j and j+1
    c, d = grid[1:, 1:], grid[1:, :-1]  # ring i+1, columns j+1 and j
    triangles = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    flat = positions.reshape(-1, 3)
    p0, p1, p2 = (flat[triangles[:, i]] for i in range(3))
    area2 = np.linalg.norm(np.cross(p1 - p0, p2 - p0), axis=1)
    triangles = triangles[area2 > 1e-12 * max(float(np.abs(flat).max()), 1e-30) ** 2]
    return GeometryArrays(
        positions=flat.astype(np.float32),
        normals=normals.reshape(-1, 3).astype(np.float32),
        indices=triangles.astype(np.uint32),
        uvs=uvs.reshape(-1, 2).astype(np.float32),
        segments=segments,
        revolution_radius=float(np.abs(radius).max()),
    )


def _join(parts: list[GeometryArrays]) -> GeometryArrays:
    offsets = np.cumsum([0] + [len(p.positions) for p in parts[:-1]])
    return GeometryArrays(
        positions=np.concatenate([p.positions for p in parts]),
        normals=np.concatenate([p.normals for p in parts]),
        indices=np.concatenate([p.indices + np.uint32(o) for p, o in zip(parts, offsets)]),
        uvs=np.concatenate([p.uvs for p in parts]),
        segments=max(p.segments for p in parts),
        revolution_radius=max(p.revolution_radius for p in parts),
    )


def _disk(radius: float, height: float, facing_up: bool, segments: int) -> GeometryArrays:
    """A cap: the profile runs centre -> rim at the bottom (normal -Z), rim -> centre on top (+Z)."""
    if facing_up:
        return _lathe([radius, 0.0], [height, height], [0.0, 0.0], [1.0, 1.0], segments)
    return _lathe([0.0, radius], [height, height], [0.0, 0.0], [-1.0, -1.0], segments)


def _frustum_side(bottom_radius: float, top_radius: float, height: float, segments: int) -> GeometryArrays:
    """Side of a cylinder/cone frustum from z = -h/2 to +h/2; normal ∝ (h, r_bottom − r_top)."""
    normal = np.array([height, bottom_radius - top_radius])
    normal /= np.linalg.norm(normal)
    return _lathe([bottom_radius, top_radius], [-height / 2, height / 2], [normal[0]] * 2, [normal[1]] * 2, segments)


def _hemisphere_arc(radius: float, centre: float, lower: bool, segments: int) -> GeometryArrays:
    """A half sphere about z = centre: the lower one climbs from the pole to the equator, in
    segments / 4 rings."""
    rings = segments // 4
    phi = np.linspace(-math.pi / 2, 0.0, rings + 1) if lower else np.linspace(0.0, math.pi / 2, rings + 1)
    return _lathe(radius * np.cos(phi), centre + radius * np.sin(phi), np.cos(phi), np.sin(phi), segments)


def sphere(radius: float, segments: int = SEGMENTS) -> GeometryArrays:
    phi = np.linspace(-math.pi / 2, math.pi / 2, segments // 2 + 1)
    return _on_axis(_lathe(radius * np.cos(phi), radius * np.sin(phi), np.cos(phi), np.sin(phi), segments), "Y")


def cylinder(bottom_radius: float, top_radius: float, height: float, axis: str, segments: int = SEGMENTS) -> GeometryArrays:
    parts = [_disk(bottom_radius, -height / 2, False, segments), _frustum_side(bottom_radius, top_radius, height, segments),
             _disk(top_radius, height / 2, True, segments)]
    return _on_axis(_join([p for p in parts if p.indices.size]), axis)


def cone(radius: float, height: float, axis: str, segments: int = SEGMENTS) -> GeometryArrays:
    """USD's cone: base at −height/2, apex at +height/2 on the axis."""
    return _on_axis(_join([_disk(radius, -height / 2, False, segments), _frustum_side(radius, 0.0, height, segments)]), axis)


def capsule(bottom_radius: float, top_radius: float, height: float, axis: str, segments: int = SEGMENTS) -> GeometryArrays:
    """A cylinder of length `height` between two half spheres (total extent ±(height/2 + r))."""
    parts = [
        _hemisphere_arc(bottom_radius, -height / 2, True, segments),
        _frustum_side(bottom_radius, top_radius, height, segments),
        _hemisphere_arc(top_radius, height / 2, False, segments),
    ]
    return _on_axis(_join([p for p in parts if p.indices.size]), axis)


def cube(size: float) -> GeometryArrays:
    """Six faces of an axis-aligned cube of edge `size`, 4 vertices each, flat normals."""
    h = size / 2
    positions: list[np.ndarray] = []
    normals: list[np.ndarray] = []
    uvs: list[tuple[int, int]] = []
    indices: list[tuple[int, int, int]] = []
    for axis in range(3):
        for sign in (1.0, -1.0):
            n = np.zeros(3)
            n[axis] = sign
            u_dir = np.zeros(3)
            u_dir[(axis + 1) % 3] = 1.0
            v_dir = np.cross(n, u_dir)  # u × v = n: counter-clockwise seen from outside
            base = len(positions)
            for cu, cv in ((0, 0), (1, 0), (1, 1), (0, 1)):
                positions.append(h * (n + (2 * cu - 1) * u_dir + (2 * cv - 1) * v_dir))
                normals.append(n)
                uvs.append((cu, cv))
            indices += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    return GeometryArrays(
        positions=np.array(positions, np.float32),
        normals=np.array(normals, np.float32),
        indices=np.array(indices, np.uint32),
        uvs=np.array(uvs, np.float32),
    )


# Plane: (width direction, length direction, normal) per axis, as USD's schema defines them
_PLANE_FRAMES = {"Z": (0, 1, 2), "Y": (0, 2, 1), "X": (2, 1, 0)}


def plane(width: float, length: float, axis: str) -> GeometryArrays:
    wi, li, ni = _PLANE_FRAMES[axis]
    u_dir, v_dir, n = np.eye(3)[wi], np.eye(3)[li], np.eye(3)[ni]
    corners = [(-1, -1), (1, -1), (1, 1), (-1, 1)]
    positions = np.array([cu * width / 2 * u_dir + cv * length / 2 * v_dir for cu, cv in corners], np.float32)
    indices = np.array([(0, 1, 2), (0, 2, 3)], np.uint32)
    if np.dot(np.cross(u_dir, v_dir), n) < 0:
        indices = indices[:, [0, 2, 1]]
    return GeometryArrays(
        positions=positions,
        normals=np.tile(n, (4, 1)).astype(np.float32),
        indices=indices,
        uvs=np.array([((cu + 1) / 2, (cv + 1) / 2) for cu, cv in corners], np.float32),
    )


def _size(value, name: str) -> float:
    value = float(value)
    if not math.isfinite(value) or value < 0:
        raise SkipGprim(f"has {name} {value}")
    return value


def build_shape_levels(prim, time) -> list[GeometryArrays]:
    """An implicit gprim tessellated with its attributes at `time`: for a round shape, at SEGMENTS
    and at each of COARSER_SEGMENTS (finest first); for a cube or a plane, once."""
    finest = build_shape(prim, time)
    if finest.revolution_radius <= 0.0:
        return [finest]
    return [finest] + [build_shape(prim, time, segments) for segments in COARSER_SEGMENTS]


def build_shape(prim, time, segments: int = SEGMENTS) -> GeometryArrays:
    """Tessellate an implicit gprim with its attributes at `time`, round ones with `segments`
    around their axis."""
    kind = prim.GetTypeName()

    def attr(name: str):
        return prim.GetAttribute(name).Get(time)

    axis = attr("axis") if prim.HasAttribute("axis") else "Z"
    if axis not in _AXIS_PERMUTATION:
        raise SkipGprim(f"has axis {axis!r}")
    if kind == "Sphere":
        shape = sphere(_size(attr("radius"), "radius"), segments)
    elif kind == "Cube":
        shape = cube(_size(attr("size"), "size"))
    elif kind in ("Cylinder", "Capsule"):
        radius = _size(attr("radius"), "radius")
        height = _size(attr("height"), "height")
        shape = (cylinder if kind == "Cylinder" else capsule)(radius, radius, height, axis, segments)
    elif kind in ("Cylinder_1", "Capsule_1"):
        bottom, top = _size(attr("radiusBottom"), "radiusBottom"), _size(attr("radiusTop"), "radiusTop")
        height = _size(attr("height"), "height")
        shape = (cylinder if kind == "Cylinder_1" else capsule)(bottom, top, height, axis, segments)
    elif kind == "Cone":
        shape = cone(_size(attr("radius"), "radius"), _size(attr("height"), "height"), axis, segments)
    elif kind == "Plane":
        shape = plane(_size(attr("width"), "width"), _size(attr("length"), "length"), axis)
    else:
        raise SkipGprim(f"is a {kind}, which is not rendered")
    if shape.indices.size == 0:
        raise SkipGprim("has zero size")
    return shape


