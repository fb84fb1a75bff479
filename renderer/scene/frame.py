"""Evaluating a scanned stage at one time code into a SceneFrame."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pxr import Usd, UsdGeom

from ..errors import TooLarge
from .assets import TextureCatalog
from .cameras import read_camera
from .draw_modes import box_lines, cards, draw_mode_color, model_bound, origin_lines
from .lights import read_light
from .materials import MaterialReader, display_color_material, with_primvars
from .mesh import GeometryArrays, SkipGprim, build_mesh, estimated_triangles
from .probes import automatic_probes, read_probe
from .shapes import build_shape_levels
from .traversal import DrawModeSource, GprimSource, InstancerSource, Subtree
from .types import DrawItem, Light, Material, MeshGeometry, ProbeDef, SceneFrame, SceneWarning, SkinPose, Sky, Warnings
from .xform import from_gf, invertible, transform_bounds

F32 = np.float32
GEOMETRY_ARRAYS = ("positions", "normals", "indices", "uvs", "colors", "bounds_min", "bounds_max")  # MeshGeometry's, cached


@dataclass
class GeometryPart:
    """The faces of a gprim drawn with one material: all of them, or one GeomSubset's, or those in
    no subset (which keep the gprim's binding). Shared by every instance of a prototype."""

    geometry: MeshGeometry  # keyed by the gprim's path, or the subset's
    subset: int | None = None  # index in GprimSource.subsets; None: the gprim's own faces


class GeometryStore:
    """The geometry parts per gprim key for the stage's lifetime: static geometry is built once (one
    object, one version); animated geometry is rebuilt, as new objects with a new version, at each
    new time."""

    def __init__(self, warnings: Warnings, max_triangles: int | None):
        self.warnings = warnings
        self.max_triangles = max_triangles
        self._entries: dict[str, tuple[float, list[GeometryPart]]] = {}
        self._cards: dict[str, list[tuple[MeshGeometry, Material]]] = {}
        self._last_version = 0
        self._static: dict[str, tuple[list[GeometryPart], list[SceneWarning]]] = {}  # built, with their warnings
        self._preloaded: dict[str, tuple[list[GeometryPart], list[SceneWarning]]] = {}  # from a cache entry

    def get(self, gprim: GprimSource, time: float) -> list[GeometryPart]:
        """Its parts (none when it cannot be drawn)."""
        entry = self._entries.get(gprim.key)
        if entry is not None and (not gprim.animated or entry[0] == time):
            return entry[1]
        preloaded = None if gprim.animated else self._preloaded.pop(gprim.key, None)
        if preloaded is not None:  # as built, warnings included
            parts, warnings = preloaded
            self._last_version += 1
            for part in parts:
                for level in [part.geometry, *part.geometry.coarser]:
                    level.version = self._last_version
            for warning in warnings:
                self.warnings.add(warning.prim, warning.feature, warning.detail)
        else:
            before = len(self.warnings)
            parts = self._build(gprim, time)
            warnings = list(self.warnings[before:])
        if not gprim.animated and gprim.skin is None:  # a skin binding is not in a cache entry
            self._static[gprim.key] = (parts, warnings)
        self._entries[gprim.key] = (time, parts)
        return parts

    def export(self) -> dict[str, np.ndarray]:
        """The static gprims' parts built so far, and the warnings their building gave, as arrays
        (a SceneCache entry; `preload` reads it back)."""
        arrays: dict[str, np.ndarray] = {}
        meta = []
        for g, (key, (parts, warnings)) in enumerate(self._static.items()):
            described = []
            for p, part in enumerate(parts):
                levels = [part.geometry, *part.geometry.coarser]
                for k, level in enumerate(levels):
                    for name in GEOMETRY_ARRAYS:
                        value = getattr(level, name)
                        if value is not None:
                            arrays[f"{g}.{p}.{k}.{name}"] = np.asarray(value)
                described.append({"subset": -1 if part.subset is None else part.subset,
                                  "levels": [{"key": level.key, "segments": level.segments,
                                              "revolution_radius": level.revolution_radius} for level in levels]})
            meta.append({"key": key, "parts": described, "warnings": [[w.prim, w.feature, w.detail] for w in warnings]})
        arrays["meta"] = np.array(json.dumps(meta))
        return arrays

    def preload(self, arrays: dict[str, np.ndarray]) -> None:
        """Take static gprims' parts from an `export`ed entry: `get` uses them instead of building."""
        for g, entry in enumerate(json.loads(str(arrays["meta"]))):
            parts = []
            for p, described in enumerate(entry["parts"]):
                levels = []
                for k, level in enumerate(described["levels"]):
                    prefix = f"{g}.{p}.{k}."
                    levels.append(MeshGeometry(level["key"], arrays[prefix + "positions"], arrays[prefix + "normals"],
                                               arrays[prefix + "indices"], arrays.get(prefix + "uvs"),
                                               arrays.get(prefix + "colors"), bounds_min=arrays[prefix + "bounds_min"],
                                               bounds_max=arrays[prefix + "bounds_max"], segments=int(level["segments"]),
                                               revolution_radius=float(level["revolution_radius"])))
                levels[0].coarser = levels[1:]
                parts.append(GeometryPart(levels[0], None if described["subset"] < 0 else int(described["subset"])))
            self._preloaded[entry["key"]] = (parts, [SceneWarning(*w) for w in entry["warnings"]])

    def cards(self, source: DrawModeSource, time: float, textures: TextureCatalog) -> list[tuple[MeshGeometry, Material]]:
        """The cards of a `cards` model (draw_modes.cards), built once: usdview reads them once too."""
        key = str(source.prim.GetPath())
        if key not in self._cards:
            self._last_version += 1
            self._cards[key] = [(arrays.to_geometry(f"{key}.cards{name}", self._last_version), material)
                                for name, arrays, material in cards(source.prim, Usd.TimeCode(time), textures)]
            if not self._cards[key]:
                self.warnings.add(key, "draw-mode", "drawMode cards has no bound or no card texture to place; nothing drawn")
        return self._cards[key]

    def _build(self, gprim: GprimSource, time: float) -> list[GeometryPart]:
        code = Usd.TimeCode(time)
        try:
            if gprim.is_mesh:
                mesh = UsdGeom.Mesh(gprim.source)
                estimate = estimated_triangles(mesh, code)
                if self.max_triangles is not None and estimate > self.max_triangles:
                    raise TooLarge(f"mesh {gprim.key} has {estimate} triangles, over the limit of {self.max_triangles}")
                levels = [build_mesh(mesh, code, gprim.uv_primvar, self.warnings, gprim.color_primvar, gprim.skin)]
            else:
                levels = build_shape_levels(gprim.source, code)
        except (SkipGprim, TypeError, ValueError) as error:
            self.warnings.add(gprim.prim.GetPath(), "geometry", f"{error}; skipped")
            return []
        self._last_version += 1
        if gprim.subsets:
            return self._split(gprim, levels[0], code)
        geometry = levels[0].to_geometry(gprim.key, self._last_version)
        geometry.coarser = [level.to_geometry(gprim.key, self._last_version) for level in levels[1:]]
        return [GeometryPart(geometry)]

    def _split(self, gprim: GprimSource, arrays: GeometryArrays, code: Usd.TimeCode) -> list[GeometryPart]:
        """One part per GeomSubset with faces (a face in two subsets is the first one's), and the
        faces in none with the gprim's material."""
        assert arrays.triangle_faces is not None  # build_mesh records each triangle's face
        rest = np.ones(len(arrays.indices), bool)
        parts = []
        for index, subset in enumerate(gprim.subsets):
            faces = np.asarray(subset.subset.GetIndicesAttr().Get(code) or [], np.int64)
            chosen = rest & np.isin(arrays.triangle_faces, faces)
            rest &= ~chosen
            if chosen.any():
                key = str(subset.subset.GetPath())
                parts.append(GeometryPart(arrays.to_geometry(key, self._last_version, chosen), index))
        if rest.any():
            parts.insert(0, GeometryPart(arrays.to_geometry(gprim.key, self._last_version, rest)))
        return parts


@dataclass
class _Resolved:
    """A gprim's per-frame state, shared by every instance of it."""

    gprim: GprimSource
    part: GeometryPart
    world: np.ndarray  # float64, relative to the frame it was resolved in
    material: Material
    double_sided: bool
    reflection_amount: float | None
    pose: SkinPose | None  # a part skinned on the GPU: its pose at the frame's time


class FrameBuilder:
    """Builds one SceneFrame: walks the scanned stage with transforms, visibility and instancer
    arrays at the time, drawing the gprims and instancers of `purposes`, reusing the stage-lifetime
    geometry store and material reader."""

    def __init__(
        self,
        time: float,
        stage_to_world: np.ndarray,
        up_axis: str,
        geometries: GeometryStore,
        materials: MaterialReader,
        textures: TextureCatalog,
        warnings: Warnings,
        max_triangles: int | None,
        purposes: tuple[str, ...],
    ):
        self.time = time
        self.code = Usd.TimeCode(time)
        self.xforms = UsdGeom.XformCache(self.code)
        self.stage_to_world = stage_to_world
        self.up_axis = up_axis
        self.store = geometries
        self.materials = materials
        self.textures = textures
        self.warnings = warnings
        self.max_triangles = max_triangles
        self.purposes = purposes
        self.items: list[DrawItem] = []
        self.lines: list[np.ndarray] = []  # (N, 6) line vertices: world position, colour
        self.geometries: dict[str, MeshGeometry] = {}
        self.poses: dict[str, SkinPose] = {}
        self.triangles = 0
        self._resolved: dict[int, list[_Resolved]] = {}
        self._interned: dict[str, Material] = {}

    def stage_world(self, prim: Usd.Prim) -> np.ndarray:
        """Local -> render world (the Z-up rotation included)."""
        return self.stage_to_world @ from_gf(self.xforms.GetLocalToWorldTransform(prim))

    def build(self, top: Subtree, time_held: bool) -> SceneFrame:
        self._emit(top, self.stage_world, "", None, np.eye(4))
        lights, sky = self._lights(top)
        cameras = {}
        for prim in top.cameras:
            world = self.stage_world(prim)
            if invertible(world):
                cameras[str(prim.GetPath())] = read_camera(UsdGeom.Camera(prim), world, self.code, self.warnings)
            else:
                self.warnings.add(prim.GetPath(), "transform", "camera transform is singular or not finite; camera skipped")
        probes = self._probes(top)
        lines = np.concatenate(self.lines) if self.lines else np.zeros((0, 6), F32)
        if self.items or len(lines):
            bounds_min = np.min([i.world_bounds_min for i in self.items] + list(lines[:, :3]), axis=0)
            bounds_max = np.max([i.world_bounds_max for i in self.items] + list(lines[:, :3]), axis=0)
        else:
            bounds_min = bounds_max = np.zeros(3, F32)
        return SceneFrame(
            time=self.time,
            time_held=time_held,
            geometries=self.geometries,
            items=self.items,
            lights=lights,
            sky=sky,
            cameras=cameras,
            probes=probes + automatic_probes(self.items, probes),
            bounds_min=bounds_min.astype(F32),
            bounds_max=bounds_max.astype(F32),
            stage_to_world=self.stage_to_world.astype(F32),
            lines=lines,
            poses=self.poses,
        )

    # -- gprims and instances --------------------------------------------------------------------

    def _visible(self, prim: Usd.Prim, root: Usd.Prim | None) -> bool:
        """Inherited visibility, from `prim` up to `root` (a prototype's root) or the stage's root."""
        while prim and prim.GetPath() != (root.GetParent().GetPath() if root else None):
            if prim.GetAttribute(UsdGeom.Tokens.visibility).Get(self.code) == UsdGeom.Tokens.invisible:
                return False
            prim = prim.GetParent()
        return True

    def _resolve(self, subtree: Subtree, world_of: Callable, root: Usd.Prim | None) -> list[_Resolved]:
        """Visible gprims of a subtree with geometry, transform and material, once per frame."""
        cached = self._resolved.get(id(subtree))
        if cached is not None:
            return cached
        resolved = []
        for gprim in subtree.gprims:
            if gprim.purpose not in self.purposes or not self._visible(gprim.prim, root):
                continue
            parts = self.store.get(gprim, self.time)
            if not parts:
                continue
            world = world_of(gprim.prim)
            double_sided = bool(UsdGeom.Gprim(gprim.prim).GetDoubleSidedAttr().Get(self.code))
            amount_attr = gprim.prim.GetAttribute("reflection:amount")
            amount = float(amount_attr.Get(self.code)) if amount_attr and amount_attr.HasValue() else None
            pose = gprim.skin.pose(self.code) if gprim.skin is not None and parts[0].geometry.skin is not None else None
            resolved += [_Resolved(gprim=gprim, part=part, world=world, material=self._material(gprim, part),
                                   double_sided=double_sided, reflection_amount=amount, pose=pose) for part in parts]
        self._resolved[id(subtree)] = resolved
        return resolved

    def _material(self, gprim: GprimSource, part: GeometryPart) -> Material:
        """The part's material, one object for equal materials (draws of one material group into one
        instanced draw: shading/instances.py)."""
        material = gprim.material if part.subset is None else gprim.subsets[part.subset].material
        if material is not None:
            per_vertex = gprim.color_primvar if part.geometry.colors is not None else None
            read = with_primvars(self.materials.read(material, self.code), UsdGeom.Gprim(gprim.prim), self.code, per_vertex)
        else:
            read = display_color_material(UsdGeom.Gprim(gprim.prim), self.code, part.geometry.colors is not None)
        return self._interned.setdefault(repr(read), read)

    def _emit(self, subtree: Subtree, world_of: Callable, prefix: str, root: Usd.Prim | None, parent: np.ndarray):
        for r in self._resolve(subtree, world_of, root):
            world = parent @ r.world
            if not invertible(world):
                self.warnings.add(r.gprim.prim.GetPath(), "transform", "transform is singular or not finite; not drawn there")
                continue
            path = prefix + (str(r.gprim.prim.GetPath()) if r.part.subset is None else r.gprim.subsets[r.part.subset].path)
            self._add_item(path, r.part.geometry, world, r.material, r.double_sided, r.reflection_amount, r.pose)
        for model in subtree.draw_modes:
            if model.purpose in self.purposes and self._visible(model.prim, root):
                self._emit_draw_mode(model, parent @ world_of(model.prim), prefix)
        for source in subtree.instancers:
            prim = source.instancer.GetPrim()
            if source.purpose in self.purposes and self._visible(prim, root):
                self._emit_instances(source, parent @ world_of(prim), prefix + str(prim.GetPath()))

    def _add_item(self, path: str, geometry: MeshGeometry, world: np.ndarray, material: Material, double_sided: bool = False,
                  reflection_amount: float | None = None, pose: SkinPose | None = None) -> None:
        if geometry.key not in self.geometries:  # uploaded once, however many instances draw it
            self.triangles += geometry.triangle_count
            if self.max_triangles is not None and self.triangles > self.max_triangles:
                raise TooLarge(f"the scene's geometry has over {self.max_triangles} triangles")
        if pose is not None:  # skinned on the GPU: the pose's bounds, not the rest pose's
            self.poses[geometry.key] = pose
        bounds = (geometry.bounds_min, geometry.bounds_max) if pose is None else (pose.bounds_min, pose.bounds_max)
        lo, hi = transform_bounds(world, *bounds)
        self.geometries[geometry.key] = geometry
        self.items.append(DrawItem(path=path, geometry_key=geometry.key, world=world.astype(F32), material=material,
                                   double_sided=double_sided, reflection_amount=reflection_amount,
                                   world_bounds_min=lo.astype(F32), world_bounds_max=hi.astype(F32)))

    def _emit_draw_mode(self, model: DrawModeSource, world: np.ndarray, prefix: str) -> None:
        """A model's stand-in (scene/draw_modes.py): its cards as draw items, its bounds or origin as lines."""
        path = str(model.prim.GetPath())
        if not invertible(world):
            self.warnings.add(path, "transform", "transform is singular or not finite; not drawn there")
            return
        if model.mode == UsdGeom.Tokens.cards:
            for geometry, material in self.store.cards(model, self.time, self.textures):
                self._add_item(prefix + geometry.key, geometry, world, self._interned.setdefault(repr(material), material))
            return
        color = draw_mode_color(model.prim, self.code)
        if model.mode == UsdGeom.Tokens.origin:
            self.lines.append(origin_lines(world, color))
            return
        bound = model_bound(model.prim, self.code)
        if bound is None:
            self.warnings.add(path, "draw-mode", "drawMode bounds of a model with an empty bound; nothing drawn")
        else:
            self.lines.append(box_lines(world, *bound, color))

    def _emit_instances(self, source: InstancerSource, instancer_world: np.ndarray, path: str) -> None:
        """PointInstancer: instance i draws prototype protoIndices[i] with the instance's transform
        (positions, orientations, scales at the time, the prototype root's own transform included);
        invisibleIds and inactiveIds mask instances out."""
        instancer = source.instancer
        proto_indices = np.asarray(instancer.GetProtoIndicesAttr().Get(self.code) or [], dtype=np.int64)
        if proto_indices.size == 0:
            return
        if proto_indices.min() < 0 or proto_indices.max() >= len(source.prototypes):
            bad = proto_indices[(proto_indices < 0) | (proto_indices >= len(source.prototypes))][0]
            self.warnings.add(path, "instancing", f"protoIndex {bad} names none of its {len(source.prototypes)} prototypes; instances skipped")
            return
        transforms = instancer.ComputeInstanceTransformsAtTime(
            self.code, self.code, UsdGeom.PointInstancer.IncludeProtoXform, UsdGeom.PointInstancer.IgnoreMask
        )
        if len(transforms) != len(proto_indices):
            self.warnings.add(path, "instancing", "protoIndices and positions differ in length; instances skipped")
            return
        mask = instancer.ComputeMaskAtTime(self.code)
        for i, (transform, proto) in enumerate(zip(transforms, proto_indices)):
            if (mask and not mask[i]) or source.prototypes[proto] is None:
                continue
            root, subtree = source.prototypes[proto]
            self._emit(subtree, self._relative_to(root), f"{path}[{i}]", root, instancer_world @ from_gf(transform))

    def _relative_to(self, root: Usd.Prim) -> Callable:
        """prim -> its transform into the prototype root's frame (the root's own transform excluded)."""
        return lambda prim: from_gf(self.xforms.ComputeRelativeTransform(prim, root)[0])

    # -- lights, probes --------------------------------------------------------------------------

    def _lights(self, top: Subtree) -> tuple[list[Light], Sky | None]:
        lights, sky = [], None
        for prim in top.lights:
            if not self._visible(prim, None):
                continue
            light = read_light(prim, self.stage_world(prim), self.code, self.up_axis, self.textures)
            if not isinstance(light, Sky):
                lights.append(light)
            elif sky is None:
                sky = light
            else:
                self.warnings.add(light.path, "light", f"a second DomeLight; {sky.path} is the sky")
        return lights, sky

    def _probes(self, top: Subtree) -> list[ProbeDef]:
        probes = []
        for prim in top.probes:
            world = self.stage_world(prim)
            if invertible(world):
                probes.append(read_probe(prim, world, self.warnings))
            else:
                self.warnings.add(prim.GetPath(), "transform", "probe transform is singular or not finite; probe skipped")
        return probes
