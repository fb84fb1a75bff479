"""Tiny USD scenes for the probe tests (mirror spheres, emissive panels, box rooms, authored probes)
and a pinhole camera model written out independently of the renderer, to predict pixels."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade

# dome_light and new_stage are re-exported: the probe tests call them as ps.dome_light, ps.new_stage.
from usd_builders import bind, dome_light as dome_light, new_stage as new_stage, preview_material


def emissive_material(stage: Usd.Stage, path: str, radiance) -> UsdShade.Material:
    """Black diffuse, no specular (ior 1: F0 = 0), emission = `radiance`: its pixels are exactly that radiance."""
    return preview_material(stage, path, diffuseColor=(0.0, 0.0, 0.0), emissiveColor=tuple(map(float, radiance)),
                            roughness=1.0, ior=1.0)


def mirror_material(stage: Usd.Stage, path: str, roughness: float = 0.0, color=(1.0, 1.0, 1.0)) -> UsdShade.Material:
    """A metal (metallic 1) reflecting `color` (F0 = diffuseColor)."""
    return preview_material(stage, path, diffuseColor=tuple(map(float, color)), metallic=1.0, roughness=roughness)


def sphere(stage: Usd.Stage, path: str, centre, radius: float, material: UsdShade.Material | None = None) -> UsdGeom.Sphere:
    prim = UsdGeom.Sphere.Define(stage, path)
    prim.CreateRadiusAttr(float(radius))
    prim.CreateExtentAttr([Gf.Vec3f(-radius), Gf.Vec3f(radius)])
    prim.AddTranslateOp().Set(Gf.Vec3d(*map(float, centre)))
    if material is not None:
        bind(prim, material)
    return prim


def panel(stage: Usd.Stage, path: str, centre, normal, up, half_width: float, half_height: float,
          material: UsdShade.Material | None = None, double_sided: bool = False) -> UsdGeom.Mesh:
    """A rectangle facing unit `normal` (counter-clockwise seen from that side); seen from the front,
    right = up x normal."""
    normal = np.asarray(normal, np.float64) / np.linalg.norm(normal)
    right = np.cross(up, normal)
    right /= np.linalg.norm(right)
    true_up = np.cross(normal, right)
    c = np.asarray(centre, np.float64)
    corners = [c + sx * half_width * right + sy * half_height * true_up for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr([Gf.Vec3f(*map(float, p)) for p in corners])
    mesh.CreateFaceVertexCountsAttr([4])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    if double_sided:
        mesh.CreateDoubleSidedAttr(True)
    if material is not None:
        bind(mesh, material)
    return mesh


# The six walls of an axis-aligned room, seen from inside: name -> (axis, side), side -1 = the min face.
ROOM_WALLS = {"WallNegX": (0, -1), "WallPosX": (0, 1), "Floor": (1, -1), "Ceiling": (1, 1), "WallNegZ": (2, -1),
              "WallPosZ": (2, 1)}


def box_room(stage: Usd.Stage, root: str, lo, hi, radiance: dict) -> None:
    """Six single-sided inward-facing emissive walls of the box lo..hi; radiance per ROOM_WALLS name."""
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    UsdGeom.Xform.Define(stage, root)
    for name, (axis, side) in ROOM_WALLS.items():
        normal = np.zeros(3)
        normal[axis] = -side
        up = np.array([0.0, 0.0, 1.0]) if axis == 1 else np.array([0.0, 1.0, 0.0])
        others = [k for k in range(3) if k != axis]
        wall_centre = centre.copy()
        wall_centre[axis] = hi[axis] if side > 0 else lo[axis]
        right = np.cross(up, normal)
        half_width = float(half[int(np.argmax(np.abs(right)))])
        half_height = float(half[[k for k in others if abs(up[k]) > 0][0]])
        panel(stage, f"{root}/{name}", wall_centre, normal, up, half_width, half_height,
              emissive_material(stage, f"{root}/Looks/{name}", radiance[name]))


def probe(stage: Usd.Stage, path: str, position, box=None, influence=None, blend: float | None = None,
          priority: int | None = None, resolution: int | None = None, update: str | None = None,
          interval: int | None = None, owner: str | None = None) -> Usd.Prim:
    """An Xform with SPEC §2's probe: attributes (only those given are authored); boxes are
    (min, max) in the probe's local space."""
    xform = UsdGeom.Xform.Define(stage, path)
    xform.AddTranslateOp().Set(Gf.Vec3d(*map(float, position)))
    prim = xform.GetPrim()
    uniform = Sdf.VariabilityUniform
    names = Sdf.ValueTypeNames

    def attribute(name, kind, value):
        prim.CreateAttribute(f"probe:{name}", kind, False, uniform).Set(value)

    for prefix, pair in (("box", box), ("influence", influence)):
        if pair is not None:
            attribute(f"{prefix}Min", names.Float3, Gf.Vec3f(*map(float, pair[0])))
            attribute(f"{prefix}Max", names.Float3, Gf.Vec3f(*map(float, pair[1])))
    if blend is not None:
        attribute("blendDistance", names.Float, float(blend))
    if priority is not None:
        attribute("priority", names.Int, int(priority))
    if resolution is not None:
        attribute("resolution", names.Int, int(resolution))
    if update is not None:
        attribute("update", names.Token, update)
    if interval is not None:
        attribute("interval", names.Int, int(interval))
    if owner is not None:
        prim.CreateRelationship("probe:owner", False).SetTargets([Sdf.Path(owner)])
    if not any(name.startswith("probe:") for name in prim.GetPropertyNames()):
        attribute("resolution", names.Int, 256)  # a prim is a probe when it has any probe: attribute
    return prim


@dataclass
class Pinhole:
    """A perspective camera at `eye` looking at `target` (up +Y), USD's model: the horizontal
    aperture fits the image width, tan(fov_x / 2) = aperture / (2 focal)."""

    eye: np.ndarray
    target: np.ndarray
    focal: float = 35.0
    aperture: float = 36.0

    def basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        forward = np.asarray(self.target, np.float64) - self.eye
        forward /= np.linalg.norm(forward)
        right = np.cross(forward, (0.0, 1.0, 0.0))
        right /= np.linalg.norm(right)
        return right, np.cross(right, forward), forward

    def camera_to_world(self) -> np.ndarray:
        right, up, forward = self.basis()
        m = np.eye(4)
        m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = right, up, -forward, self.eye
        return m

    def rays(self, width: int, height: int) -> np.ndarray:
        """Unit directions through the pixel centres, (H, W, 3), row 0 at the top."""
        right, up, forward = self.basis()
        tan_x = self.aperture / (2.0 * self.focal)
        tan_y = tan_x * height / width
        x = (2.0 * (np.arange(width) + 0.5) / width - 1.0) * tan_x
        y = (1.0 - 2.0 * (np.arange(height) + 0.5) / height) * tan_y
        d = forward + x[None, :, None] * right + y[:, None, None] * up
        return d / np.linalg.norm(d, axis=-1, keepdims=True)

    def sphere_pixels(self, centre, radius: float, width: int, height: int, inset: float = 0.05) -> np.ndarray:
        """(H, W) bool: pixels whose centre ray hits the sphere shrunk by `inset` of its radius
        (so the outline's antialiased pixels are left out)."""
        t, _ = ray_sphere(self.eye, self.rays(width, height), np.asarray(centre, np.float64), radius * (1.0 - inset))
        return np.isfinite(t)

    def project(self, points, width: int, height: int) -> np.ndarray:
        """Continuous (column, row) pixel coordinates of world points (..., 3); pixel centres at k + 1/2."""
        right, up, forward = self.basis()
        v = np.asarray(points, np.float64) - self.eye
        tan_x = self.aperture / (2.0 * self.focal)
        tan_y = tan_x * height / width
        depth = v @ forward
        x, y = (v @ right) / depth / tan_x, (v @ up) / depth / tan_y
        return np.stack([(x + 1.0) * 0.5 * width, (1.0 - y) * 0.5 * height], axis=-1)


def look_at_camera(stage: Usd.Stage, path: str, eye, target, focal: float = 35.0, aperture: float = 36.0,
                   clip=(0.05, 1000.0)) -> Pinhole:
    """A UsdGeom.Camera placed by one transform op; returns the same camera as a Pinhole."""
    pinhole = Pinhole(np.asarray(eye, np.float64), np.asarray(target, np.float64), focal, aperture)
    cam = UsdGeom.Camera.Define(stage, path)
    cam.CreateFocalLengthAttr(float(focal))
    cam.CreateHorizontalApertureAttr(float(aperture))
    cam.CreateVerticalApertureAttr(float(aperture))
    cam.CreateClippingRangeAttr(Gf.Vec2f(*map(float, clip)))
    cam.AddTransformOp().Set(Gf.Matrix4d(pinhole.camera_to_world().T.tolist()))  # USD: row vectors
    return pinhole


def ray_sphere(origins, dirs, centre, radius) -> tuple[np.ndarray, np.ndarray]:
    """Nearest positive hit distance t of rays o + t d on a sphere (inf on a miss) and the unit normal there."""
    o = np.asarray(origins, np.float64) - centre
    b = np.sum(o * dirs, axis=-1)
    c = np.sum(o * o, axis=-1) - radius * radius
    disc = b * b - c
    t = np.where(disc >= 0.0, -b - np.sqrt(np.maximum(disc, 0.0)), np.inf)
    t = np.where(t > 0.0, t, np.inf)
    normal = (o + np.where(np.isfinite(t), t, 0.0)[..., None] * dirs) / radius
    return t, normal


def ray_box_exit(origins, dirs, lo, hi) -> np.ndarray:
    """Exit points of rays starting inside the box lo..hi: the slab method's nearest far plane."""
    with np.errstate(divide="ignore"):
        t_far = np.maximum((np.asarray(hi) - origins) / dirs, (np.asarray(lo) - origins) / dirs)
    t = np.min(t_far, axis=-1)
    return origins + t[..., None] * dirs


def save(stage: Usd.Stage) -> str:
    stage.GetRootLayer().Save()
    return stage.GetRootLayer().realPath



def checker_room(stage: Usd.Stage, root: str, lo, hi, cell: float, colours: dict) -> None:
    """The box lo..hi (each side a multiple of `cell`) walled in inward-facing emissive squares of
    side `cell`, alternating per ROOM_WALLS name between colours[name][0] (even cells: the sum of
    the cell indices along the wall's two axes, counted from lo, is even) and colours[name][1]:
    two meshes per wall, one per colour."""
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    UsdGeom.Xform.Define(stage, root)
    for name, (axis, side) in ROOM_WALLS.items():
        normal = np.zeros(3)
        normal[axis] = -side
        up = np.array([0.0, 0.0, 1.0]) if axis == 1 else np.array([0.0, 1.0, 0.0])
        right = np.cross(up, normal)
        u, v = int(np.argmax(np.abs(right))), int(np.argmax(np.abs(up)))
        counts = np.round((hi - lo) / cell).astype(int)
        for parity in (0, 1):
            points = []
            for i in range(counts[u]):
                for j in range(counts[v]):
                    if (i + j) % 2 != parity:
                        continue
                    centre = lo + cell * 0.5
                    centre[u], centre[v] = lo[u] + cell * (i + 0.5), lo[v] + cell * (j + 0.5)
                    centre[axis] = hi[axis] if side > 0 else lo[axis]
                    points += [centre + 0.5 * cell * (sx * right + sy * up) for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
            mesh = UsdGeom.Mesh.Define(stage, f"{root}/{name}{parity}")
            mesh.CreatePointsAttr([Gf.Vec3f(*map(float, p)) for p in points])
            mesh.CreateFaceVertexCountsAttr([4] * (len(points) // 4))
            mesh.CreateFaceVertexIndicesAttr(list(range(len(points))))
            mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
            bind(mesh, emissive_material(stage, f"{root}/Looks/{name}{parity}", colours[name][parity]))


def checker_radiance(points: np.ndarray, lo, hi, cell: float, colours: dict) -> np.ndarray:
    """(..., 3) radiance of checker_room's walls at `points` (..., 3) on them: the wall is the
    one whose plane the point lies nearest."""
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    distance = np.stack([np.abs(points[..., k // 2] - (hi if k % 2 else lo)[k // 2]) for k in range(6)], axis=-1)
    nearest = np.argmin(distance, axis=-1)
    index = np.clip(np.floor((points - lo) / cell).astype(int), 0, np.round((hi - lo) / cell).astype(int) - 1)
    out = np.zeros(points.shape[:-1] + (3,))
    for name, (axis, side) in ROOM_WALLS.items():
        on_wall = nearest == 2 * axis + (side > 0)
        parity = (index.sum(axis=-1) - index[..., axis]) % 2
        for p in (0, 1):
            out[on_wall & (parity == p)] = colours[name][p]
    return out
