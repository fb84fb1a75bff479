"""Cubemap capture: render the scene around a point into the six faces of a CubeTarget.

Three strategies that produce the same pixels (same clip coordinates, same fragment shader,
same per-face triangle order):
  gs         one draw per object into the layered target; a geometry shader projects each
             triangle with the six view-projections and emits it, gl_Layer = face, only to the
             faces of its run's mask whose frustum the triangle touches; the runs that reach one
             face take the instanced program (one instance, gl_Layer from the vertex shader):
             llvmpipe pays for a geometry shader per primitive, 10-25 % of a stress-scene capture
             whose triangles nearly all reach one face;
  instanced  one instanced draw per object, instance k writing the k-th face of its run's mask
             (gl_Layer from the vertex shader);
  multipass  six passes, one per face.
Every strategy culls per face on the CPU first (culling/plan.py): per object and per cluster of
triangles (culling/clusters.py: bounding spheres against each face frustum, and back-facing normal
cones), and submits the surviving runs of triangles as one indirect multi-draw per object (per
object and face in six passes). Round implicit gprims are drawn at the level of detail the
capture cannot tell from the finest (culling/lod.py). `culling=False` runs the original single-pass
scheme instead (every object to every face and, in `gs`, every triangle to all six faces), for
benchmarks. CubeCapture compiles a strategy's programs for a frame's variants (program_variants)
before the frame's clock runs, and measures the strategies for `auto`.

The viewport is always a power of two (raster_fit): llvmpipe applies the viewport transform with
fused multiply-adds in its JIT vertex path but unfused in its C path after a geometry shader, and
only a power-of-two scale (an exact product) makes both round alike, keeping `gs` bit-equal.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import Callable, Iterable

import moderngl
import numpy as np

from ..cubemap.faces import Face, capture_projection, capture_views
from ..culling.lod import MAX_SAGITTA_TEXELS
from ..culling.plan import ClusterTable, cluster_masks, cluster_table, plan_capture
from ..culling.shading_rate import (
    VERTEX_SHADING_MAX_TEXELS,
    may_shade_per_vertex,
    normals_close_enough,
    texels_per_triangle,
)
from ..gl.constants import CaptureTarget
from ..gl.context import Submission
from ..gl.framebuffer import CubeTarget
from ..gl.uniforms import gl_matrix, set_uniform as set_program_uniform
from ..gpu_scene import GpuScene
from ..options import CAPTURE_STRATEGIES
from ..scene.types import DrawItem, SceneFrame
from ..shading.draws import CaptureDraw, at_detail, draw_models, draw_order, is_transparent, set_draw_state
from ..shading.environment import DummyTextures, Environment
from ..shading.instances import DrawCounts, Group, InstanceRows, StreamBuffer, bind_key, depth_key, group_index, grouped
from ..shading.lights import LightLayout
from ..shading.programs import DepthPrograms, ForwardPass, ForwardPrograms, material_variant

STRATEGY_TARGET = {"gs": CaptureTarget.GS, "instanced": CaptureTarget.INSTANCED, "multipass": CaptureTarget.FRAME}
ALL_FACES = tuple(Face)
TABLES_KEPT = 8  # world-space cluster tables kept (CubeCapture._cluster_table)
AUTO_MEASURE_FACE_SIZE = 64  # texels per face of the captures that time the strategies for `auto`


def strategy_targets(strategy: str) -> tuple[CaptureTarget, ...]:
    """The mesh program targets a strategy draws with (gs: its geometry shader and, for the runs
    that reach one face, the instanced program)."""
    return (CaptureTarget.GS, CaptureTarget.INSTANCED) if strategy == "gs" else (STRATEGY_TARGET[strategy],)


def raster_fit(size: int) -> tuple[int, np.ndarray]:
    """(P, F): the viewport side P, the power of two >= size, and the clip-space matrix F that maps
    the face's NDC [-1, 1] onto the first `size` of P pixels: x' = s x + (s - 1) w, s = size / P
    (likewise y), so window x = (x / w + 1) size / 2 as with a size x size viewport."""
    side = 1 << (int(size) - 1).bit_length()
    scale = size / side
    fit = np.eye(4)
    fit[0, 0] = fit[1, 1] = scale
    fit[0, 3] = fit[1, 3] = scale - 1.0
    return side, fit


class CubeCapture:
    """Renders CaptureDraws into a CubeTarget with one of the three strategies: shaded (probes) or
    depth only (SphereLight shadow cubes)."""

    def __init__(self, ctx: moderngl.Context, programs: ForwardPrograms, dummy: DummyTextures,
                 vertex_shading_max_texels: float = VERTEX_SHADING_MAX_TEXELS,
                 max_sagitta_texels: float = MAX_SAGITTA_TEXELS):
        self.ctx = ctx
        self.programs = programs
        self.dummy = dummy
        self.vertex_shading_max_texels = vertex_shading_max_texels  # 0: every draw shaded per fragment
        self.max_sagitta_texels = max_sagitta_texels  # 0: round gprims at full detail
        self.depth_programs = DepthPrograms(ctx)
        self._commands = StreamBuffer(ctx)  # the capture's indirect commands
        self._instances = InstanceRows(ctx)
        self.counts = DrawCounts()  # the last capture's calls, draws reaching a face, and triangles
        self.face_instances = [0] * len(ALL_FACES)  # the last capture's draws reaching each face
        self._tables: OrderedDict[tuple, tuple[list, ClusterTable]] = OrderedDict()

    def capture(self, strategy: str, target: CubeTarget, position, near: float, far: float,
                draws: list[CaptureDraw], env: Environment, textures: Callable, reflections: str,
                lighting: str, faces: Iterable[int] = ALL_FACES, culling: bool = True) -> None:
        """Clear and render `faces` of `target` shaded."""
        draws = at_capture_detail(draws, position, target.size, self.max_sagitta_texels)
        shading = ForwardPass(self.programs, env, STRATEGY_TARGET[strategy], reflections, lighting)
        per_vertex = vertex_shaded(draws, textures, position, target.size, self.vertex_shading_max_texels)
        shaded, groups = grouped(list(zip(draws, per_vertex.tolist())), lambda d: bind_key(d[0]) + (d[1],),
                                 lambda d: is_transparent(d[0].item))

        def bind(index: int, program_target: CaptureTarget) -> moderngl.Program:
            draw, vertex_shading = shaded[index]
            set_draw_state(self.ctx, draw.item)
            return shading.bind(draw.item, draw.geometry.has_colors, textures, self.dummy, draw.probes, program_target,
                                vertex_shading, draw.shadow_inset)

        self._render(strategy, shading.set, bind, target, position, near, far, [d for d, _ in shaded], groups, faces,
                     culling)

    def capture_depth(self, strategy: str, target: CubeTarget, position, near: float, far: float,
                      draws: list[CaptureDraw], textures: Callable, faces: Iterable[int] = ALL_FACES) -> None:
        """Depth only, both sides of every surface (thin geometry casts too, a cutout's holes do
        not): a shadow cube. `textures` gives the scene's textures (GpuScene.texture)."""
        draws = at_capture_detail(draws, position, target.size, self.max_sagitta_texels)
        draws, groups = grouped(draws, lambda d: depth_key(d, textures), lambda d: False)
        variants = {DepthPrograms.variant(d.item.material, textures) for d in draws}
        programs = [self.depth_programs.get(t, v) for t in strategy_targets(strategy) for v in variants]

        def set_uniform(name: str, value) -> None:  # on the programs that have it (gs: u_keepAllTriangles)
            for program in programs:
                set_program_uniform(program, name, value)

        def bind(index: int, program_target: CaptureTarget) -> moderngl.Program:
            self.ctx.disable(moderngl.CULL_FACE | moderngl.BLEND)
            draw = draws[index]
            return self.depth_programs.bind(program_target, draw.item, draw.geometry.has_colors, textures, self.dummy)

        self._render(strategy, set_uniform, bind, target, position, near, far, draws, groups, faces, True, backface=False)

    def prepare_programs(self, strategy: str, reflections: str, lighting: str, lights: LightLayout,
                         variants: dict[tuple[int, int], bool]) -> None:
        """Compile a strategy's shaded capture programs for each of `variants` (program_variants),
        at both shading rates where one of the variant's draws may be shaded per vertex."""
        for (material, probes), per_vertex in variants.items():
            for program_target in strategy_targets(strategy):
                for vertex_shading in {False, per_vertex}:
                    self.programs.get(program_target, reflections, lighting, material=material, lights=lights,
                                      probes=probes, vertex_shading=vertex_shading)

    def measure(self, frame: SceneFrame, gpu: GpuScene, environment: Callable[[np.ndarray], Environment],
                lighting: str = "lights") -> dict[str, float]:
        """Median ms of each strategy capturing `frame` (its buffers synced into `gpu`) around its
        first probe (or its centre) at AUTO_MEASURE_FACE_SIZE, sky reflections, programs compiled
        first; `environment(position)` shades the captures."""
        position = frame.probes[0].position if frame.probes else 0.5 * (frame.bounds_min + frame.bounds_max)
        target = CubeTarget(self.ctx, AUTO_MEASURE_FACE_SIZE, "auto-strategy")
        env = environment(position)
        draws = draw_order([CaptureDraw(item, gpu.geometries[item.geometry_key], []) for item in frame.items], position)
        lights = env.packed_lights().layout
        variants = program_variants(frame.items, gpu.texture)
        for strategy in CAPTURE_STRATEGIES:
            self.prepare_programs(strategy, "sky", lighting, lights, variants)

        def run(strategy: str) -> None:
            self.capture(strategy, target, position, 0.05, 1000.0, draws, env, gpu.texture, "sky", lighting)
            self.ctx.finish()

        try:
            run("multipass")  # warm caches before measuring
            return measure_strategies(run)
        finally:
            target.release()

    def _render(self, strategy: str, set_uniform: Callable, bind: Callable, target: CubeTarget, position,
                near: float, far: float, draws: list[CaptureDraw], groups: list[Group], faces: Iterable[int],
                culling: bool, backface: bool = True) -> None:
        """set_uniform(name, value) sets a uniform of the pass; bind(index, program_target) readies
        draws[index] (and its group: `draws` grouped by shading/instances.py) and returns its program
        for that program target (CaptureTarget). Records the instances each face drew (face_instances)."""
        faces = tuple(sorted(set(faces)))
        ctx = self.ctx
        self.counts, self.face_instances = DrawCounts(), [0] * len(ALL_FACES)
        for f in faces:
            target.use(target.faces[f])
            ctx.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        if not faces or not draws:
            return
        raster_side, fit = raster_fit(target.size)
        view_projections = fit @ capture_projection(near, far).astype(np.float64) @ capture_views(position).astype(np.float64)
        view_projections = view_projections.astype(np.float32)
        clustered = cluster_masks(self._cluster_table(draws), position, near, far, sum(1 << f for f in faces),
                                  culling, backface)
        self.face_instances = [np.unique(clustered[0][(clustered[3] >> f) & 1 == 1]).size for f in ALL_FACES]
        plan = plan_capture(clustered, faces, layered=strategy != "multipass", instanced=strategy == "instanced",
                            split_one_face=strategy == "gs", groups=group_index(groups))
        if not plan.calls:
            return
        self._instances.upload([d.item for d in draws])
        commands = self._commands.write(np.ascontiguousarray(plan.commands, np.uint32).tobytes())
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.front_face = "ccw"
        if strategy != "multipass":
            target.use(target.layered)
            ctx.viewport = (0, 0, raster_side, raster_side)  # drawing stops at the attachments' size
            set_uniform("u_faceViewProj", [gl_matrix(m) for m in view_projections])
            if strategy == "gs":
                set_uniform("u_keepAllTriangles", not culling)
        face = None
        submission = Submission()
        for call in plan.calls:
            if call.face is not None and call.face != face:
                face = call.face
                target.use(target.faces[face])
                ctx.viewport = (0, 0, raster_side, raster_side)
                set_uniform("u_viewProj", gl_matrix(view_projections[face]))
            program = bind(call.draw, CaptureTarget.INSTANCED if call.one_face else STRATEGY_TARGET[strategy])
            draws[call.draw].geometry.vao(ctx, program, self._instances.buffer).render_indirect(commands, moderngl.TRIANGLES, count=call.count, first=call.first)
            submission.submitted(call.triangles)
            self.counts.add(0, call.triangles)
        self.counts.instances = int(np.unique(clustered[0][clustered[3] != 0]).size)
        ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE | moderngl.BLEND)

    def _cluster_table(self, draws: list[CaptureDraw]) -> ClusterTable:
        """The draws' world-space clusters, kept for the last TABLES_KEPT lists of draws (the probes
        of a frame, and frames whose objects stand still, share them). An entry holds its
        geometries' clusters, so the ids in its key stay theirs while it lives."""
        models = draw_models(draws)
        single_sided = np.array([not d.item.double_sided for d in draws])
        key = (tuple(id(d.geometry.clusters) for d in draws), models.tobytes(), single_sided.tobytes())
        if key in self._tables:
            self._tables.move_to_end(key)
            return self._tables[key][1]
        table = cluster_table(models, [d.geometry for d in draws], single_sided)
        self._tables[key] = ([d.geometry.clusters for d in draws], table)
        while len(self._tables) > TABLES_KEPT:
            self._tables.popitem(last=False)
        return table

    def release(self) -> None:
        self.depth_programs.release()
        self._commands.release()
        self._instances.release()
        self._tables.clear()


def at_capture_detail(draws: list[CaptureDraw], position, size: int, max_texels: float) -> list[CaptureDraw]:
    """`draws` with each round implicit gprim's geometry at the level culling/lod.py picks for a capture
    at `position` with faces of `size` texels (sagittas of at most `max_texels`)."""

    def texels_per_unit(centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
        distances = np.linalg.norm(centres - np.asarray(position, np.float64), axis=1) - radii
        with np.errstate(divide="ignore"):
            return np.where(distances > 0.0, 0.5 * size / np.maximum(distances, 0.0), np.inf)  # inside: finest

    return at_detail(draws, texels_per_unit, max_texels)


def vertex_shaded(draws: list[CaptureDraw], textures: Callable, position, size: int, max_texels: float) -> np.ndarray:
    """(D,) bool: the draws shaded per vertex in a capture at `position` with faces of `size`
    texels (culling/shading_rate.py): those that may be, whose mean triangle covers at most `max_texels`."""
    if not draws:
        return np.zeros(0, bool)
    eligible = np.array([may_shade_per_vertex(d.item, material_variant(d.item.material, textures)) and normals_close_enough(d.geometry.segments) for d in draws])
    texels = texels_per_triangle(draw_models(draws), np.array([d.geometry.triangle_area for d in draws], np.float64),
                                 np.array([d.geometry.centre for d in draws], np.float64),
                                 np.array([d.geometry.radius for d in draws], np.float64), position, size)
    return eligible & (texels <= max_texels)


def program_variants(items: list[DrawItem], textures: Callable,
                     probe_count: Callable[[DrawItem], int] | None = None) -> dict[tuple[int, int], bool]:
    """The program variants drawing `items`: (material variant, number of shading probes, by
    `probe_count`, none without it) of each item, with whether one of its items may be shaded
    per vertex in a capture (culling/shading_rate.py)."""
    variants: dict[tuple[int, int], bool] = {}
    for item in items:
        key = (material_variant(item.material, textures), probe_count(item) if probe_count is not None else 0)
        variants[key] = variants.get(key, False) or may_shade_per_vertex(item, key[0])
    return variants


def measure_strategies(run: Callable[[str], None], repeats: int = 3) -> dict[str, float]:
    """Median ms of `run(strategy)` per strategy, interleaved so drift hits all alike."""
    samples: dict[str, list[float]] = {s: [] for s in CAPTURE_STRATEGIES}
    for _ in range(repeats):
        for strategy in CAPTURE_STRATEGIES:
            start = time.perf_counter()
            run(strategy)
            samples[strategy].append((time.perf_counter() - start) * 1e3)
    return {s: float(np.median(v)) for s, v in samples.items()}
