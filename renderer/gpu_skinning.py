"""UsdSkel skinning on the GPU, once per frame.

A skinned mesh (scene/types.py SkinBinding) uploads its rest points, joint influences, blend-shape
offsets and, where it authors no normals, its point triangles once; each frame then uploads only
its pose (SkinPose: one matrix pair per joint, in a texture, the blend-shape weights, the
skeleton -> mesh matrix) and two compute dispatches write the posed positions and normals into the geometry's own
vertex buffer (skin_points.comp per point into an image, then skin_vertices.comp per vertex), which every pass
of the frame (frame, shadow map, shadow cubes, probe captures) then draws unchanged.
"""

from __future__ import annotations

import moderngl
import numpy as np

from .gl.constants import SKIN_GROUP_SIZE, SKIN_POINTS_IMAGE, SKIN_POINTS_WIDTH, SkinBuffer, TextureUnit
from .gl.shaders import load_compute
from .scene.types import SkinBinding, SkinPose


class SkinPrograms:
    """The skinning compute shaders of one context, compiled when first used."""

    def __init__(self, ctx: moderngl.Context):
        self.ctx = ctx
        self._shaders: dict[tuple[str, bool, bool], moderngl.ComputeShader] = {}

    def get(self, name: str, authored_normals: bool = False, tangents: bool = False) -> moderngl.ComputeShader:
        key = (name, authored_normals, tangents)
        if key not in self._shaders:
            defines = {"AUTHORED_NORMALS": authored_normals, "TANGENTS": tangents} if name == "skin_vertices.comp" else {}
            self._shaders[key] = load_compute(self.ctx, name, defines)
        return self._shaders[key]

    def release(self) -> None:
        for shader in self._shaders.values():
            shader.release()
        self._shaders.clear()


def adjacency(point_triangles: np.ndarray, point_count: int) -> tuple[np.ndarray, np.ndarray]:
    """(P + 1,) starts and the triangles around each point, point by point (CSR)."""
    points = point_triangles.reshape(-1).astype(np.int64)
    triangles = np.repeat(np.arange(len(point_triangles)), 3)
    order = np.argsort(points, kind="stable")
    starts = np.concatenate([[0], np.cumsum(np.bincount(points, minlength=point_count))])
    return starts.astype(np.int32), triangles[order].astype(np.int32)


def vec4_rows(values: np.ndarray, w: np.ndarray | float = 0.0) -> np.ndarray:
    """(N, 3) -> (N, 4) float32 with `w` in the fourth column (std430 vec4 arrays)."""
    out = np.empty((len(values), 4), np.float32)
    out[:, :3] = values
    out[:, 3] = w
    return out


class GpuSkin:
    """One skinned geometry's buffers; `pose` writes its vertex buffer `vertices` for a pose."""

    def __init__(self, ctx: moderngl.Context, programs: SkinPrograms, binding: SkinBinding, normals: np.ndarray,
                 vertices: moderngl.Buffer):
        self.ctx = ctx
        self.programs = programs
        self.binding = binding
        self.points = len(binding.rest_points)
        self.influences = binding.joint_indices.shape[1]
        self.vertex_count = len(binding.vertex_points)
        self.vertices = vertices
        influences = np.stack([binding.joint_indices.astype(np.float32), binding.joint_weights], axis=-1)
        static = {
            SkinBuffer.REST_POINTS: vec4_rows(binding.rest_points),
            SkinBuffer.INFLUENCES: influences,
            SkinBuffer.SHAPE_STARTS: binding.shape_starts,
            SkinBuffer.SHAPE_OFFSETS: vec4_rows(binding.shape_offsets, binding.shape_index.astype(np.float32)),
            SkinBuffer.VERTEX_POINTS: binding.vertex_points,
        }
        if binding.authored_normals:
            static[SkinBuffer.REST_NORMALS] = vec4_rows(normals)
        else:
            starts, adjacent = adjacency(binding.point_triangles, self.points)
            static.update({SkinBuffer.POINT_TRIANGLES: binding.point_triangles, SkinBuffer.ADJACENCY_STARTS: starts,
                           SkinBuffer.ADJACENT: adjacent})
        # an empty array still binds a buffer (GL has no zero-sized ones)
        self.buffers = {slot: ctx.buffer(np.ascontiguousarray(data).tobytes() or bytes(4)) for slot, data in static.items()}
        self.skinned = ctx.texture((SKIN_POINTS_WIDTH, -(-self.points // SKIN_POINTS_WIDTH)), 4, dtype="f4")
        self.shape_weights = ctx.buffer(reserve=4 * max(int(binding.shape_index.max(initial=-1)) + 1, 1))
        self.joints: moderngl.Texture | None = None  # (3 J, 2) RGBA32F, made for the first pose
        self.tangents: moderngl.Buffer | None = None  # the geometry's tangent buffer, once a draw reads it
        self.last: SkinPose | None = None

    def carry_tangents(self, rest: np.ndarray, tangents: moderngl.Buffer) -> None:
        """From now on also write `tangents` ((V, 4) float32) from the `rest` tangents, starting
        with the pose the vertex buffer holds."""
        self.buffers[SkinBuffer.REST_TANGENTS] = self.ctx.buffer(np.ascontiguousarray(rest, np.float32).tobytes())
        self.tangents = tangents
        if self.last is not None:
            self.pose(self.last)

    def pose(self, pose: SkinPose) -> None:
        """Write the posed positions and normals (and tangents, once carried) into the vertex buffer."""
        self.last = pose
        count = len(pose.joints)
        texels = np.zeros((2, count, 3, 4), np.float32)  # rows of the column-vector matrices: columns of the row-vector ones
        texels[0] = pose.joints[:, :, :3].transpose(0, 2, 1)
        texels[1, :, :, :3] = pose.joint_normals.transpose(0, 2, 1)
        if self.joints is None or self.joints.width != 3 * count:
            if self.joints is not None:
                self.joints.release()
            self.joints = self.ctx.texture((3 * count, 2), 4, dtype="f4")
        self.joints.write(texels.tobytes())
        self.joints.use(int(TextureUnit.SKIN_JOINTS))
        if len(pose.shape_weights):
            self.shape_weights.write(pose.shape_weights.astype(np.float32).tobytes())
        self.shape_weights.bind_to_storage_buffer(int(SkinBuffer.SHAPE_WEIGHTS))
        for slot, buffer in self.buffers.items():
            buffer.bind_to_storage_buffer(int(slot))
        self.vertices.bind_to_storage_buffer(int(SkinBuffer.VERTICES))
        if self.tangents is not None:
            self.tangents.bind_to_storage_buffer(int(SkinBuffer.TANGENTS))
        self.skinned.bind_to_image(SKIN_POINTS_IMAGE, read=False, write=True)
        self.skinned.use(int(TextureUnit.SKIN_POINTS))
        points = self.programs.get("skin_points.comp")
        points["u_joints"] = int(TextureUnit.SKIN_JOINTS)
        points["u_count"] = self.points
        points["u_influences"] = self.influences
        skel_to_mesh = tuple(pose.skel_to_mesh.astype(float).ravel())  # row-vector S: GL's column-major S
        points["u_skelToMesh"] = skel_to_mesh
        points.run(-(-self.points // SKIN_GROUP_SIZE))
        self.ctx.memory_barrier(moderngl.TEXTURE_FETCH_BARRIER_BIT)
        vertices = self.programs.get("skin_vertices.comp", self.binding.authored_normals, self.tangents is not None)
        vertices["u_count"] = self.vertex_count
        for name, value in (("u_influences", self.influences), ("u_skelToMesh", skel_to_mesh),
                            ("u_joints", int(TextureUnit.SKIN_JOINTS)), ("u_skinnedPoints", int(TextureUnit.SKIN_POINTS))):
            if name in vertices:  # the variants that skin directions read them
                vertices[name] = value
        if self.binding.authored_normals:
            vertices["u_meshNormal"] = tuple(pose.mesh_normal.astype(float).ravel())
        vertices.run(-(-self.vertex_count // SKIN_GROUP_SIZE))
        self.ctx.memory_barrier(moderngl.VERTEX_ATTRIB_ARRAY_BARRIER_BIT | moderngl.SHADER_STORAGE_BARRIER_BIT)

    @property
    def nbytes(self) -> int:
        joint_bytes = self.joints.width * 2 * 16 if self.joints is not None else 0
        image_bytes = self.skinned.width * self.skinned.height * 16
        return sum(b.size for b in self.buffers.values()) + self.shape_weights.size + joint_bytes + image_bytes

    def release(self) -> None:
        for buffer in self.buffers.values():
            buffer.release()
        self.shape_weights.release()
        self.skinned.release()
        if self.joints is not None:
            self.joints.release()
