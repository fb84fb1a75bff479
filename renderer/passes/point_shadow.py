"""Shadow cubes of SphereLights: depth-only captures from the light's centre with the same layered
machinery as probes (CubeCapture.capture_depth), sampled with samplerCubeShadow. The stored depth
along direction d is the face projection's window depth of z = max(|d.x|, |d.y|, |d.z|):
    depth = ((f + n) / (f - n) - 2 f n / ((f - n) z)) / 2 + 1/2."""

from __future__ import annotations

from dataclasses import dataclass

import moderngl
import numpy as np

from ..capture.cube import CubeCapture
from ..gl.constants import MAX_POINT_SHADOWS
from ..gl.framebuffer import CubeTarget
from ..scene.types import Light
from ..shading.draws import CaptureDraw
from .shadow import kept_key

POINT_SHADOW_SIZE = 512
POINT_SHADOW_NEAR = 0.05  # scene units


@dataclass
class PointShadow:
    light_index: int
    cube: moderngl.TextureCube  # depth, compare mode on
    near: float
    far: float
    texel_world: float  # one texel at unit distance (2 / size): the normal offset scales with distance
    generation: int = 0  # the cubes drawn so far by its pass: another when the cube holds another


class PointShadowPass:
    def __init__(self, ctx: moderngl.Context, capture: CubeCapture, size: int = POINT_SHADOW_SIZE):
        self.ctx = ctx
        self.capture = capture
        self.size = size
        self.targets: list[CubeTarget] = []
        self._drawn: list[tuple | None] = []  # per target: the kept_key of what it holds
        self._drawn_geometries: list = []  # the geometries of those keys, held so their ids stay theirs
        self.generation = 0  # cubes drawn so far

    def render(self, strategy: str, lights: list[Light], indices: list[int], draws: list[CaptureDraw], textures,
               bounds_min, bounds_max) -> list[PointShadow]:
        """A shadow cube for each sphere light lights[k], k in `indices` (at most MAX_POINT_SHADOWS);
        `textures` gives the scene's textures (GpuScene.texture), which cutouts read."""
        spheres = [(k, lights[k]) for k in indices[:MAX_POINT_SHADOWS]]
        while len(self.targets) < len(spheres):
            target = CubeTarget(self.ctx, self.size, f"point-shadow#{len(self.targets)}", with_color=False)
            assert target.depth is not None  # a depth-only target
            target.depth.compare_func = "<="
            target.depth.filter = (moderngl.LINEAR, moderngl.LINEAR)
            self.targets.append(target)
            self._drawn.append(None)
        corners = np.array([[x, y, z] for x in (bounds_min[0], bounds_max[0]) for y in (bounds_min[1], bounds_max[1])
                            for z in (bounds_min[2], bounds_max[2])], np.float64)
        shadows = []
        pairs = [(draw.item, draw.geometry) for draw in draws]
        for k, ((index, light), target) in enumerate(zip(spheres, self.targets)):
            position = np.asarray(light.position, np.float64)
            far = max(float(np.max(np.linalg.norm(corners - position, axis=1))) * 1.01, POINT_SHADOW_NEAR * 10.0)
            key = kept_key(pairs, position.tobytes(), far)  # a cube is kept while nothing it shows moved
            if key != self._drawn[k]:  # (the strategies draw the same depth: any may keep it)
                self.capture.capture_depth(strategy, target, position, POINT_SHADOW_NEAR, far, draws, textures)
                self._drawn[k] = key
                self.generation += 1
            assert target.depth is not None
            shadows.append(PointShadow(index, target.depth, POINT_SHADOW_NEAR, far, 2.0 / self.size, self.generation))
        self._drawn_geometries = [draw.geometry for draw in draws]
        return shadows

    @property
    def nbytes(self) -> int:
        return sum(t.nbytes for t in self.targets)

    def release(self) -> None:
        for target in self.targets:
            target.release()
        self.targets.clear()
        self._drawn.clear()
        self._drawn_geometries = []
