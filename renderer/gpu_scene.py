"""The GPU side of one scene: vertex/index buffers per geometry and textures per file, kept in step
with the evaluated SceneFrame by key and version (static geometry is uploaded once; a geometry
whose version changed is re-uploaded; one that left the scene is released)."""

from __future__ import annotations

from dataclasses import dataclass, field

import moderngl
import numpy as np
import OpenImageIO as oiio

from .culling.clusters import Clusters, build_clusters
from .culling.shading_rate import mean_triangle_area
from .gl.constants import VERTEX_FLOATS
from .gpu_skinning import GpuSkin, SkinPrograms
from .scene.assets import outer_file
from .scene.cache import SceneCache, content_key, file_digest
from .scene.mesh import vertex_tangents
from .scene.types import INSTANCE_ROW_FLOATS, MeshGeometry, SceneFrame, SkinPose, TextureRef

# Interleaved vertex: position (3f), normal (3f), uv (2f), displayColor (3f) = VERTEX_FLOATS floats
VERTEX_FORMAT = "3f 3f 2f 3f"
VERTEX_ATTRIBUTES = ("in_position", "in_normal", "in_uv", "in_color")
CLUSTER_FIELDS = ("first", "count", "centre", "radius", "cone_axis", "cone_angle")  # Clusters, in order
# A DrawItem.instance_row (two column-major mat4) as the per-instance attributes (divisor 1) of the
# programs that read them (mesh_transform.vert drawing frames, six-pass captures and shadow maps):
# attribute -> (byte offset of its first column, columns, format of one column). The normal matrix
# is the xyz of the second mat4's first three columns.
INSTANCE_ROW_BYTES = 4 * INSTANCE_ROW_FLOATS
INSTANCE_ATTRIBUTES = {"in_model": (0, 4, "4f"), "in_normalMatrix": (64, 3, "3f")}


@dataclass
class GpuGeometry:
    version: int
    vbo: moderngl.Buffer
    ibo: moderngl.Buffer
    triangle_count: int
    has_colors: bool  # per-vertex displayColor present
    clusters: Clusters | None  # triangle clusters for per-face culling (large meshes)
    # bounding sphere in object space, for per-face culling
    centre: np.ndarray
    radius: float
    triangle_area: float  # mean, object space (culling/shading_rate.py)
    # by program name: the program, its vertex array and the instance rows its per-instance attributes read
    vaos: dict[int, tuple[moderngl.Program, moderngl.VertexArray, moderngl.Buffer | None]]
    segments: int = 0  # round implicit gprims: segments around the axis (scene/shapes.py)
    revolution_radius: float = 0.0  # round implicit gprims: largest distance from the axis
    coarser: list[GpuGeometry] = field(default_factory=list)  # coarser levels, finest first (culling/lod.py)
    source: MeshGeometry | None = None  # kept for the tangents, made when a normal-mapped program first draws it
    tangents: moderngl.Buffer | None = None  # (V, 4) float32 in_tangent (mesh.vertex_tangents)
    skin: GpuSkin | None = None  # skinned on the GPU: `vbo` holds the last pose's positions and normals
    pose: SkinPose | None = None  # that pose
    poses: int = 0  # poses written so far: what the vertex buffer holds changes with it (passes/shadow.py)

    def posed(self, pose: SkinPose) -> None:
        """Skin the vertex buffer to `pose` (once per pose), its culling bounds the pose's: one
        cluster of every triangle without a normal cone, in the pose's bounding sphere."""
        assert self.skin is not None
        if pose is self.pose:
            return
        self.skin.pose(pose)
        self.pose, self.poses = pose, self.poses + 1
        lo, hi = np.asarray(pose.bounds_min, np.float64), np.asarray(pose.bounds_max, np.float64)
        self.centre, self.radius = 0.5 * (lo + hi), 0.5 * float(np.linalg.norm(hi - lo))
        self.clusters = Clusters(first=np.zeros(1, np.int64), count=np.full(1, self.triangle_count, np.int64),
                                 centre=self.centre[None], radius=np.array([self.radius]),
                                 cone_axis=np.array([[0.0, 1.0, 0.0]]), cone_angle=np.array([np.pi]))

    def vao(self, ctx: moderngl.Context, program: moderngl.Program, rows: moderngl.Buffer | None = None) -> moderngl.VertexArray:
        """This geometry's vertex array for `program`, its per-instance attributes (if it reads
        them) reading the instance rows `rows` (shading/instances.py InstanceRows); rebuilt when a
        released program's GL name has passed to another (ForwardPrograms.trim)."""
        cached = self.vaos.get(program.glo)
        if cached is not None and cached[0] is program:
            vao, attached = cached[1], cached[2]
            if attached is not rows and "in_model" in program:
                self._attach_rows(vao, program, rows)
                self.vaos[program.glo] = (program, vao, rows)
            return vao
        if cached is not None:
            cached[1].release()
        used = [name for name in VERTEX_ATTRIBUTES if name in program]
        # attributes a program does not read are skipped as padding ("3f" -> "12x")
        fmt = " ".join(f if name in used else f"{int(f[:-1]) * 4}x"
                       for f, name in zip(VERTEX_FORMAT.split(), VERTEX_ATTRIBUTES))
        buffers = [(self.vbo, fmt, *used)]
        if "in_tangent" in program:
            buffers.append((self.tangent_buffer(ctx), "4f", "in_tangent"))
        vao = ctx.vertex_array(program, buffers, index_buffer=self.ibo, index_element_size=4)
        if "in_model" in program:
            self._attach_rows(vao, program, rows)
        self.vaos[program.glo] = (program, vao, rows)
        return vao

    @staticmethod
    def _attach_rows(vao: moderngl.VertexArray, program: moderngl.Program, rows: moderngl.Buffer | None) -> None:
        assert rows is not None, "a program reading instance rows as attributes draws with its pass's rows"
        for name, (offset, columns, fmt) in INSTANCE_ATTRIBUTES.items():
            if name not in program:  # a depth-only program reads no normals
                continue
            attribute = program[name]
            assert isinstance(attribute, moderngl.Attribute)
            location = attribute.location
            for k in range(columns):
                vao.bind(location + k, "f", rows, fmt, offset=offset + 16 * k, stride=INSTANCE_ROW_BYTES, divisor=1)

    def tangent_buffer(self, ctx: moderngl.Context) -> moderngl.Buffer:
        """The per-vertex tangents, a buffer of their own: only normal-mapped draws read them (a
        skinned geometry's are posed from then on)."""
        if self.tangents is None:
            assert self.source is not None  # upload_geometry keeps it
            g = self.source
            rest = vertex_tangents(g.positions, g.normals, g.uvs, g.indices)
            self.tangents = ctx.buffer(rest.tobytes())
            if self.skin is not None:  # posed with the vertices from now on
                self.skin.carry_tangents(rest, self.tangents)
        return self.tangents

    def release(self) -> None:
        for _, vao, _ in self.vaos.values():
            vao.release()
        if self.skin is not None:
            self.skin.release()
        self.vbo.release()
        if self.tangents is not None:
            self.tangents.release()
        self.ibo.release()
        for level in self.coarser:
            level.release()

    @property
    def nbytes(self) -> int:
        tangent_bytes = self.tangents.size if self.tangents is not None else 0
        skin_bytes = self.skin.nbytes if self.skin is not None else 0
        return self.vbo.size + self.ibo.size + tangent_bytes + skin_bytes + sum(level.nbytes for level in self.coarser)


def interleave(geometry: MeshGeometry) -> np.ndarray:
    """(V, 11) float32 rows of position, normal, uv, colour (uv 0 and colour 1 when absent)."""
    count = geometry.positions.shape[0]
    uvs = geometry.uvs if geometry.uvs is not None else np.zeros((count, 2), np.float32)
    colors = geometry.colors if geometry.colors is not None else np.ones((count, 3), np.float32)
    rows = np.ascontiguousarray(np.hstack([geometry.positions, geometry.normals, uvs, colors]).astype(np.float32))
    assert rows.shape[1] == VERTEX_FLOATS  # the stride skin_vertices.comp writes
    return rows


Clustered = tuple[np.ndarray, Clusters, float]  # reordered indices, clusters, mean triangle area


def clustered(geometry: MeshGeometry, cache: SceneCache | None, built: dict[str, Clustered]) -> Clustered:
    """build_clusters of the geometry and its mean_triangle_area, under the hash of its positions
    and indices: from `built` (what this upload made so far: meshes of one content, such as the
    copies of a model placed by their own transforms, are clustered once), else from `cache` when
    the entry is there, else built (and put into both). The arrays are shared, never written."""
    key = content_key("clusters", [np.ascontiguousarray(geometry.positions, np.float32).tobytes(),
                                   np.ascontiguousarray(geometry.indices, np.uint32).tobytes()])
    if key in built:
        return built[key]
    entry = cache.get(key) if cache is not None else None
    if cache is not None and entry is not None:
        try:
            built[key] = entry["indices"], Clusters(*(entry[name] for name in CLUSTER_FIELDS)), float(entry["triangle_area"])
            return built[key]
        except (KeyError, TypeError, ValueError) as error:
            cache.discard(key, f"{type(error).__name__}: {error}")
    indices, clusters = build_clusters(geometry.positions, geometry.indices)
    area = mean_triangle_area(geometry.positions, geometry.indices)
    if cache is not None:
        cache.put(key, {"indices": indices, "triangle_area": np.array(area),
                        **{name: getattr(clusters, name) for name in CLUSTER_FIELDS}})
    built[key] = indices, clusters, area
    return built[key]


def upload_geometry(ctx: moderngl.Context, geometry: MeshGeometry, cache: SceneCache | None = None,
                    skinning: SkinPrograms | None = None, built: dict[str, Clustered] | None = None) -> GpuGeometry:
    """Buffers and culling clusters of `geometry` and of each of its coarser levels (clusters
    as `clustered` finds them, `built` shared by the uploads of one batch). A skinned geometry
    (with `skinning`) keeps its triangle order, its clusters are its pose's (GpuGeometry.posed)."""
    built = {} if built is None else built
    vertices = interleave(geometry)
    vbo = ctx.buffer(vertices.tobytes())
    skin = None
    if geometry.skin is not None:
        assert skinning is not None  # GpuScene gives its programs
        skin = GpuSkin(ctx, skinning, geometry.skin, geometry.normals, vbo)
        indices, clusters = geometry.indices, None
        triangle_area = mean_triangle_area(geometry.positions, geometry.indices)
    else:
        indices, clusters, triangle_area = clustered(geometry, cache, built)
    indices = np.ascontiguousarray(np.asarray(indices, np.uint32))
    lo = np.asarray(geometry.bounds_min, np.float64)
    hi = np.asarray(geometry.bounds_max, np.float64)
    return GpuGeometry(
        version=geometry.version,
        vbo=vbo,
        ibo=ctx.buffer(indices.tobytes()),
        triangle_count=int(indices.shape[0]),
        has_colors=geometry.colors is not None,
        clusters=clusters,
        centre=0.5 * (lo + hi),
        radius=0.5 * float(np.linalg.norm(hi - lo)),
        triangle_area=triangle_area,
        vaos={},
        segments=geometry.segments,
        revolution_radius=geometry.revolution_radius,
        coarser=[upload_geometry(ctx, level, cache, built=built) for level in geometry.coarser],
        source=geometry,
        skin=skin,
    )


class GpuScene:
    """Buffers and textures of one scene on one context."""

    def __init__(self, ctx: moderngl.Context, skinning: SkinPrograms, cache: SceneCache | None = None):
        self.ctx = ctx
        self.skinning = skinning  # the engine's: compiled once for every scene
        self.cache = cache  # clusters and decoded textures kept on disk between processes
        self.geometries: dict[str, GpuGeometry] = {}
        self.textures: dict[tuple, moderngl.Texture] = {}
        self.uploads = 0  # geometry uploads so far (static geometry counts once)

    def sync(self, frame: SceneFrame) -> None:
        """Bring the buffers in step with the frame: `upload`, then `pose`."""
        self.upload(frame)
        self.pose(frame)

    def upload(self, frame: SceneFrame) -> None:
        """Upload new or changed geometry; release geometry no longer in the frame."""
        wanted = {item.geometry_key for item in frame.items}
        for key in list(self.geometries):
            if key not in frame.geometries:
                self.geometries.pop(key).release()
        built: dict[str, Clustered] = {}  # this frame's clusters by content
        for key in wanted:
            geometry = frame.geometries[key]
            current = self.geometries.get(key)
            if current is not None and current.version == geometry.version:
                continue
            if current is not None:
                current.release()
            self.geometries[key] = self._upload(geometry, built)

    def pose(self, frame: SceneFrame) -> None:
        """Skin the skinned geometries (uploaded) to the frame's poses, each pose once."""
        for key, pose in frame.poses.items():
            self.geometries[key].posed(pose)

    def _upload(self, geometry: MeshGeometry, built: dict[str, Clustered]) -> GpuGeometry:
        self.uploads += 1
        return upload_geometry(self.ctx, geometry, self.cache, self.skinning, built)

    def texture(self, ref: TextureRef) -> moderngl.Texture | None:
        """The texture of a UsdUVTexture, linear RGBA16F with mipmaps; None if unreadable."""
        key = (ref.file, ref.color_space, ref.wrap_s, ref.wrap_t)
        if key not in self.textures:
            pixels = self._decoded(ref)
            if pixels is None:
                return None
            height, width = pixels.shape[:2]
            texture = self.ctx.texture((width, height), 4, pixels.tobytes(), dtype="f2")
            texture.build_mipmaps()
            texture.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
            texture.repeat_x = ref.wrap_s == "repeat"  # mirror folds st in the shader, within [0, 1]
            texture.repeat_y = ref.wrap_t == "repeat"
            self.textures[key] = texture
        return self.textures[key]

    def _decoded(self, ref: TextureRef) -> np.ndarray | None:
        """(H, W, 4) float16 linear pixels of the file (load_texture_pixels), from the cache under
        the hash of the file's bytes and the colour space when the entry is there."""
        if self.cache is None:
            pixels = load_texture_pixels(ref.file, ref.color_space)
            return None if pixels is None else pixels.astype(np.float16)
        inner = ref.file if ref.file.endswith("]") else ""  # a file inside a package: its name too
        try:
            key = content_key("texture", [inner, file_digest(outer_file(ref.file)), ref.color_space])
        except OSError:
            return None  # unreadable, as load_texture_pixels would find
        entry = self.cache.get(key)
        if entry is not None and "pixels" in entry:
            return entry["pixels"]
        pixels = load_texture_pixels(ref.file, ref.color_space)
        if pixels is None:
            return None
        half = pixels.astype(np.float16)
        self.cache.put(key, {"pixels": half})
        return half

    @property
    def nbytes(self) -> int:
        texture_bytes = sum(t.width * t.height * 8 * 4 // 3 for t in self.textures.values())
        return sum(g.nbytes for g in self.geometries.values()) + texture_bytes

    def release(self) -> None:
        for geometry in self.geometries.values():
            geometry.release()
        for texture in self.textures.values():
            texture.release()
        self.geometries.clear()
        self.textures.clear()


def srgb_to_linear(values: np.ndarray) -> np.ndarray:
    """The sRGB EOTF: c / 12.92 below 0.04045, ((c + 0.055) / 1.055)^2.4 above."""
    return np.where(values <= 0.04045, values / 12.92, ((values + 0.055) / 1.055) ** 2.4)


def load_texture_pixels(path: str, color_space: str = "auto") -> np.ndarray | None:
    """(H, W, 4) float32 linear pixels, row 0 = the file's top row, RGB unassociated from alpha (as
    UsdUVTexture reads them: a cutout's or decal's colour is kept where alpha < 1). `sRGB`, and `auto`
    for 8-bit files, decode RGB from sRGB; `raw`, and `auto` for 16-bit and float files, take it as
    linear (Hio's rule); alpha is always linear."""
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)
    image = oiio.ImageInput.open(path, config)
    if image is None:
        return None
    try:
        spec = image.spec()
        pixels = image.read_image(0, 0, 0, min(spec.nchannels, 4), oiio.FLOAT)
    finally:
        image.close()
    if pixels is None:
        return None
    pixels = np.asarray(pixels, np.float32).reshape(spec.height, spec.width, -1)
    decode_srgb = color_space == "sRGB" or (color_space == "auto" and spec.format.basetype == oiio.UINT8)
    channels = pixels.shape[2]
    if channels == 1:
        pixels = np.repeat(pixels, 3, axis=2)
    elif channels == 2:  # luminance + alpha
        pixels = np.concatenate([np.repeat(pixels[..., :1], 3, axis=2), pixels[..., 1:]], axis=2)
    if decode_srgb:
        pixels[..., :3] = srgb_to_linear(pixels[..., :3])
    if pixels.shape[2] == 3:
        pixels = np.concatenate([pixels, np.ones(pixels.shape[:2] + (1,), np.float32)], axis=2)
    return pixels
