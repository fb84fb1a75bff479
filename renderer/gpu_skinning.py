"""UsdSkel skinning on the GPU, once per frame.

A skinned mesh (scene/types.py SkinBinding) uploads its rest points, joint influences, blend-shape
offsets and, where it authors no normals, its point triangles once; each frame then uploads only
its pose (SkinPose: one matrix pair per joint, the blend-shape weights, the skeleton -> mesh
matrix) and two compute dispatches write the posed positions and normals into the geometry's own
vertex buffer (skin_points.comp per point, then skin_vertices.comp per vertex), which every pass
of the frame (frame, shadow map, shadow cubes, probe captures) then draws unchanged.
"""

from __future__ import annotations

import moderngl
import numpy as np

from .gl.constants import SKIN_GROUP_SIZE, SkinBuffer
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
        self.buffers[SkinBuffer.SKINNED_POINTS] = ctx.buffer(reserve=16 * max(self.points, 1))
        self.pose_buffers = {SkinBuffer.JOINTS: ctx.buffer(reserve=128), SkinBuffer.SHAPE_WEIGHTS: ctx.buffer(reserve=4)}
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
        joints = np.zeros((len(pose.joints), 2, 4, 4), np.float32)
        joints[:, 0] = pose.joints  # row-vector matrices: as GL's column-major mat4, the column-vector one
        joints[:, 1, :3, :3] = pose.joint_normals
        joints[:, 1, 3, 3] = 1.0
        self._write(SkinBuffer.JOINTS, joints.tobytes())
        self._write(SkinBuffer.SHAPE_WEIGHTS, pose.shape_weights.astype(np.float32).tobytes() or bytes(4))
        for slot, buffer in (*self.buffers.items(), *self.pose_buffers.items()):
            buffer.bind_to_storage_buffer(int(slot))
        self.vertices.bind_to_storage_buffer(int(SkinBuffer.VERTICES))
        if self.tangents is not None:
            self.tangents.bind_to_storage_buffer(int(SkinBuffer.TANGENTS))
        points = self.programs.get("skin_points.comp")
        points["u_count"] = self.points
        points["u_influences"] = self.influences
        points["u_skelToMesh"] = tuple(pose.skel_to_mesh.astype(float).ravel())  # row-vector S: GL's column-major S
        points.run(-(-self.points // SKIN_GROUP_SIZE))
        self.ctx.memory_barrier(moderngl.SHADER_STORAGE_BARRIER_BIT)
        vertices = self.programs.get("skin_vertices.comp", self.binding.authored_normals, self.tangents is not None)
        vertices["u_count"] = self.vertex_count
        for name, value in (("u_influences", self.influences), ("u_skelToMesh", tuple(pose.skel_to_mesh.astype(float).ravel()))):
            if name in vertices:  # the variants that skin directions read them
                vertices[name] = value
        if self.binding.authored_normals:
            vertices["u_meshNormal"] = tuple(pose.mesh_normal.astype(float).ravel())
        vertices.run(-(-self.vertex_count // SKIN_GROUP_SIZE))
        self.ctx.memory_barrier(moderngl.VERTEX_ATTRIB_ARRAY_BARRIER_BIT | moderngl.SHADER_STORAGE_BARRIER_BIT)

    def _write(self, slot: SkinBuffer, data: bytes) -> None:
        buffer = self.pose_buffers[slot]
        if buffer.size < len(data):
            buffer.release()
            buffer = self.pose_buffers[slot] = self.ctx.buffer(reserve=len(data))
        buffer.write(data)

    @property
    def nbytes(self) -> int:
        return sum(b.size for b in (*self.buffers.values(), *self.pose_buffers.values()))

    def release(self) -> None:
        for buffer in (*self.buffers.values(), *self.pose_buffers.values()):
            buffer.release()
