"""The frame pass: a frame's items in view shaded forward into a multisampled FrameTarget (opaque
draws front to back, the draw-mode lines, the sky behind them, transparent draws back to front,
the debug boxes on top), resolved into a single-sample texture and read back."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import moderngl
import numpy as np

from ..camera import ViewSetup, boxes_in_view, pixels_per_unit
from ..culling.lod import FRAME_MIN_SEGMENTS
from ..errors import TooLarge
from ..gl.constants import CaptureTarget, DebugView
from ..gl.context import Submission
from ..gl.framebuffer import leave_framebuffers, write_masks
from ..gl.timing import PhaseTimer, part
from ..gl.uniforms import gl_matrix, set_uniform
from ..gpu_scene import GpuScene
from ..options import PROBE_MODES, RenderOptions
from ..scene.types import DrawItem, SceneFrame
from ..shading.draws import CaptureDraw, at_detail, draw_order, is_transparent, set_draw_state
from ..shading.environment import DummyTextures, Environment, ProbeBinding
from ..shading.instances import DrawCounts, Group, InstanceRows, StreamBuffer, group_shaded, instanced_commands
from ..shading.lights import LightLayout
from ..shading.occlusion import OcclusionCuller
from ..shading.programs import DepthPrograms, ForwardPass, ForwardPrograms
from .debug import LinesPass, probe_box_lines
from .sky import SkyEnvironment


class FrameTarget:
    """Multisampled RGBA16F colour + depth, resolved into a single-sample RGBA16F texture."""

    def __init__(self, ctx: moderngl.Context, width: int, height: int, samples: int):
        self.size = (width, height)
        self.samples = samples
        self.color = ctx.renderbuffer((width, height), 4, samples=samples, dtype="f2")
        self.depth = ctx.depth_renderbuffer((width, height), samples=samples)
        self.fbo = ctx.framebuffer([self.color], self.depth)
        self.resolved = ctx.texture((width, height), 4, dtype="f2")
        self.resolve_fbo = ctx.framebuffer([self.resolved])

    def read(self) -> np.ndarray:
        """(H, W, 4) float32 of the resolved image, row 0 at the top. The driver widens the half
        floats as it reads (exactly, and 2-3x faster than numpy's float16 conversion)."""
        width, height = self.size
        image = np.empty((height, width, 4), np.float32)
        self.resolve_fbo.read_into(image, components=4, alignment=1, dtype="f4")
        return image[::-1].copy()

    def release(self) -> None:
        leave_framebuffers(self.fbo.ctx, [self.fbo, self.resolve_fbo])
        for obj in (self.fbo, self.resolve_fbo, self.color, self.depth, self.resolved):
            obj.release()


@dataclass(frozen=True)
class _Batch:
    """Draws grouped for one instanced call per group: opaque groups [0, opaque), then transparent."""

    draws: list[CaptureDraw]
    groups: list[Group]
    rows: moderngl.Buffer  # the draws' instance rows
    commands: moderngl.Buffer
    opaque: int


class FramePass:
    """Draws frames into one FrameTarget, remade when the size or the sample count changes. The
    draws of one prototype (shading/instances.py) are one instanced draw; `max_triangles` limits
    the triangles a frame draws, counted after culling at their levels of detail (TooLarge)."""

    def __init__(self, ctx: moderngl.Context, programs: ForwardPrograms, dummy: DummyTextures,
                 max_triangles: int | None = None):
        self.ctx = ctx
        self.programs = programs
        self.dummy = dummy
        self.max_triangles = max_triangles
        self.instancing = True  # False: one draw call per draw (bench/instancing.py)
        self.lines = LinesPass(ctx)
        self.instances = InstanceRows(ctx)
        self.commands = StreamBuffer(ctx)
        self.counts = DrawCounts()  # the last frame's
        self._target: FrameTarget | None = None
        # A depth-only pass of the opaque draws before they are shaded with depth test <= and no
        # depth writes, so each visible sample is shaded once. Off: on llvmpipe, where the
        # front-to-back order already lets the early depth test skip hidden fragments and what is
        # left is rasterisation and small triangles' 4 x 4 shading blocks, it made the stress
        # scene's shade 1.2-1.6x slower (bench/depth_prepass.py).
        self.depth_prepass = False
        self.depth_programs = DepthPrograms(ctx)
        # Opaque draws the last frame found hidden are held back and drawn only if their boxes show
        # (shading/occlusion.py); False draws every draw in view (benchmarks, tests)
        self.occlusion_culling = True
        self.occlusion = OcclusionCuller(ctx)
        self.occluded = 0  # draws the last frame found hidden
        self.late_instances = InstanceRows(ctx)
        self.late_commands = StreamBuffer(ctx)

    def prepare_programs(self, options: RenderOptions, lights: LightLayout, variants: Iterable[tuple[int, int]]) -> None:
        """Compile the frame program of each variant (material variant, number of shading probes)."""
        for material, probes in variants:
            self.programs.get(CaptureTarget.FRAME, options.reflections, options.lighting, shader_debug_view(options),
                              material, lights, probes)

    def render(self, frame: SceneFrame, view: ViewSetup, width: int, height: int, options: RenderOptions,
               gpu: GpuScene, env: Environment, sky: SkyEnvironment,
               bindings: Callable[[DrawItem], list[ProbeBinding]], max_sagitta_pixels: float,
               timer: PhaseTimer | None = None) -> FrameTarget:
        """The frame's items in view at their level of detail (sagittas of at most
        `max_sagitta_pixels`, 0: full detail), shaded in `env`, probes from `bindings(item)` in the
        probe reflection modes; returns the target with the resolved image. With `timer`, its
        parts shade.setup, shade.depth (with depth_prepass), shade.opaque, shade.occlusion (with
        occlusion_culling), shade.lines, shade.sky, shade.transparent, shade.overlay and
        shade.resolve time the pass."""
        ctx = self.ctx
        with part(timer, "shade.setup"):
            target = self._sized_target(width, height, options.msaa)
            ctx.viewport = (0, 0, *target.size)
            write_masks(target.fbo, color=True, depth=True)  # binds it; writes all, whatever a failed frame left
            target.fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
            ctx.enable(moderngl.DEPTH_TEST)
            ctx.front_face = "ccw"
            shading = ForwardPass(self.programs, env, CaptureTarget.FRAME, options.reflections, options.lighting,
                                  shader_debug_view(options))
            shading.set("u_viewProj", gl_matrix(view.view_projection))
            use_probes = options.reflections in PROBE_MODES
            in_view = boxes_in_view(view.view_projection, np.array([i.world_bounds_min for i in frame.items]),
                                    np.array([i.world_bounds_max for i in frame.items])) if frame.items else np.zeros(0, bool)
            draws = draw_order([CaptureDraw(item, gpu.geometries[item.geometry_key], bindings(item) if use_probes else [])
                                for item, seen in zip(frame.items, in_view) if seen], view.eye)
            draws = at_detail(draws, lambda centres, radii: pixels_per_unit(view, height, centres, radii),
                              max_sagitta_pixels, FRAME_MIN_SEGMENTS)
            drawn = sum(d.geometry.triangle_count for d in draws)
            if self.max_triangles is not None and drawn > self.max_triangles:
                raise TooLarge(f"the frame draws {drawn} triangles at their levels of detail, over the limit of {self.max_triangles}")
            first, held = self.occlusion.split(draws) if self.occlusion_culling else (draws, [])
            batch = self._batch(first, self.instances, self.commands)
            self.counts = DrawCounts()
        submission = Submission()

        def render(batch: _Batch, index: int) -> None:
            group = batch.groups[index]
            draw = batch.draws[group.first]
            set_draw_state(ctx, draw.item)
            program = shading.bind(draw.item, draw.geometry.has_colors, gpu.texture, self.dummy, draw.probes,
                                   shadow_inset=draw.shadow_inset)
            vao = draw.geometry.vao(ctx, program, batch.rows)
            if self.occlusion_culling and index < batch.opaque:
                with self.occlusion.observe(batch.draws[group.first:group.first + group.count]):
                    vao.render_indirect(batch.commands, moderngl.TRIANGLES, count=1, first=index)
            else:
                vao.render_indirect(batch.commands, moderngl.TRIANGLES, count=1, first=index)
            triangles = draw.geometry.triangle_count * group.count
            submission.submitted(triangles)
            self.counts.add(group.count, triangles)

        opaque = batch.opaque
        # with the pre-pass: cutouts discard fragments in the forward program, drawn after, testing with <
        prepassed = [k for k in range(opaque) if self.depth_prepass
                     and batch.draws[batch.groups[k].first].item.material.opacity_threshold <= 0.0]
        if prepassed:
            with part(timer, "shade.depth"):
                self._depth_only(prepassed, batch, gpu.texture, view)
        with part(timer, "shade.opaque"):
            for index in prepassed:
                render(batch, index)
            if prepassed:
                write_masks(target.fbo, color=True, depth=True)
            ctx.depth_func = "<"
            for index in sorted(set(range(opaque)) - set(prepassed)):
                render(batch, index)
        if self.occlusion_culling:
            with part(timer, "shade.occlusion"):
                shown = self.occlusion.test(held, target.fbo, view.view_projection)
            if shown:
                with part(timer, "shade.opaque"):
                    late = self._batch(shown, self.late_instances, self.late_commands)
                    for index in range(late.opaque):
                        render(late, index)
            with part(timer, "shade.occlusion"):
                self.occluded = self.occlusion.conclude()
        else:
            self.occluded = 0
        with part(timer, "shade.lines"):
            self.lines.draw(frame.lines, view.view_projection, depth_test=True)
        with part(timer, "shade.sky"):
            ctx.disable(moderngl.CULL_FACE | moderngl.BLEND)
            sky.draw_background(np.linalg.inv(view.view_projection.astype(np.float64)))
        with part(timer, "shade.transparent"):
            for index in range(opaque, len(batch.groups)):
                render(batch, index)
        if options.debug == "boxes":
            with part(timer, "shade.overlay"):
                self.lines.draw(probe_box_lines(frame.probes), view.view_projection, depth_test=False)
        with part(timer, "shade.resolve"):
            ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE | moderngl.BLEND)
            ctx.copy_framebuffer(target.resolve_fbo, target.fbo)
        return target

    def _batch(self, draws: list[CaptureDraw], rows: InstanceRows, commands: StreamBuffer) -> _Batch:
        """`draws` grouped (opaque groups first), their rows uploaded to `rows` (and bound), one
        indirect command per group written to `commands`."""
        draws, groups = group_shaded(draws, self.instancing)
        rows.upload([d.item for d in draws])
        assert rows.buffer is not None
        buffer = commands.write(instanced_commands(groups, [draws[g.first].geometry.triangle_count for g in groups]).tobytes())
        return _Batch(draws, groups, rows.buffer, buffer, sum(1 for g in groups if not is_transparent(draws[g.first].item)))

    def _depth_only(self, indices: list[int], batch: _Batch, textures, view: ViewSetup) -> None:
        """The depth of draw groups `indices` (same clip positions as the forward programs:
        mesh_transform.vert, invariant), then the state the shading pass tests against it with:
        <=, depth writes off."""
        assert self._target is not None  # the frame's target is bound
        fbo, ctx = self._target.fbo, self.ctx
        write_masks(fbo, color=False, depth=True)
        view_projection = gl_matrix(view.view_projection)
        for index in indices:
            draw = batch.draws[batch.groups[index].first]
            set_draw_state(ctx, draw.item)
            program = self.depth_programs.bind(CaptureTarget.FRAME, draw.item, draw.geometry.has_colors, textures,
                                               self.dummy)
            set_uniform(program, "u_viewProj", view_projection)
            draw.geometry.vao(ctx, program, batch.rows).render_indirect(batch.commands, moderngl.TRIANGLES, count=1, first=index)
        write_masks(fbo, color=True, depth=False)
        ctx.depth_func = "<="

    def _sized_target(self, width: int, height: int, samples: int) -> FrameTarget:
        target = self._target
        if target is None or target.size != (width, height) or target.samples != samples:
            if target is not None:
                target.release()
            self._target = target = FrameTarget(self.ctx, width, height, samples)
        return target

    def release(self) -> None:
        if self._target is not None:
            self._target.release()
            self._target = None
        self.lines.release()
        for owned in (self.instances, self.commands, self.late_instances, self.late_commands, self.depth_programs,
                      self.occlusion):
            owned.release()


def shader_debug_view(options: RenderOptions) -> str | None:
    """The debug view the forward shader draws (weights, coverage); boxes are drawn as lines."""
    return options.debug if DebugView.of(options.debug) != DebugView.NONE else None
