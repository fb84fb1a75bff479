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
world bounding sphere meets that face's frustum (cubemap/faces.py's planes). `culling=False` runs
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
from ..passes.forward import (TARGET_FRAME, TARGET_GS, TARGET_INSTANCED, DummyTextures, Environment,
                              ForwardPrograms, ProbeBinding, bind_environment, bind_item, gl_matrix)
from ..scene.types import DrawItem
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


class CubeCapture:
    """Renders CaptureDraws into a CubeTarget with one of the three strategies."""

    def __init__(self, ctx: moderngl.Context, programs: ForwardPrograms, dummy: DummyTextures):
        self.ctx = ctx
        self.programs = programs
        self.dummy = dummy

    def capture(self, strategy: str, target: CubeTarget, position, near: float, far: float,
                draws: list[CaptureDraw], env: Environment, textures: Callable, reflections: str,
                lighting: str, faces: Iterable[int] = ALL_FACES, culling: bool = True) -> int:
        """Clear and render `faces` of `target`; returns the number of (object, face) draws."""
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
        masks = face_masks(draws, position, near, far, faces) if culling else [wanted] * len(draws)
        program = self.programs.get(STRATEGY_TARGET[strategy], reflections, lighting)
        bind_environment(program, env)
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
                for draw, mask in zip(draws, masks):
                    if mask & (1 << f):
                        self._draw(program, draw, textures, instances=1)
                        face_draws += 1
        else:
            use(target.layered)
            program["u_faceViewProj"].value = [gl_matrix(m) for m in view_projections]
            if strategy == "gs":
                program["u_keepAllTriangles"].value = not culling
            for draw, mask in zip(draws, masks):
                if not mask:
                    continue
                face_list = [f for f in ALL_FACES if mask & (1 << f)]
                if strategy == "gs":
                    program["u_faceMask"].value = mask
                    self._draw(program, draw, textures, instances=1)
                else:
                    program["u_faceList"].value = face_list + [0] * (6 - len(face_list))
                    self._draw(program, draw, textures, instances=len(face_list))
                face_draws += len(face_list)
        ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE | moderngl.BLEND)
        return face_draws

    def _draw(self, program: moderngl.Program, draw: CaptureDraw, textures: Callable, instances: int) -> None:
        set_draw_state(self.ctx, draw.item)
        bind_item(program, draw.item, draw.geometry.has_colors, textures, self.dummy, draw.probes)
        draw.geometry.vao(self.ctx, program).render(moderngl.TRIANGLES, instances=instances)


def set_draw_state(ctx: moderngl.Context, item: DrawItem) -> None:
    """Back-face culling unless doubleSided (a mirroring transform, det < 0, turns the front face
    clockwise); premultiplied blending for opacity < 1."""
    if item.double_sided:
        ctx.disable(moderngl.CULL_FACE)
    else:
        ctx.enable(moderngl.CULL_FACE)
        ctx.cull_face = "back"
    ctx.front_face = "cw" if np.linalg.det(np.asarray(item.world, np.float64)[:3, :3]) < 0.0 else "ccw"
    if item.material.opacity < 1.0 or "opacity" in item.material.textures:
        ctx.enable(moderngl.BLEND)
        ctx.blend_func = (moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA, moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA)
    else:
        ctx.disable(moderngl.BLEND)


def opaque_first(draws: list) -> list:
    """Opaque objects before transparent ones (stable, so strategies keep one order)."""
    return sorted(draws, key=lambda d: d.item.material.opacity < 1.0 or "opacity" in d.item.material.textures)


def measure_strategies(run: Callable[[str], None], repeats: int = 3) -> dict[str, float]:
    """Median ms of `run(strategy)` per strategy, interleaved so drift hits all alike."""
    samples: dict[str, list[float]] = {s: [] for s in STRATEGIES}
    for _ in range(repeats):
        for strategy in STRATEGIES:
            start = time.perf_counter()
            run(strategy)
            samples[strategy].append((time.perf_counter() - start) * 1e3)
    return {s: float(np.median(v)) for s, v in samples.items()}
