"""One walk over the composed stage at open: what is drawn, lit, seen through and captured.

Composition, purpose, prim types, material bindings and instancing do not change with time, so
they are found once; evaluate() then only reads what time can change (transforms, visibility,
animated geometry, instancer arrays, light and camera values). Gprims and instancers of every
purpose are kept with their purpose: which purposes are drawn is a render option.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pxr import Tf, Usd, UsdGeom, UsdShade, UsdSkel

from .draw_modes import applied_draw_mode
from .lights import is_light, light_type
from .materials import MaterialReader
from .mesh import REFINED_SCHEMES, subdivision_scheme
from .probes import is_probe
from .skinning import Skin, SkinFinder
from .types import Warnings

SHAPE_TYPE_NAMES = ("Sphere", "Cube", "Cylinder", "Cylinder_1", "Cone", "Capsule", "Capsule_1", "Plane")
# attributes whose time samples make a gprim's geometry animated (besides every primvar)
GEOMETRY_ATTRIBUTES = frozenset(
    ("points", "faceVertexCounts", "faceVertexIndices", "holeIndices", "orientation", "normals")
    + ("radius", "radiusTop", "radiusBottom", "size", "height", "axis", "width", "length")
)
HIDDEN_PURPOSES = (UsdGeom.Tokens.proxy, UsdGeom.Tokens.guide)  # lights, cameras and probes there are skipped
TRAVERSAL = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)


@dataclass
class SubsetSource:
    """A GeomSubset of family materialBind (its bound material is the mesh's where it has none)."""

    subset: UsdGeom.Subset  # in the prototype for an instance proxy: its indices are read from there
    path: str  # the subset prim as drawn (under the instance proxy)
    material: UsdShade.Material | None


@dataclass
class GprimSource:
    prim: Usd.Prim  # the prim drawn (an instance proxy inside a native instance)
    source: Usd.Prim  # whose attributes build the geometry: the prototype's prim for an instance proxy
    key: str  # geometry key: shared by every instance of one prototype prim
    is_mesh: bool
    animated: bool  # geometry attributes carry time samples
    material: UsdShade.Material | None
    uv_primvar: str
    color_primvar: str  # carried per vertex (MaterialReader.vertex_primvar)
    purpose: str  # computed: default | render | proxy | guide
    skin: Skin | None = None  # a UsdSkel skinned mesh: posed at each time (SkinPose), or skinned as it is built
    subsets: list[SubsetSource] = field(default_factory=list)  # meshes: faces drawn with another material


@dataclass
class InstancerSource:
    instancer: UsdGeom.PointInstancer
    prototypes: list[tuple[Usd.Prim, Subtree] | None]  # per protoIndex: root and contents (None: missing)
    purpose: str


@dataclass
class DrawModeSource:
    """A model drawn as its draw mode's stand-in (scene/draw_modes.py) instead of its descendants."""

    prim: Usd.Prim
    mode: str  # origin | bounds | cards
    purpose: str


@dataclass
class Subtree:
    gprims: list[GprimSource] = field(default_factory=list)
    instancers: list[InstancerSource] = field(default_factory=list)
    draw_modes: list[DrawModeSource] = field(default_factory=list)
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
    """Some geometry attribute or primvar of `prim` may vary over time. Only an authored one can,
    unless value clips (on the prim or an ancestor) supply attributes the prim does not author:
    asking the authored ones alone is 2.5x faster on the stress scene."""
    attributes = prim.GetAttributes() if under_clips(prim) else prim.GetAuthoredAttributes()
    return any(
        attr.ValueMightBeTimeVarying()
        for attr in attributes
        if attr.GetName() in GEOMETRY_ATTRIBUTES or attr.GetName().startswith("primvars:")
    )


def under_clips(prim: Usd.Prim) -> bool:
    """Value clips are authored on `prim` or one of its ancestors."""
    while prim and not prim.IsPseudoRoot():
        if prim.HasAuthoredMetadata("clips"):
            return True
        prim = prim.GetParent()
    return False


def purpose(prim: Usd.Prim) -> str:
    return str(UsdGeom.Imageable(prim).ComputePurpose()) if prim.IsA(UsdGeom.Imageable) else UsdGeom.Tokens.default_


class StageScanner:
    def __init__(self, materials: MaterialReader, warnings: Warnings):
        self.materials = materials
        self.warnings = warnings
        self.skins = SkinFinder()

    def scan(self, root: Usd.Prim, instancers_above: tuple[str, ...] = ()) -> Subtree:
        """Everything under `root` (itself included) that may be rendered, PointInstancer prototypes
        gathered from the instancer rather than drawn in place, models with a draw mode as their
        stand-in only; a warning for each prim skipped."""
        subtree = Subtree()
        prims = iter(Usd.PrimRange(root, TRAVERSAL))
        for prim in prims:
            mode = applied_draw_mode(prim)
            if mode is not None:
                prims.PruneChildren()
                subtree.draw_modes.append(DrawModeSource(prim, mode, purpose(prim)))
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
                continue
            if purpose(prim) in HIDDEN_PURPOSES:
                continue
            if prim.IsA(UsdGeom.Camera):
                subtree.cameras.append(prim)
            elif is_light(prim):
                if light_type(prim) is None:
                    self.warnings.add(prim.GetPath(), "light", f"{prim.GetTypeName()} lights are not rendered")
                else:
                    subtree.lights.append(prim)
            elif prim.GetTypeName() and prim.GetPrimTypeInfo().GetSchemaType() == Tf.Type.Unknown:
                self.warnings.add(prim.GetPath(), "prim-type", f"unknown prim type {prim.GetTypeName()}; not rendered")
            if is_probe(prim):
                subtree.probes.append(prim)
        return subtree

    def _gprim(self, prim: Usd.Prim) -> GprimSource | None:
        kind = prim.GetTypeName()
        is_mesh = prim.IsA(UsdGeom.Mesh)
        if not is_mesh and kind not in SHAPE_TYPE_NAMES:
            self.warnings.add(prim.GetPath(), "prim-type", f"{kind} is not rendered")
            return None
        source = prim.GetPrimInPrototype() if prim.IsInstanceProxy() else prim
        skin = self._check_mesh(prim, source) if is_mesh else None
        material = self.materials.bound_material(prim)
        if material is None:
            self._check_display_opacity(prim)
        return GprimSource(
            prim=prim,
            source=source,
            key=str(source.GetPath()),
            is_mesh=is_mesh,
            # a refined skinned mesh is skinned while it is built (mesh.py); others keep a rest pose
            animated=geometry_animated(source) or (skin is not None and subdivision_scheme(UsdGeom.Mesh(source)) is not None),
            material=material,
            uv_primvar=self.materials.uv_primvar(material),
            color_primvar=self.materials.vertex_primvar(material),
            purpose=purpose(prim),
            skin=skin,
            subsets=self._subsets(prim, source) if is_mesh else [],
        )

    def _subsets(self, prim: Usd.Prim, source: Usd.Prim) -> list[SubsetSource]:
        """The mesh's materialBind GeomSubsets, each with its bound material, in authored order."""
        return [SubsetSource(subset=subset, path=str(prim.GetPath().AppendChild(subset.GetPrim().GetName())),
                             material=self.materials.bound_material(subset.GetPrim()))
                for subset in UsdShade.MaterialBindingAPI(source).GetMaterialBindSubsets()]

    def _check_display_opacity(self, prim: Usd.Prim) -> None:
        """Without a material only a constant displayOpacity is drawn (materials.display_color_material)."""
        alpha = UsdGeom.PrimvarsAPI(prim).GetPrimvar("displayOpacity")
        if alpha and alpha.HasValue() and alpha.GetInterpolation() != UsdGeom.Tokens.constant:
            self.warnings.add(prim.GetPath(), "primvar", f"displayOpacity of {alpha.GetInterpolation()} interpolation "
                                                         "is not drawn; opaque")

    def _check_mesh(self, prim: Usd.Prim, source: Usd.Prim) -> Skin | None:
        """Warnings for what a mesh authors and the renderer does not do: subdivision (a bilinear
        scheme: the cage is drawn; creases and corners: drawn smooth), a skeleton binding UsdSkel
        cannot skin. Returns the mesh's skinning, if any."""
        mesh = UsdGeom.Mesh(source)
        scheme = mesh.GetSubdivisionSchemeAttr()
        if scheme.HasAuthoredValue() and scheme.Get() not in (UsdGeom.Tokens.none,) + REFINED_SCHEMES:
            self.warnings.add(prim.GetPath(), "subdivision", f"{scheme.Get()} drawn as its cage")
        elif subdivision_scheme(mesh) and any(len(attr.Get() or []) for attr in (mesh.GetCreaseSharpnessesAttr(),
                                                                                  mesh.GetCornerSharpnessesAttr())):
            self.warnings.add(prim.GetPath(), "subdivision", "creases and corners are not sharpened; refined smooth")
        skin = self.skins.find(prim)
        if skin is None and source.HasAPI(UsdSkel.BindingAPI) and UsdSkel.BindingAPI(source).GetInheritedSkeleton():
            self.warnings.add(prim.GetPath(), "skinning", "no SkelRoot or joint influences; the authored points are drawn")
        return skin

    def _instancer(self, instancer: UsdGeom.PointInstancer, instancers_above: tuple[str, ...]) -> InstancerSource | None:
        path = str(instancer.GetPath())
        if path in instancers_above:
            self.warnings.add(path, "instancing", "PointInstancer instances itself through its prototypes; the inner one is skipped")
            return None
        prototypes: list[tuple[Usd.Prim, Subtree] | None] = []
        for target in instancer.GetPrototypesRel().GetForwardedTargets():
            root = instancer.GetPrim().GetStage().GetPrimAtPath(target)
            if not root or not root.IsActive():
                self.warnings.add(path, "instancing", f"prototype {target} does not exist; its instances are skipped")
                prototypes.append(None)
                continue
            prototypes.append((root, self.scan(root, instancers_above + (path,))))
        return InstancerSource(instancer=instancer, prototypes=prototypes, purpose=purpose(instancer.GetPrim()))
