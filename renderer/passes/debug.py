"""Lines drawn into a frame: the draw-mode stand-ins' bounds and origins (scene/draw_modes.py),
depth-tested with the scene, and the probe placement aids on top of it: each probe's proxy box
(its colour) and influence box (the same colour at half brightness) as wireframes, oriented by
the probe prim's transform."""

from __future__ import annotations

import moderngl
import numpy as np

from ..gl.shaders import load_program
from ..gl.uniforms import gl_matrix, uniform
from ..scene.draw_modes import box_lines
from ..shading.environment import debug_color


def probe_box_lines(probes) -> np.ndarray:
    """(N, 6) line vertices of every bounded probe's boxes."""
    parts = [np.zeros((0, 6), np.float32)]
    for probe in probes:
        color = np.asarray(debug_color(probe.path))
        if probe.box_min is not None and probe.box_max is not None:
            parts.append(box_lines(probe.world, probe.box_min, probe.box_max, color))
        if probe.bounded:
            parts.append(box_lines(probe.world, probe.influence_min, probe.influence_max, 0.5 * color))
    return np.concatenate(parts)


class LinesPass:
    def __init__(self, ctx: moderngl.Context):
        self.ctx = ctx
        self.program = load_program(ctx, "debug_lines.vert", "debug_lines.frag")

    def draw(self, vertices: np.ndarray, view_projection: np.ndarray, depth_test: bool) -> None:
        """Lines between vertex pairs of `vertices` (N, 6: world position, colour), depth-tested
        against the frame or on top of it."""
        if not len(vertices):
            return
        buffer = self.ctx.buffer(np.ascontiguousarray(vertices, np.float32).tobytes())
        vao = self.ctx.vertex_array(self.program, [(buffer, "3f 3f", "in_position", "in_color")])
        uniform(self.program, "u_viewProj").value = gl_matrix(view_projection)
        self.ctx.disable(moderngl.CULL_FACE | moderngl.BLEND)
        if depth_test:
            self.ctx.enable(moderngl.DEPTH_TEST)
        else:
            self.ctx.disable(moderngl.DEPTH_TEST)
        vao.render(moderngl.LINES)
        vao.release()
        buffer.release()

    def release(self) -> None:
        self.program.release()
