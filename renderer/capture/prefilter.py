"""GGX prefiltering of a cube map into a mip chain: level m holds the radiance a surface of
perceptual roughness m / (M - 1) reflects (M levels down to 1 x 1), by filtered importance
sampling with SAMPLE_COUNT samples per texel, NARROW_SAMPLE_COUNT for the levels whose lobe spans
few of their texels (NARROW_LOBE, NARROW_ROUGHNESS; renderer/shaders/cubemap_prefilter.frag)."""

from __future__ import annotations

from collections.abc import Callable

import moderngl
import numpy as np

from ..gl.framebuffer import CubeTarget
from ..gl.shaders import load_program
from ..gl.uniforms import uniform
from ..shading.targets import LAYER_EXTENSION

# measured against the dense quadrature of tests/ggx_reference.py (bench/prefilter.py): 32 samples
# with lod bias + 1 fitted 1.03-1.08x the nominal roughness at 33 dB on 128^2; 64 with bias 0 fit
# within 1.1 % at >= 46 dB on 32^2-128^2
SAMPLE_COUNT = 64
LOD_BIAS = 0.0  # added to the source lod of each sample's footprint, 0.5 log2(omega_s / omega_p)
# a level whose lobe spans few of its texels, alpha * side <= NARROW_LOBE (alpha = r^2, side: the
# level's face size; the reflected lobe, about 2 alpha rad, covers 4 alpha side / pi texels), at
# roughness <= NARROW_ROUGHNESS (the range measured), takes half the samples, each reading a
# footprint twice as large: within 2 % at >= 43.6 dB on 32^2-128^2 (bench/prefilter.py "64/32:0",
# alpha * side 0.6-1.8, roughness 0.14-0.33); at 2.7 a filament bake's level 1 of sharp markers
# fell from 33.7 to 28.6 dB. Level 1 of a 256^2 probe (1/64 * 128 = 2) is 60 % of its chain's
# cost (86 -> 38 ms).
NARROW_SAMPLE_COUNT = 32
NARROW_LOBE = 2.0
NARROW_ROUGHNESS = 1.0 / 3.0


def level_roughness(level: int, levels: int) -> float:
    """Perceptual roughness stored in mip `level` of `levels`: m / (M - 1)."""
    return level / (levels - 1) if levels > 1 else 0.0


def levels_read(roughness: float, levels: int) -> int:
    """How many levels of a chain of `levels` a surface of perceptual roughness up to `roughness`
    weighs: lod = r (M - 1), trilinear, so levels 0 .. ceil(lod) (a whole lod L also fetches level
    L + 1, at weight 0: its texels must be finite, not filtered)."""
    return min(levels, int(np.ceil(roughness * (levels - 1))) + 1)


class Prefilter:
    """sample_count, narrow_sample_count and lod_bias as above; source_levels: how many mips of the
    source the samples may read (None: all, down to 1 x 1; 1: level 0 only, as plain importance
    sampling does)."""

    def __init__(self, ctx: moderngl.Context, sample_count: int = SAMPLE_COUNT, lod_bias: float = LOD_BIAS,
                 source_levels: int | None = None, narrow_sample_count: int = NARROW_SAMPLE_COUNT):
        self.ctx = ctx
        self.lod_bias = lod_bias
        self.source_levels = source_levels
        self.sample_count = sample_count
        self.narrow_sample_count = narrow_sample_count
        self.programs: dict[int, tuple[moderngl.Program, moderngl.VertexArray]] = {}

    def samples(self, roughness: float, side: int) -> int:
        """Samples per texel of a level of face size `side` filtered for perceptual `roughness`."""
        narrow = roughness <= NARROW_ROUGHNESS and roughness * roughness * side <= NARROW_LOBE
        return self.narrow_sample_count if narrow else self.sample_count

    def _program(self, samples: int) -> tuple[moderngl.Program, moderngl.VertexArray]:
        if samples not in self.programs:
            program = load_program(self.ctx, "cubemap_fill.vert", "cubemap_prefilter.frag",
                                   defines={"SAMPLE_COUNT": samples}, extensions=LAYER_EXTENSION)
            self.programs[samples] = (program, self.ctx.vertex_array(program, []))
        return self.programs[samples]

    def run(self, source: moderngl.TextureCube, source_size: int, destination: CubeTarget,
            roughness: Callable[[int, int], float] | None = None, computed: int | None = None) -> None:
        """Fill the mip levels of `destination` from `source` (whose own mips are rebuilt here
        as the lower-resolution reads of filtered importance sampling); level m of M is filtered for
        perceptual roughness `roughness(m, M)` (None: level_roughness). `computed`: only levels
        0 .. computed - 1 are filled (None: all), the others keep what they held."""
        levels = destination.levels
        roughness = roughness or level_roughness
        source_levels = int(source_size).bit_length()
        source.build_mipmaps(0, source_levels - 1)
        if self.source_levels is not None:
            source_levels = min(source_levels, self.source_levels)
        # a sample's lod depends only on its index and the level's roughness (N = V), so it is the
        # same for every texel of a level: reading the nearest mip (bilinear, not trilinear)
        # leaves no seam between texels and measured 25 % faster (64 -> 48 ms for a 256^2 probe)
        source.filter = (moderngl.LINEAR_MIPMAP_NEAREST, moderngl.LINEAR)
        source.use(0)
        self.ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE | moderngl.BLEND)
        for level in range(levels if computed is None else min(levels, computed)):
            level_r = roughness(level, levels)
            program, vao = self._program(self.samples(level_r, destination.level_size(level)))
            uniform(program, "u_source").value = 0
            uniform(program, "u_sourceSize").value = float(source_size)
            uniform(program, "u_sourceLevels").value = float(source_levels)
            uniform(program, "u_lodBias").value = self.lod_bias
            uniform(program, "u_roughness").value = level_r
            destination.use(destination.color_level(level), level)
            vao.render(moderngl.TRIANGLES, vertices=3, instances=6)

    def prefilter_faces(self, faces, levels: int, roughness: Callable[[int, int], float]) -> list[np.ndarray]:
        """The first `levels` mips of the cube `faces` ((6, n, n, 4), linear) prefiltered for
        perceptual roughness roughness(m, levels) at level m, read back as (6, n >> m, n >> m, 4) float32."""
        n = int(np.asarray(faces).shape[1])
        source = self.ctx.texture_cube((n, n), 4, dtype="f2")
        for f in range(6):
            source.write(face=f, data=np.ascontiguousarray(faces[f], np.float16).tobytes())
        destination = CubeTarget(self.ctx, n, "prefilter.faces", color_mips=True, with_depth=False)
        try:
            self.run(source, n, destination, lambda m, _: roughness(min(m, levels - 1), levels))
            return [destination.read_level(m) for m in range(levels)]
        finally:
            destination.release()
            source.release()

    def release(self) -> None:
        for program, vao in self.programs.values():
            vao.release()
            program.release()
        self.programs.clear()
