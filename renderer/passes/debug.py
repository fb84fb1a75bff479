"""Probe placement aids drawn over a frame: each probe's proxy box (its colour) and influence box
(the same colour at half brightness) as wireframes, oriented by the probe prim's transform."""

from __future__ import annotations

import itertools

import moderngl
import numpy as np

from ..gl.shaders import load_program
from ..gl.uniforms import gl_matrix, uniform
from ..shading.environment import debug_color

# the 12 edges of a box as pairs of corner indices (corner k has bit 0 -> x, bit 1 -> y, bit 2 -> z)
BOX_EDGES = [(a, b) for a, b in itertools.combinations(range(8), 2) if bin(a ^ b).count("1") == 1]


def box_lines(world: np.ndarray, lo, hi, color) -> np.ndarray:
    """(24, 6) float32 line vertices (position, colour) of an oriented box."""
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    corners = np.array([[hi[0] if k & 1 else lo[0], hi[1] if k & 2 else lo[1], hi[2] if k & 4 else lo[2], 1.0] for k in range(8)])
    world_corners = (np.asarray(world, np.float64) @ corners.T).T[:, :3]
    vertices = [np.concatenate([world_corners[i], color]) for edge in BOX_EDGES for i in edge]
    return np.asarray(vertices, np.float32)


class ProbeBoxesPass:
    def __init__(self, ctx: moderngl.Context):
        self.ctx = ctx
        self.program = load_program(ctx, "debug_lines.vert", "debug_lines.frag")

    def draw(self, probes, view_projection: np.ndarray) -> None:
        """Wireframes of every bounded probe, on top of the frame (no depth test)."""
        parts = []
        for probe in probes:
            color = np.asarray(debug_color(probe.path))
            if probe.box_min is not None and probe.box_max is not None:
                parts.append(box_lines(probe.world, probe.box_min, probe.box_max, color))
            if probe.bounded:
                parts.append(box_lines(probe.world, probe.influence_min, probe.influence_max, 0.5 * color))
        if not parts:
            return
        vertices = np.concatenate(parts)
        buffer = self.ctx.buffer(vertices.tobytes())
        vao = self.ctx.vertex_array(self.program, [(buffer, "3f 3f", "in_position", "in_color")])
        uniform(self.program, "u_viewProj").value = gl_matrix(view_projection)
        self.ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE | moderngl.BLEND)
        vao.render(moderngl.LINES)
        vao.release()
        buffer.release()

    def release(self) -> None:
        self.program.release()
