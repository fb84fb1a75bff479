"""Shadow map of the first DistantLight: an orthographic depth render of the whole scene along
the light, fitted to the scene's bounding sphere, round gprims at the coarsest level of detail
whose outline moves by at most MAX_SAGITTA_TEXELS of its texels (culling/lod.py)."""

from __future__ import annotations

import moderngl
import numpy as np

from ..camera import look_at_inverse
from ..culling.bounds import largest_axis_scales
from ..culling.lod import MAX_SAGITTA_TEXELS, pick_level
from ..gl.constants import CaptureTarget
from ..gl.uniforms import gl_matrix, set_uniform
from ..scene.types import Light
from ..shading.draws import CaptureDraw
from ..shading.environment import DummyTextures
from ..shading.instances import InstanceRows, StreamBuffer, depth_key, grouped, instanced_commands
from ..shading.programs import DepthPrograms

SHADOW_MAP_SIZE = 2048


def kept_key(draws, *view) -> tuple:
    """What a depth render of `draws` ((item, geometry) pairs) from `view` depends on: each geometry
    (by id: one that changes is uploaded anew, gpu_scene.py; a skinned one by its pose count too),
    world matrix and cutout material. Whoever keeps a key keeps the geometries too, so that their
    ids stay theirs."""
    return (*view, tuple((id(geometry), geometry.poses) for _, geometry in draws),
            np.asarray([np.asarray(item.world, np.float32) for item, _ in draws], np.float32).tobytes(),
            tuple(repr(item.material) for item, _ in draws if item.material.opacity_threshold > 0.0))


class DistantShadowPass:
    def __init__(self, ctx: moderngl.Context, dummy: DummyTextures, size: int = SHADOW_MAP_SIZE):
        self.ctx = ctx
        self.dummy = dummy
        self.size = size
        self.depth = ctx.depth_texture((size, size))
        self.depth.compare_func = "<="
        self.depth.filter = (moderngl.LINEAR, moderngl.LINEAR)
        self.depth.repeat_x = self.depth.repeat_y = False
        self.fbo = ctx.framebuffer(depth_attachment=self.depth)
        self.programs = DepthPrograms(ctx)
        self.instances = InstanceRows(ctx)
        self.commands = StreamBuffer(ctx)
        self._drawn_key: tuple | None = None
        self._drawn_levels: list = []
        self.generation = 0  # maps drawn so far: what the texture holds changes with it

    def fit(self, light: Light, bounds_min, bounds_max) -> tuple[np.ndarray, float]:
        """Light view-projection covering the bounding sphere, and one texel in world units."""
        lo, hi = np.asarray(bounds_min, np.float64), np.asarray(bounds_max, np.float64)
        centre = 0.5 * (lo + hi)
        radius = max(0.5 * float(np.linalg.norm(hi - lo)), 1e-3)
        direction = np.asarray(light.direction, np.float64)
        direction /= max(float(np.linalg.norm(direction)), 1e-12)
        eye = centre - direction * radius * 2.0
        view = np.linalg.inv(look_at_inverse(eye, centre, np.array([0.0, 1.0, 0.0])))
        near, far = radius * 0.5, radius * 3.5
        projection = np.diag([1.0 / radius, 1.0 / radius, -2.0 / (far - near), 1.0])
        projection[2, 3] = -(far + near) / (far - near)
        return (projection @ view).astype(np.float32), 2.0 * radius / self.size

    def render(self, view_projection: np.ndarray, texel_world: float, draws, textures,
               max_sagitta_texels: float = MAX_SAGITTA_TEXELS) -> bool:
        """Depth of every draw (both sides: thin geometry must still cast; a cutout's holes cast
        none); `texel_world` is one texel in world units (fit), `textures` the scene's
        (GpuScene.texture), `max_sagitta_texels` 0 draws round gprims at full detail. The map is
        kept while the light's view-projection, the draws' geometries (re-uploaded when they
        change: gpu_scene.py), their world matrices and the cutouts' materials stay the same;
        returns whether it was drawn."""
        scales = largest_axis_scales(np.array([np.asarray(item.world, np.float64) for item, _ in draws]).reshape(-1, 4, 4))
        levels = [CaptureDraw(item, pick_level(geometry, float(scale), 1.0 / texel_world, max_sagitta_texels)[0], [])
                  for (item, geometry), scale in zip(draws, scales)]
        key = kept_key([(d.item, d.geometry) for d in levels], np.asarray(view_projection, np.float32).tobytes())
        if key == self._drawn_key:
            return False
        self.fbo.use()
        self.ctx.viewport = (0, 0, self.size, self.size)
        self.fbo.clear(depth=1.0)
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.disable(moderngl.CULL_FACE | moderngl.BLEND)
        view_proj = gl_matrix(view_projection)
        self._drawn_key, self._drawn_levels = key, [d.geometry for d in levels]  # held, so their ids stay theirs
        self.generation += 1
        levels, groups = grouped(levels, lambda d: depth_key(d, textures), lambda d: False)  # one call per group
        self.instances.upload([d.item for d in levels])
        commands = self.commands.write(instanced_commands(groups, [levels[g.first].geometry.triangle_count for g in groups]).tobytes())
        for index, group in enumerate(groups):
            draw = levels[group.first]
            program = self.programs.bind(CaptureTarget.FRAME, draw.item, draw.geometry.has_colors, textures, self.dummy)
            set_uniform(program, "u_viewProj", view_proj)
            draw.geometry.vao(self.ctx, program, self.instances.buffer).render_indirect(commands, moderngl.TRIANGLES, count=1, first=index)
        return True

    def release(self) -> None:
        self._drawn_key, self._drawn_levels = None, []
        for obj in (self.fbo, self.depth, self.programs, self.instances, self.commands):
            obj.release()
