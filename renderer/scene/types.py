"""Plain scene data: what the USD loader yields and the renderer consumes. No GL in here.

Conventions used throughout:
- The render world is Y-up (a Z-up stage is rotated by (x, y, z) -> (x, z, -y) on load).
- Matrices are float32 4x4 for column vectors: p_world = M @ [x, y, z, 1].
- Colours are linear Rec.709 RGB float triples.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .xform import transform_bounds

Vec3 = tuple[float, float, float]
Vec4 = tuple[float, float, float, float]

INSTANCE_ROW_FLOATS = 32  # DrawItem.instance_row: two mat4


def vec3(values) -> Vec3:
    """Three Python floats from any sequence of three numbers (a Gf vector, a numpy row)."""
    x, y, z = values
    return float(x), float(y), float(z)


def vec4(values) -> Vec4:
    x, y, z, w = values
    return float(x), float(y), float(z), float(w)


@dataclass(frozen=True)
class SceneWarning:
    """SPEC §2: a prim, input or value the loader skipped or approximated. `prim` is the prim's
    path ("/" for the stage itself), `feature` a short name of what was skipped (README lists them)."""

    prim: str
    feature: str
    detail: str

    @property
    def line(self) -> str:
        return f"{self.prim}: {self.feature}: {self.detail}"


class Warnings(list[SceneWarning]):
    """A stage's warnings in the order they arose, one per (prim, feature): the first detail is kept."""

    def __init__(self) -> None:
        super().__init__()
        self._seen: set[tuple[str, str]] = set()

    def add(self, prim: object, feature: str, detail: str) -> None:
        """`prim`: a path, as text or an Sdf.Path."""
        key = (str(prim), feature)
        if key not in self._seen:
            self._seen.add(key)
            self.append(SceneWarning(key[0], feature, detail))


IDENTITY_ST: tuple[Vec3, Vec3] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0))  # TextureRef.st_transform of no UsdTransform2d


@dataclass(frozen=True)
class TextureRef:
    """A UsdUVTexture input: resolved file path, how to read it, and its scale/bias (rgba)."""

    file: str
    color_space: str = "auto"  # "auto" | "sRGB" | "raw"; auto: 8-bit -> sRGB, float -> linear
    wrap_s: str = "repeat"  # "repeat" | "clamp" | "mirror" | "black"
    wrap_t: str = "repeat"
    scale: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    bias: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    channel: str = "rgb"  # which output the shader input is connected to: rgb | r | g | b | a
    # st' = (a s + b t + c, d s + e t + f) as rows (a, b, c), (d, e, f): a UsdTransform2d on st, else identity
    st_transform: tuple[Vec3, Vec3] = IDENTITY_ST


@dataclass(frozen=True)
class PrimvarInput:
    """A UsdPrimvarReader_* feeding an input: the primvar it reads and its `fallback` (where the
    gprim has no such primvar; the schema's default is 0)."""

    primvar: str
    fallback: tuple[float, ...] = (0.0,)


@dataclass(frozen=True)
class Material:
    """UsdPreviewSurface inputs (defaults are UsdPreviewSurface's own)."""

    path: str = ""
    diffuse: Vec3 = (0.18, 0.18, 0.18)
    emissive: Vec3 = (0.0, 0.0, 0.0)
    metallic: float = 0.0
    roughness: float = 0.5
    opacity: float = 1.0
    opacity_threshold: float = 0.0  # > 0: a cutout, coverage 1 where opacity >= it and 0 elsewhere
    ior: float = 1.5
    specular_color: Vec3 = (0.0, 0.0, 0.0)
    use_specular_workflow: bool = False
    occlusion: float = 1.0  # scales the indirect (ambient, sky and probe) light only
    clearcoat: float = 0.0  # weight of a second, clear (F0 0.04) specular layer over the base
    clearcoat_roughness: float = 0.01
    # input name ("diffuseColor", "emissiveColor", "metallic", "roughness", "opacity", "normal",
    # "occlusion", "clearcoat", "clearcoatRoughness") -> texture
    textures: dict[str, TextureRef] = field(default_factory=dict)
    # input name -> the primvar reader feeding it (materials.with_primvars resolves them per gprim)
    primvars: dict[str, PrimvarInput] = field(default_factory=dict)
    # the input the geometry's per-vertex primvar (MeshGeometry.colors) feeds: the displayColor of a
    # gprim with no material, or the primvar a reader reads; None: no input reads it
    vertex_input: str | None = None


@dataclass
class SkinBinding:
    """What a UsdSkel-skinned mesh uploads once for skinning on the GPU (gpu_skinning.py): its rest
    points with their joint influences and blend-shape offsets, the point of each drawn vertex, and
    the point triangles its normals are computed from when it authors none. Shared by the parts
    (GeomSubsets) of one mesh except for `vertex_points`."""

    rest_points: np.ndarray  # (P, 3) float32, the mesh's authored points
    joint_indices: np.ndarray  # (P, K) int32, into SkinPose.joints
    joint_weights: np.ndarray  # (P, K) float32
    shape_starts: np.ndarray  # (P + 1,) int32: point p's blend-shape offsets are [starts[p], starts[p + 1])
    shape_offsets: np.ndarray  # (E, 3) float32, grouped by point
    shape_index: np.ndarray  # (E,) int32, into SkinPose.shape_weights
    point_triangles: np.ndarray  # (T, 3) int32, the whole mesh's triangles as point indices
    vertex_points: np.ndarray  # (V,) int32, the point of each vertex of this geometry
    authored_normals: bool  # MeshGeometry.normals are authored (skinned: UsdSkelSkinNormalsLBS); else computed


@dataclass
class SkinPose:
    """A skinned mesh at one time: what is uploaded each frame. Row vectors, as UsdSkel's:
    p_skel = Σ_k w_k · [p + Σ_b v_b·offset_b, 1] · joints[j_k], p_mesh = [p_skel, 1] · skel_to_mesh;
    n_skel = Σ_k w_k · n · joint_normals[j_k], n_mesh = n_skel · mesh_normal (then normalised)."""

    joints: np.ndarray  # (J, 4, 4) float32: geomBindTransform · skinning transform of joint j
    joint_normals: np.ndarray  # (J, 3, 3) float32: the upper 3 × 3 of joints[j], inverse transposed
    skel_to_mesh: np.ndarray  # (4, 4) float32: skeleton space -> the mesh's own space
    mesh_normal: np.ndarray  # (3, 3) float32: skel_to_mesh's upper 3 × 3, inverse transposed
    shape_weights: np.ndarray  # (B,) float32, the SkelAnimation's blendShapeWeights in the mesh's order
    bounds_min: np.ndarray  # (3,) float32, mesh space: conservative (SkinFinder.bounds)
    bounds_max: np.ndarray


@dataclass
class MeshGeometry:
    """Triangulated geometry in object space, one vertex per face corner where attributes are
    faceVarying (so all attributes share one index buffer).

    `version` changes whenever the arrays change (time-sampled points); the GPU side re-uploads
    only then. Static geometry keeps one object and one version for the stage's lifetime.

    A round implicit gprim (scene/shapes.py) is tessellated with `segments` around its axis and
    also carries `coarser` tessellations of itself (halving the segments), which captures draw
    when they cannot tell them apart (culling/lod.py).
    """

    key: str  # unique: the prim path (or the prototype's path for instances)
    positions: np.ndarray  # (V, 3) float32
    normals: np.ndarray  # (V, 3) float32, unit length
    indices: np.ndarray  # (T, 3) uint32, counter-clockwise front faces (right-handed)
    uvs: np.ndarray | None = None  # (V, 2) float32
    colors: np.ndarray | None = None  # (V, 3) float32 per vertex: displayColor, or the primvar a material reads
    version: int = 0
    bounds_min: np.ndarray = field(default_factory=lambda: np.zeros(3, np.float32))
    bounds_max: np.ndarray = field(default_factory=lambda: np.zeros(3, np.float32))
    segments: int = 0  # around the axis of a round implicit gprim; 0 for meshes and flat shapes
    revolution_radius: float = 0.0  # largest distance of the surface from that axis (object space)
    coarser: list[MeshGeometry] = field(default_factory=list)  # finest first, same key and version
    skin: SkinBinding | None = None  # skinned on the GPU: positions and normals are the rest pose's

    @property
    def triangle_count(self) -> int:
        return int(self.indices.shape[0])


@dataclass
class DrawItem:
    """One visible gprim (or one instance of it) at the evaluated time."""

    path: str  # prim path; for PointInstancer instances "<instancer>[i]/<proto path>"
    geometry_key: str
    world: np.ndarray  # (4, 4) float32 object -> world
    material: Material
    double_sided: bool = False
    reflection_amount: float | None = None  # `reflection:amount`, overrides Fresnel weight
    world_bounds_min: np.ndarray = field(default_factory=lambda: np.zeros(3, np.float32))
    world_bounds_max: np.ndarray = field(default_factory=lambda: np.zeros(3, np.float32))

    @property
    def reflective(self) -> bool:
        """SPEC §2: metallic >= 0.5 or reflection:amount > 0."""
        return self.material.metallic >= 0.5 or (self.reflection_amount or 0.0) > 0.0

    @property
    def world_center(self) -> np.ndarray:
        return 0.5 * (self.world_bounds_min + self.world_bounds_max)

    @cached_property
    def normal_matrix(self) -> np.ndarray:
        """(3, 3) float64 (M^-1)^T of the upper 3 x 3 of `world`: carries normals to world."""
        return np.linalg.inv(np.asarray(self.world, np.float64)[:3, :3]).T

    @cached_property
    def instance_row(self) -> np.ndarray:
        """(INSTANCE_ROW_FLOATS,) float32: `world` and `normal_matrix` (in the upper 3 x 3 of a 4 x 4)
        as two GL mat4 (column-major), the row the mesh passes read for this item (shading/instances.py)."""
        normal = np.eye(4)
        normal[:3, :3] = self.normal_matrix
        return np.concatenate([np.asarray(self.world, np.float32).T.ravel(), normal.astype(np.float32).T.ravel()])

    @cached_property
    def mirrored(self) -> bool:
        """det M < 0: the transform turns counter-clockwise front faces clockwise."""
        return bool(np.linalg.det(np.asarray(self.world, np.float64)[:3, :3]) < 0.0)


@dataclass
class Light:
    """A UsdLux light other than DomeLight.

    `radiance` is color * intensity * 2^exposure (already divided by area when normalize is on):
    the radiance of a sphere/rect light's surface, or the irradiance a distant light delivers to
    a surface facing it.
    """

    path: str
    type: str  # "distant" | "sphere" | "rect"
    radiance: Vec3
    position: Vec3 = (0.0, 0.0, 0.0)  # world
    direction: Vec3 = (0.0, 0.0, -1.0)  # world, the way light travels (the prim's -Z)
    radius: float = 0.5  # sphere light radius, world units
    width: float = 1.0  # rect light size, world units
    height: float = 1.0
    angle: float = 0.53  # distant light angular diameter, degrees
    diffuse: float = 1.0  # UsdLux inputs:diffuse / inputs:specular multipliers
    specular: float = 1.0
    world: np.ndarray = field(default_factory=lambda: np.eye(4, dtype=np.float32))
    shadow: bool = True  # False for the fallback camera light


@dataclass
class Sky:
    """The DomeLight: constant radiance, or radiance times a lat-long texture."""

    path: str
    radiance: Vec3  # color * intensity * 2^exposure
    texture_file: str | None = None
    diffuse: float = 1.0  # UsdLux inputs:diffuse: scales the dome's diffuse lighting (its SH9)
    # world -> dome-local rotation (3x3) applied to a direction before the lat-long lookup
    world_to_local: np.ndarray = field(default_factory=lambda: np.eye(3, dtype=np.float32))


@dataclass
class Camera:
    """A UsdGeom.Camera. Aperture and focal length are in the same (tenth of scene unit) units;
    only their ratios matter for perspective. The horizontal aperture fits the image width."""

    path: str
    world: np.ndarray  # (4, 4) float32 camera -> world; looks down its -Z, up +Y
    projection: str = "perspective"  # or "orthographic"
    focal_length: float = 50.0
    horizontal_aperture: float = 20.955
    vertical_aperture: float = 15.2908
    horizontal_offset: float = 0.0
    vertical_offset: float = 0.0
    near: float = 1.0
    far: float = 1000000.0


@dataclass
class ProbeDef:
    """A reflection probe (SPEC §2). Boxes are in the probe prim's local space; `world` maps them
    to the render world (an oriented box when rotated)."""

    path: str
    position: np.ndarray  # (3,) float32 capture position, render world
    world: np.ndarray  # (4, 4) float32 probe local -> render world
    box_min: np.ndarray | None = None  # parallax proxy box, local; None = infinite
    box_max: np.ndarray | None = None
    influence_min: np.ndarray | None = None  # defaults to the proxy box
    influence_max: np.ndarray | None = None
    blend_distance: float = 0.5
    priority: int = 0
    resolution: int = 256
    near: float = 0.05
    far: float = 1000.0
    update: str = "everyFrame"  # everyFrame | once | everyNFrames | timeSliced
    interval: int = 1
    owner: str | None = None  # gprim path hidden from this probe's capture
    automatic: bool = False
    applies_to: str | None = None  # automatic probes shade only this gprim

    @property
    def bounded(self) -> bool:
        return self.influence_min is not None and self.influence_max is not None

    @cached_property
    def influence_world_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The render-world axis-aligned bounds (lo, hi) of the influence box (bounded probes)."""
        assert self.influence_min is not None and self.influence_max is not None  # what `bounded` means
        return transform_bounds(np.asarray(self.world, np.float64), self.influence_min, self.influence_max)


@dataclass
class SceneFrame:
    """Everything the renderer needs for one time code."""

    time: float
    time_held: bool  # True when the time lies outside [start, end]: USD's held values
    geometries: dict[str, MeshGeometry]
    items: list[DrawItem]
    lights: list[Light]
    sky: Sky | None
    cameras: dict[str, Camera]  # path -> camera, in traversal order
    probes: list[ProbeDef]
    bounds_min: np.ndarray
    bounds_max: np.ndarray
    # stage -> render world (identity for Y-up; the Z-up rotation otherwise)
    stage_to_world: np.ndarray = field(default_factory=lambda: np.eye(4, dtype=np.float32))
    # (2 L, 6) float32 line vertices (world position, linear colour) of draw-mode bounds and origins
    lines: np.ndarray = field(default_factory=lambda: np.zeros((0, 6), np.float32))
    poses: dict[str, SkinPose] = field(default_factory=dict)  # geometry key -> its pose (geometries with a skin)

    @property
    def triangle_count(self) -> int:
        return sum(self.geometries[i.geometry_key].triangle_count for i in self.items)
