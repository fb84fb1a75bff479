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
from ..gl.uniforms import gl_matrix
from ..gpu_scene import GpuScene
from ..options import PROBE_MODES, RenderOptions
from ..scene.types import DrawItem, SceneFrame
from ..shading.draws import CaptureDraw, at_detail, draw_order, is_transparent, set_draw_state
from ..shading.environment import DummyTextures, Environment, ProbeBinding
from ..shading.lights import LightLayout
from ..shading.programs import ForwardPass, ForwardPrograms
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

    def prepare_programs(self, options: RenderOptions, lights: LightLayout, variants: Iterable[tuple[int, int]]) -> None:
        """Compile the frame program of each variant (material texture set, number of shading probes)."""
        for textures, probes in variants:
            self.programs.get(CaptureTarget.FRAME, options.reflections, options.lighting, shader_debug_view(options),
                              textures, lights, probes)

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

        with part(timer, "shade.opaque"):
            for draw in opaque:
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


def shader_debug_view(options: RenderOptions) -> str | None:
    """The debug view the forward shader draws (weights, coverage); boxes are drawn as lines."""
    return options.debug if DebugView.of(options.debug) != DebugView.NONE else None
