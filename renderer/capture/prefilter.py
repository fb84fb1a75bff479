"""GGX prefiltering of a cube map into a mip chain: level m holds the radiance a surface of
perceptual roughness m / (M - 1) reflects (M levels down to 1 x 1), by filtered importance
sampling with SAMPLE_COUNT samples per texel, NARROW_SAMPLE_COUNT for the levels whose lobe spans
few of their texels (NARROW_LOBE, NARROW_ROUGHNESS; renderer/shaders/cubemap_prefilter.frag reads
the samples `sample_table` lays out once per level). A level of roughness 0 is the source's level
0, copied."""

from __future__ import annotations

from collections.abc import Callable

import moderngl
import numpy as np

from ..gl.context import RawGL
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


def hammersley(count: int) -> np.ndarray:
    """(count, 2) float64: the Hammersley points (i / count, radical inverse of i in base 2)."""
    i = np.arange(count, dtype=np.uint64)
    bits = np.zeros(count, np.uint64)
    for b in range(32):  # reverse the 32 bits of i
        bits |= ((i >> np.uint64(b)) & np.uint64(1)) << np.uint64(31 - b)
    return np.column_stack([i / count, bits / 2.0**32])


def sample_table(roughness: float, count: int, source_size: int, source_levels: int,
                 lod_bias: float) -> tuple[np.ndarray, float]:
    """The samples of a level filtered for perceptual `roughness` (> 0), as the shader reads them:
    (K, 4) float32 rows (L in the tangent frame of N = V, z = n.l; source lod), those of `count`
    GGX samples of h with n.l > 0, and 1 / the sum of their n.l. Sample (u, v) (hammersley):
    cos theta_h = sqrt((1 - v) / (1 + (a^2 - 1) v)), phi = 2 pi u, a = roughness^2; L = 2 (n.h) h - n.
    Its lod reads the source mip whose texel solid angle matches its own:
    0.5 log2(omega_s / omega_p) + lod_bias in [0, source_levels - 1], omega_s = 1 / (count pdf),
    pdf = D(h) / 4 (for N = V), omega_p = 4 pi / (6 source_size^2)."""
    alpha = roughness * roughness
    u, v = hammersley(count).T
    cos_theta = np.sqrt((1.0 - v) / (1.0 + (alpha * alpha - 1.0) * v))
    sin_theta = np.sqrt(1.0 - cos_theta * cos_theta)
    phi = 2.0 * np.pi * u
    h = np.column_stack([sin_theta * np.cos(phi), sin_theta * np.sin(phi), cos_theta])
    light = 2.0 * cos_theta[:, None] * h - np.array([0.0, 0.0, 1.0])
    d = cos_theta * cos_theta * (alpha * alpha - 1.0) + 1.0
    pdf = alpha * alpha / (np.pi * d * d) * 0.25  # D_GGX(n.h) / 4
    omega_s = 1.0 / (count * pdf + 1e-6)
    omega_p = 4.0 * np.pi / (6.0 * source_size * source_size)
    lod = np.clip(0.5 * np.log2(omega_s / omega_p) + lod_bias, 0.0, source_levels - 1.0)
    kept = light[:, 2] > 0.0
    return np.column_stack([light, lod])[kept].astype(np.float32), float(1.0 / light[kept, 2].sum())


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
        self._raw = RawGL.get()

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
            side = destination.level_size(level)
            if level_r <= 0.0:  # a mirror's level: the source itself, texel for texel
                if side != source_size:
                    raise ValueError(f"level {level} ({side}^2) of roughness 0 is not the source's size ({source_size}^2)")
                assert destination.color is not None  # a prefilter destination has a colour cube
                self._raw.copy_cube_level(source.glo, 0, destination.color.glo, level, side)
                continue
            count = self.samples(level_r, side)
            program, vao = self._program(count)
            table, weight = sample_table(level_r, count, source_size, source_levels, self.lod_bias)
            uniform(program, "u_source").value = 0
            uniform(program, "u_samples").write(np.pad(table, ((0, count - len(table)), (0, 0))).tobytes())
            uniform(program, "u_sampleCount").value = len(table)
            uniform(program, "u_weight").value = weight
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
