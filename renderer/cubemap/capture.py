"""Cubemap capture: render the scene around a point into the six faces of a CubeTarget.

Three strategies that produce the same pixels (same clip coordinates, same fragment shader,
same per-face draw order):
  gs         one draw per object into the layered target; a geometry shader projects each
             triangle with the six view-projections and emits it, gl_Layer = face, only to the
             faces its object's bounding sphere may touch and whose frustum the triangle touches;
  instanced  one instanced draw per object, instance k writing face faceList[k] (gl_Layer from
             the vertex shader);
  multipass  six passes, one per face.
Every strategy culls per face on the CPU first: an object is drawn into a face only when its
world bounding sphere meets that face's frustum (cubemap/faces.py's planes), and large meshes are
culled finer, per cluster of triangles (clusters.py: frustum and back-facing cones), drawing the
surviving triangles as runs of consecutive clusters that share a face mask. `culling=False` runs
the original single-pass scheme instead (every object to every face and, in `gs`, every triangle
to all six faces), for benchmarks.

The viewport is always a power of two (raster_fit): llvmpipe applies the viewport transform with
fused multiply-adds in its JIT vertex path but unfused in its C path after a geometry shader, and
only a power-of-two scale (an exact product) makes both round alike, keeping `gs` bit-equal.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Iterable

import moderngl
import numpy as np

from ..gl.framebuffer import CubeTarget
from ..gl.shaders import load_program
from ..passes.forward import (LAYER_EXTENSION, TARGET_FRAME, TARGET_GS, TARGET_INSTANCED, DummyTextures,
                              Environment, ForwardPrograms, ProbeBinding, bind_environment, bind_item, gl_matrix)
from ..scene.types import DrawItem
from .clusters import backfacing
from .faces import capture_projection, capture_views, face_frustum_planes, spheres_visible

STRATEGIES = ("gs", "instanced", "multipass")
STRATEGY_TARGET = {"gs": TARGET_GS, "instanced": TARGET_INSTANCED, "multipass": TARGET_FRAME}
ALL_FACES = (0, 1, 2, 3, 4, 5)


@dataclass
class CaptureDraw:
    """One object to capture: the item, its GPU geometry and the probes that shade it."""

    item: DrawItem
    geometry: object  # gpu_scene.GpuGeometry
    probes: list[ProbeBinding]


def world_spheres(draws: list[CaptureDraw]) -> tuple[np.ndarray, np.ndarray]:
    """World bounding spheres: centre = M c, radius = r * largest axis scale of M."""
    centres = np.empty((len(draws), 3))
    radii = np.empty(len(draws))
    for k, draw in enumerate(draws):
        model = np.asarray(draw.item.world, np.float64)
        centres[k] = model[:3, :3] @ draw.geometry.centre + model[:3, 3]
        radii[k] = draw.geometry.radius * float(np.max(np.linalg.norm(model[:3, :3], axis=0)))
    return centres, radii


def face_masks(draws: list[CaptureDraw], position, near: float, far: float, faces: Iterable[int]) -> list[int]:
    """Bit f set when draw k may be seen by face f (and face f is being captured)."""
    if not draws:
        return []
    planes = face_frustum_planes(position, near, far)
    centres, radii = world_spheres(draws)
    visible = spheres_visible(planes, centres, radii)  # (6, K)
    wanted = sum(1 << f for f in faces)
    weights = (1 << np.arange(6))[:, None]
    return [int(m) & wanted for m in (visible * weights).sum(axis=0)]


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


@dataclass
class Run:
    """Consecutive triangles of one draw that go to the same faces."""

    first: int  # first triangle
    count: int
    mask: int  # bit f: face f


def draw_runs(draw: CaptureDraw, object_mask: int, planes: np.ndarray, position, cluster_culling: bool) -> list[Run]:
    """The draw's triangles split into runs by face mask. Clustered geometry (clusters.py) is culled
    per cluster: against each face frustum, and wholly back-facing clusters of single-sided,
    unmirrored geometry are dropped (the rasteriser would cull them anyway)."""
    geometry = draw.geometry
    clusters = geometry.clusters
    if not object_mask:
        return []
    if clusters is None or not cluster_culling:
        return [Run(0, geometry.triangle_count, object_mask)]
    model = np.asarray(draw.item.world, np.float64)
    centres = clusters.centre @ model[:3, :3].T + model[:3, 3]
    radii = clusters.radius * float(np.max(np.linalg.norm(model[:3, :3], axis=0)))
    visible = spheres_visible(planes, centres, radii)  # (6, K)
    masks = (visible * (1 << np.arange(6))[:, None]).sum(axis=0) & object_mask
    if not draw.item.double_sided and np.linalg.det(model[:3, :3]) > 0.0:
        masks[backfacing(clusters, model, position)] = 0
    runs: list[Run] = []
    for first, count, mask in zip(clusters.first, clusters.count, masks):
        mask = int(mask)
        if not mask:
            continue
        if runs and runs[-1].mask == mask and runs[-1].first + runs[-1].count == first:
            runs[-1].count += int(count)
        else:
            runs.append(Run(int(first), int(count), mask))
    return runs


def face_runs(runs: list[Run], face: int) -> list[Run]:
    """The runs that reach `face`, adjacent ones merged (for one pass per face)."""
    merged: list[Run] = []
    for run in runs:
        if not run.mask & (1 << face):
            continue
        if merged and merged[-1].first + merged[-1].count == run.first:
            merged[-1].count += run.count
        else:
            merged.append(Run(run.first, run.count, 1 << face))
    return merged


class CubeCapture:
    """Renders CaptureDraws into a CubeTarget with one of the three strategies: shaded (probes) or
    depth only (SphereLight shadow cubes)."""

    def __init__(self, ctx: moderngl.Context, programs: ForwardPrograms, dummy: DummyTextures):
        self.ctx = ctx
        self.programs = programs
        self.dummy = dummy
        self._depth_programs: dict[str, moderngl.Program] = {}

    def capture(self, strategy: str, target: CubeTarget, position, near: float, far: float,
                draws: list[CaptureDraw], env: Environment, textures: Callable, reflections: str,
                lighting: str, faces: Iterable[int] = ALL_FACES, culling: bool = True) -> int:
        """Clear and render `faces` of `target` shaded; returns the number of (object, face) draws."""
        program = self.programs.get(STRATEGY_TARGET[strategy], reflections, lighting)
        bind_environment(program, env)

        def bind(draw: CaptureDraw) -> None:
            set_draw_state(self.ctx, draw.item)
            bind_item(program, draw.item, draw.geometry.has_colors, textures, self.dummy, draw.probes)

        return self._render(strategy, program, bind, target, position, near, far, draws, faces, culling)

    def capture_depth(self, strategy: str, target: CubeTarget, position, near: float, far: float,
                      draws: list[CaptureDraw], faces: Iterable[int] = ALL_FACES) -> int:
        """Depth only, both sides of every surface (thin geometry casts too): a shadow cube."""
        program = self._depth_program(strategy)

        def bind(draw: CaptureDraw) -> None:
            self.ctx.disable(moderngl.CULL_FACE | moderngl.BLEND)
            program["u_model"].value = gl_matrix(draw.item.world)

        return self._render(strategy, program, bind, target, position, near, far, draws, faces, True,
                            cluster_culling=False)

    def _depth_program(self, strategy: str) -> moderngl.Program:
        if strategy not in self._depth_programs:
            target = STRATEGY_TARGET[strategy]
            self._depth_programs[strategy] = load_program(
                self.ctx, "mesh_transform.vert", "shadow_depth.frag",
                geometry="probe_capture.geom" if target == TARGET_GS else None,
                defines={"CAPTURE_TARGET": target}, extensions=LAYER_EXTENSION if target == TARGET_INSTANCED else ())
        return self._depth_programs[strategy]

    def _render(self, strategy: str, program: moderngl.Program, bind: Callable, target: CubeTarget, position,
                near: float, far: float, draws: list[CaptureDraw], faces: Iterable[int], culling: bool,
                cluster_culling: bool = True) -> int:
        faces = tuple(sorted(set(faces)))
        ctx = self.ctx
        for f in faces:
            target.use(target.faces[f])
            ctx.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        if not faces or not draws:
            return 0
        raster_side, fit = raster_fit(target.size)
        view_projections = fit @ capture_projection(near, far).astype(np.float64) @ capture_views(position).astype(np.float64)
        view_projections = view_projections.astype(np.float32)
        wanted = sum(1 << f for f in faces)
        planes = face_frustum_planes(position, near, far)
        masks = face_masks(draws, position, near, far, faces) if culling else [wanted] * len(draws)
        runs = [draw_runs(draw, mask, planes, position, culling and cluster_culling) for draw, mask in zip(draws, masks)]
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.front_face = "ccw"
        face_draws = 0

        def use(fbo: moderngl.Framebuffer) -> None:
            # drawing is limited to the size x size attachments (GL 4.3 section 9.2.2)
            target.use(fbo)
            ctx.viewport = (0, 0, raster_side, raster_side)

        if strategy == "multipass":
            for f in faces:
                use(target.faces[f])
                program["u_viewProj"].value = gl_matrix(view_projections[f])
                for draw, draw_run_list in zip(draws, runs):
                    per_face = face_runs(draw_run_list, f)
                    if per_face:
                        bind(draw)
                        for run in per_face:
                            _render_run(ctx, program, draw, run, instances=1)
                        face_draws += 1
        else:
            use(target.layered)
            program["u_faceViewProj"].value = [gl_matrix(m) for m in view_projections]
            if strategy == "gs":
                program["u_keepAllTriangles"].value = not culling
            for draw, draw_run_list, mask in zip(draws, runs, masks):
                if not draw_run_list:
                    continue
                bind(draw)
                for run in draw_run_list:
                    face_list = [f for f in ALL_FACES if run.mask & (1 << f)]
                    if strategy == "gs":
                        program["u_faceMask"].value = run.mask
                        _render_run(ctx, program, draw, run, instances=1)
                    else:
                        program["u_faceList"].value = face_list + [0] * (6 - len(face_list))
                        _render_run(ctx, program, draw, run, instances=len(face_list))
                face_draws += bin(mask).count("1")
        ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE | moderngl.BLEND)
        return face_draws

    def release(self) -> None:
        for program in self._depth_programs.values():
            program.release()
        self._depth_programs.clear()


def _render_run(ctx: moderngl.Context, program: moderngl.Program, draw: CaptureDraw, run: Run, instances: int) -> None:
    draw.geometry.vao(ctx, program).render(moderngl.TRIANGLES, vertices=3 * run.count, first=3 * run.first,
                                           instances=instances)


def set_draw_state(ctx: moderngl.Context, item: DrawItem) -> None:
    """Back-face culling unless doubleSided (a mirroring transform, det < 0, turns the front face
    clockwise); premultiplied blending for opacity < 1."""
    if item.double_sided:
        ctx.disable(moderngl.CULL_FACE)
    else:
        ctx.enable(moderngl.CULL_FACE)
        ctx.cull_face = "back"
    ctx.front_face = "cw" if np.linalg.det(np.asarray(item.world, np.float64)[:3, :3]) < 0.0 else "ccw"
    if is_transparent(item):
        ctx.enable(moderngl.BLEND)
        ctx.blend_func = (moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA, moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA)
    else:
        ctx.disable(moderngl.BLEND)


def draw_order(draws: list[CaptureDraw], eye) -> list[CaptureDraw]:
    """Opaque objects near to far from `eye` (the early depth test then skips shading hidden
    fragments), then transparent ones far to near, by the nearest point of each world bounding
    sphere. Deterministic, so every capture strategy draws one order."""
    if not draws:
        return []
    centres, radii = world_spheres(draws)
    distance = np.linalg.norm(centres - np.asarray(eye, np.float64), axis=1) - radii
    transparent = [is_transparent(d.item) for d in draws]
    opaque = sorted((k for k in range(len(draws)) if not transparent[k]), key=lambda k: (distance[k], k))
    blended = sorted((k for k in range(len(draws)) if transparent[k]), key=lambda k: (-distance[k], k))
    return [draws[k] for k in opaque + blended]


def is_transparent(item: DrawItem) -> bool:
    """Blended (premultiplied) rather than opaque: opacity below 1 or an opacity texture."""
    return item.material.opacity < 1.0 or "opacity" in item.material.textures


def measure_strategies(run: Callable[[str], None], repeats: int = 3) -> dict[str, float]:
    """Median ms of `run(strategy)` per strategy, interleaved so drift hits all alike."""
    samples: dict[str, list[float]] = {s: [] for s in STRATEGIES}
    for _ in range(repeats):
        for strategy in STRATEGIES:
            start = time.perf_counter()
            run(strategy)
            samples[strategy].append((time.perf_counter() - start) * 1e3)
    return {s: float(np.median(v)) for s, v in samples.items()}
