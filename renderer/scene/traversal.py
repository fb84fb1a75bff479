"""One walk over the composed stage at open: what is drawn, lit, seen through and captured.

Composition, purpose, prim types, material bindings and instancing do not change with time, so
they are found once; evaluate() then only reads what time can change (transforms, visibility,
animated geometry, instancer arrays, light and camera values).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pxr import Usd, UsdGeom, UsdShade

from .lights import is_light, light_type
from .materials import MaterialReader
from .probes import is_probe

SHAPE_TYPE_NAMES = ("Sphere", "Cube", "Cylinder", "Cylinder_1", "Cone", "Capsule", "Capsule_1", "Plane")
# attributes whose time samples make a gprim's geometry animated (besides every primvar)
GEOMETRY_ATTRIBUTES = frozenset(
    ("points", "faceVertexCounts", "faceVertexIndices", "holeIndices", "orientation", "normals")
    + ("radius", "radiusTop", "radiusBottom", "size", "height", "axis", "width", "length")
)
HIDDEN_PURPOSES = (UsdGeom.Tokens.proxy, UsdGeom.Tokens.guide)
TRAVERSAL = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)


@dataclass
class GprimSource:
    prim: Usd.Prim  # the prim drawn (an instance proxy inside a native instance)
    source: Usd.Prim  # whose attributes build the geometry: the prototype's prim for an instance proxy
    key: str  # geometry key: shared by every instance of one prototype prim
    is_mesh: bool
    animated: bool  # geometry attributes carry time samples
    material: UsdShade.Material | None
    uv_primvar: str


@dataclass
class InstancerSource:
    instancer: UsdGeom.PointInstancer
    prototypes: list[tuple[Usd.Prim, "Subtree"] | None]  # per protoIndex: root and contents (None: missing)


@dataclass
class Subtree:
    gprims: list[GprimSource] = field(default_factory=list)
    instancers: list[InstancerSource] = field(default_factory=list)
    cameras: list[Usd.Prim] = field(default_factory=list)
    lights: list[Usd.Prim] = field(default_factory=list)
    probes: list[Usd.Prim] = field(default_factory=list)

    def all_gprims(self):
        """Its gprims and, recursively, those of its instancers' prototypes."""
        yield from self.gprims
        for instancer in self.instancers:
            for prototype in instancer.prototypes:
                if prototype is not None:
                    yield from prototype[1].all_gprims()


def geometry_animated(prim: Usd.Prim) -> bool:
    return any(
        attr.ValueMightBeTimeVarying()
        for attr in prim.GetAttributes()
        if attr.GetName() in GEOMETRY_ATTRIBUTES or attr.GetName().startswith("primvars:")
    )


class StageScanner:
    def __init__(self, materials: MaterialReader, problems: list[str]):
        self.materials = materials
        self.problems = problems

    def scan(self, root: Usd.Prim, instancers_above: tuple[str, ...] = ()) -> Subtree:
        """Everything under `root` (itself included) that is rendered: purpose default or render,
        PointInstancer prototypes gathered from the instancer rather than drawn in place."""
        subtree = Subtree()
        prims = iter(Usd.PrimRange(root, TRAVERSAL))
        for prim in prims:
            if prim.IsA(UsdGeom.Imageable) and UsdGeom.Imageable(prim).ComputePurpose() in HIDDEN_PURPOSES:
                prims.PruneChildren()
                continue
            if prim.IsA(UsdGeom.PointInstancer):
                prims.PruneChildren()
                instancer = self._instancer(UsdGeom.PointInstancer(prim), instancers_above)
                if instancer is not None:
                    subtree.instancers.append(instancer)
                continue
            if prim.IsA(UsdGeom.Gprim):
                gprim = self._gprim(prim)
                if gprim is not None:
                    subtree.gprims.append(gprim)
            elif prim.IsA(UsdGeom.Camera):
                subtree.cameras.append(prim)
            elif is_light(prim):
                if light_type(prim) is None:
                    self.problems.append(f"{prim.GetPath()}: {prim.GetTypeName()} lights are not rendered")
                else:
                    subtree.lights.append(prim)
            if is_probe(prim):
                subtree.probes.append(prim)
        return subtree

    def _gprim(self, prim: Usd.Prim) -> GprimSource | None:
        kind = prim.GetTypeName()
        is_mesh = prim.IsA(UsdGeom.Mesh)
        if not is_mesh and kind not in SHAPE_TYPE_NAMES:
            self.problems.append(f"{prim.GetPath()}: {kind} is not rendered")
            return None
        source = prim.GetPrimInPrototype() if prim.IsInstanceProxy() else prim
        material = self.materials.bound_material(prim)
        return GprimSource(
            prim=prim,
            source=source,
            key=str(source.GetPath()),
            is_mesh=is_mesh,
            animated=geometry_animated(source),
            material=material,
            uv_primvar=self.materials.uv_primvar(material),
        )

    def _instancer(self, instancer: UsdGeom.PointInstancer, instancers_above: tuple[str, ...]) -> InstancerSource | None:
        path = str(instancer.GetPath())
        if path in instancers_above:
            self.problems.append(f"{path}: PointInstancer instances itself through its prototypes; the inner one is skipped")
            return None
        prototypes = []
        for target in instancer.GetPrototypesRel().GetForwardedTargets():
            root = instancer.GetPrim().GetStage().GetPrimAtPath(target)
            if not root or not root.IsActive():
                self.problems.append(f"{path}: prototype {target} does not exist; its instances are skipped")
                prototypes.append(None)
                continue
            prototypes.append((root, self.scan(root, instancers_above + (path,))))
        return InstancerSource(instancer=instancer, prototypes=prototypes)
