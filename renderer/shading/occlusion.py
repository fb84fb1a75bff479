"""Occlusion culling of a pass's opaque draws, in two phases, from one frame to the next.

Phase one draws every opaque draw that the last frame did not find hidden, front to back, each
group (one instanced call) under a samples-passed query: a group none of whose samples passed the
depth test when it was drawn lies behind what was drawn before it, so it is hidden in the frame.
The draws the last frame found hidden are held back; after phase one each held-back draw worth
testing (at least OCCLUSION_MIN_TRIANGLES triangles) has its world bounding box, grown by
OCCLUSION_BOX_MARGIN, rasterised against phase one's depth under a query (depth test <, no writes):
a box with no sample passing is behind what phase one drew, so the draw inside it is too (the box
holds the draw and its faces towards the eye lie in front of the draw's surface). Phase two draws
the held-back draws whose box passed, again under queries. The draws that were hidden are what the
next frame holds back.

The pixels never rest on the history: a draw the last frame hid that shows now is drawn in phase
two, so a frame has the pixels it would have with every draw drawn, except where two surfaces lie at
exactly one depth (the order of their draws picks the colour). A box crossing the near plane (the
eye inside it or at it) always counts as passed. The queries cost no extra rasterisation for what
is drawn; only the held-back draws' boxes are rasterised.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence

import moderngl
import numpy as np

from ..gl.framebuffer import write_masks
from ..gl.shaders import load_program
from ..gl.uniforms import gl_matrix, uniform
from ..scene.types import DrawItem
from ..scene.xform import box_corners
from .draws import CaptureDraw, is_transparent

# Below this many triangles a draw costs about what its box test does: it is drawn, never tested.
OCCLUSION_MIN_TRIANGLES = 256
# Boxes grow by this fraction of their diagonal (plus the absolute term, world units) on each side,
# so a face of a draw lying on its box stays behind the box's face despite depth rounding.
OCCLUSION_BOX_MARGIN = 0.01
OCCLUSION_BOX_MARGIN_ABS = 1e-4

# the 12 triangles of a box, as indices into its corners (scene/xform.py box_corners: x in bit 2,
# y in bit 1, z in bit 0), counter-clockwise seen from outside: with back faces culled only the
# faces towards the eye are tested (the eye is outside every tested box), half the samples
BOX_TRIANGLES = np.array([0, 6, 4, 0, 2, 6, 1, 7, 3, 1, 5, 7, 0, 5, 1, 0, 4, 5,
                          2, 7, 6, 2, 3, 7, 0, 3, 2, 0, 1, 3, 4, 7, 5, 4, 6, 7], np.int64)


def occlusion_key(item: DrawItem) -> Hashable:
    """Who a draw is from one frame to the next: its prim (or instance) path and geometry."""
    return item.path, item.geometry_key


def box_triangles(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(N, 36, 3) float32 triangle vertices of the boxes [lo, hi] (N, 3 each)."""
    return box_corners(lo, hi)[:, BOX_TRIANGLES].astype(np.float32)


def crosses_near_plane(lo: np.ndarray, hi: np.ndarray, view_projection: np.ndarray) -> np.ndarray:
    """(N,) bool: some corner of box [lo, hi] lies in front of the near plane (clip z < -w)."""
    corners = box_corners(lo, hi)
    clip = np.concatenate([corners, np.ones((*corners.shape[:2], 1))], axis=2) @ np.asarray(view_projection, np.float64).T
    return np.any(clip[..., 2] < -clip[..., 3], axis=1)


class OcclusionCuller:
    """The two phases for one pass (see the module): `split` before phase one, `observe` around
    each opaque group drawn, `test` the held-back draws after phase one, `conclude` after phase two."""

    def __init__(self, ctx: moderngl.Context):
        self.ctx = ctx
        self.program = load_program(ctx, "occlusion_box.vert", "occlusion_box.frag")
        self.hidden: set[Hashable] = set()  # the last frame's hidden draws
        self._queries: list[moderngl.Query] = []
        self._observed: list[tuple[Sequence[CaptureDraw], moderngl.Query]] = []
        self._failed: list[CaptureDraw] = []  # held-back draws whose box did not pass

    @staticmethod
    def testable(draw: CaptureDraw) -> bool:
        return not is_transparent(draw.item) and draw.geometry.triangle_count >= OCCLUSION_MIN_TRIANGLES

    def split(self, draws: Sequence[CaptureDraw]) -> tuple[list[CaptureDraw], list[CaptureDraw]]:
        """(phase one, held back): the testable draws the last frame hid are held back, in order."""
        self._observed, self._failed = [], []
        held = [d for d in draws if self.testable(d) and occlusion_key(d.item) in self.hidden]
        held_ids = {id(d) for d in held}
        return [d for d in draws if id(d) not in held_ids], held

    def observe(self, draws: Sequence[CaptureDraw]) -> moderngl.Query:
        """The query to draw one opaque group (its `draws`) under."""
        query = self._query(len(self._observed))
        self._observed.append((draws, query))
        return query

    def test(self, held: Sequence[CaptureDraw], fbo: moderngl.Framebuffer, view_projection: np.ndarray) -> list[CaptureDraw]:
        """The held-back draws whose grown world box passes the depth test against `fbo`, in order."""
        if not held:
            return []
        passed = self._boxes_pass(held, fbo, view_projection)
        self._failed = [d for d, shows in zip(held, passed) if not shows]
        return [d for d, shows in zip(held, passed) if shows]

    def conclude(self) -> int:
        """Remember this frame's hidden draws for the next one; returns how many there are."""
        hidden = [d for draws, query in self._observed if query.samples == 0 for d in draws] + self._failed
        self.hidden = {occlusion_key(d.item) for d in hidden if self.testable(d)}
        self._observed, self._failed = [], []
        return len(self.hidden)

    def _query(self, k: int) -> moderngl.Query:
        while len(self._queries) <= k:
            self._queries.append(self.ctx.query(samples=True))
        return self._queries[k]

    def _boxes_pass(self, draws: Sequence[CaptureDraw], fbo: moderngl.Framebuffer, view_projection: np.ndarray) -> np.ndarray:
        """(N,) bool: any sample of each draw's grown world box passes the depth test (<)."""
        ctx = self.ctx
        lo = np.array([d.item.world_bounds_min for d in draws], np.float64)
        hi = np.array([d.item.world_bounds_max for d in draws], np.float64)
        margin = OCCLUSION_BOX_MARGIN * np.linalg.norm(hi - lo, axis=1, keepdims=True) + OCCLUSION_BOX_MARGIN_ABS
        lo, hi = lo - margin, hi + margin
        near = crosses_near_plane(lo, hi, view_projection)
        queries = [self._query(len(self._observed) + k) for k in range(len(draws))]
        buffer = ctx.buffer(box_triangles(lo, hi).tobytes())
        vao = ctx.vertex_array(self.program, [(buffer, "3f", "in_position")])
        uniform(self.program, "u_viewProj").value = gl_matrix(view_projection)
        write_masks(fbo, color=False, depth=False)
        ctx.depth_func = "<"
        ctx.disable(moderngl.BLEND)
        ctx.enable(moderngl.CULL_FACE)
        ctx.cull_face, ctx.front_face = "back", "ccw"
        for k in np.flatnonzero(~near):
            with queries[k]:
                vao.render(moderngl.TRIANGLES, vertices=36, first=36 * int(k))
        write_masks(fbo, color=True, depth=True)
        passed = np.array([bool(near[k]) or queries[k].samples > 0 for k in range(len(draws))])
        vao.release()
        buffer.release()
        return passed

    def release(self) -> None:
        self.program.release()  # moderngl keeps query objects until the context goes
