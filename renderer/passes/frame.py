"""The frame pass: a frame's items in view shaded forward into a multisampled FrameTarget (opaque
draws front to back, the sky behind them, transparent draws back to front, the debug boxes on top),
resolved into a single-sample texture and read back."""

from __future__ import annotations

from collections.abc import Callable, Iterable

import moderngl
import numpy as np

from ..camera import ViewSetup, boxes_in_view, pixels_per_unit
from ..culling.lod import FRAME_MIN_SEGMENTS
from ..gl.constants import CaptureTarget, DebugView
from ..gl.context import Submission
from ..gl.framebuffer import leave_framebuffers
from ..gl.timing import PhaseTimer, part
from ..gl.uniforms import gl_matrix, set_uniform
from ..gpu_scene import GpuScene
from ..options import PROBE_MODES, RenderOptions
from ..scene.types import DrawItem, SceneFrame
from ..shading.draws import CaptureDraw, at_detail, draw_order, is_transparent, set_draw_state
from ..shading.environment import DummyTextures, Environment, ProbeBinding
from ..shading.lights import LightLayout
from ..shading.programs import DepthPrograms, ForwardPass, ForwardPrograms
from .debug import ProbeBoxesPass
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
        """(H, W, 4) float32 of the resolved image, row 0 at the top."""
        width, height = self.size
        raw = self.resolved.read(alignment=1)
        return np.frombuffer(raw, np.float16).reshape(height, width, 4)[::-1].astype(np.float32)

    def release(self) -> None:
        leave_framebuffers(self.fbo.ctx, [self.fbo, self.resolve_fbo])
        for obj in (self.fbo, self.resolve_fbo, self.color, self.depth, self.resolved):
            obj.release()


class FramePass:
    """Draws frames into one FrameTarget, remade when the size or the sample count changes."""

    def __init__(self, ctx: moderngl.Context, programs: ForwardPrograms, dummy: DummyTextures):
        self.ctx = ctx
        self.programs = programs
        self.dummy = dummy
        self.boxes = ProbeBoxesPass(ctx)
        self._target: FrameTarget | None = None
        # A depth-only pass of the opaque draws before they are shaded with depth test <= and no
        # depth writes, so each visible sample is shaded once. Off: on llvmpipe, where the
        # front-to-back order already lets the early depth test skip hidden fragments and
        # vertex work dominates, it made the stress scene's shade 1.2-1.6x slower (bench/depth_prepass.py).
        self.depth_prepass = False
        self.depth_programs = DepthPrograms(ctx)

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
        parts shade.setup, shade.opaque, shade.sky, shade.transparent, shade.overlay and
        shade.resolve time the pass."""
        ctx = self.ctx
        with part(timer, "shade.setup"):
            target = self._sized_target(width, height, options.msaa)
            target.fbo.use()
            ctx.viewport = (0, 0, *target.size)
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
            opaque = [d for d in draws if not is_transparent(d.item)]
        submission = Submission()

        def render(draw: CaptureDraw) -> None:
            set_draw_state(ctx, draw.item)
            program = shading.bind(draw.item, draw.geometry.has_colors, gpu.texture, self.dummy, draw.probes,
                                   shadow_inset=draw.shadow_inset)
            draw.geometry.vao(ctx, program).render(moderngl.TRIANGLES)
            submission.submitted(draw.geometry.triangle_count)

        prepassed, rest = [], opaque
        if self.depth_prepass:  # cutouts discard fragments in the forward program: drawn after, testing with <
            prepassed = [d for d in opaque if d.item.material.opacity_threshold <= 0.0]
            rest = [d for d in opaque if d.item.material.opacity_threshold > 0.0]
        if prepassed:
            with part(timer, "shade.depth"):
                self._depth_only(prepassed, view)
        with part(timer, "shade.opaque"):
            for draw in prepassed:
                render(draw)
            target.fbo.depth_mask = True
            ctx.depth_func = "<"
            for draw in rest:
                render(draw)
        with part(timer, "shade.sky"):
            ctx.disable(moderngl.CULL_FACE | moderngl.BLEND)
            sky.draw_background(np.linalg.inv(view.view_projection.astype(np.float64)))
        with part(timer, "shade.transparent"):
            for draw in draws[len(opaque):]:
                render(draw)
        if options.debug == "boxes":
            with part(timer, "shade.overlay"):
                self.boxes.draw(frame.probes, view.view_projection)
        with part(timer, "shade.resolve"):
            ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE | moderngl.BLEND)
            ctx.copy_framebuffer(target.resolve_fbo, target.fbo)
        return target

    def _depth_only(self, draws: list[CaptureDraw], view: ViewSetup) -> None:
        """The draws' depth (same clip positions as the forward programs: mesh_transform.vert),
        then the state the shading pass tests against it with: <=, depth writes off."""
        assert self._target is not None  # the frame's target is bound
        fbo, ctx = self._target.fbo, self.ctx
        fbo.color_mask = (False, False, False, False)
        program = self.depth_programs.get(CaptureTarget.FRAME, None)  # the draws are no cutouts
        set_uniform(program, "u_viewProj", gl_matrix(view.view_projection))
        for draw in draws:
            set_draw_state(ctx, draw.item)
            set_uniform(program, "u_model", draw.item.gl_world)
            draw.geometry.vao(ctx, program).render(moderngl.TRIANGLES)
        fbo.color_mask = (True, True, True, True)
        fbo.depth_mask = False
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
        self.boxes.release()
        self.depth_programs.release()


def shader_debug_view(options: RenderOptions) -> str | None:
    """The debug view the forward shader draws (weights, coverage); boxes are drawn as lines."""
    return options.debug if DebugView.of(options.debug) != DebugView.NONE else None
