"""GGX prefiltering of a cube map by dense quadrature over its texels: the reference the engine's
mip chain is measured against (tests/test_prefilter_accuracy.py, tests/test_prefilter_sphere.py,
bench/prefilter.py), written independently of renderer/shaders/cubemap_prefilter.frag.

For an output direction n (N = V = R, as the split sum assumes) and the source texels' directions
l and exact solid angles omega_l,

    P(n) = sum_l L(l) w(l) / sum_l w(l),   w(l) = D(n.h) (n.l)+ omega_l,   h = (n + l) / |n + l|,
    D(c) = alpha^2 / (pi (c^2 (alpha^2 - 1) + 1)^2),   alpha = roughness^2 (SPEC §3),

the integral that the importance-sampled estimator sum L(l_k)(n.l_k) / sum (n.l_k) (h_k drawn
with pdf D(h)(n.h), so l_k has pdf D(h)/4 for N = V) converges to. (n.h)^2 = (1 + n.l)/2, so
D(n.h) = D_c(n.l) and the constant alpha^2/pi cancels in the ratio: w ~ (n.l)+ / d^2 omega_l,
d = 1 + (alpha^2 - 1)(1 + n.l)/2.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import moderngl
import numpy as np

from renderer.capture import prefilter as prefilter_module
from renderer.capture.prefilter import LOD_BIAS, SAMPLE_COUNT, Prefilter, level_roughness
from renderer.cubemap.faces import face_directions, texel_solid_angles
from renderer.gl.framebuffer import CubeTarget

if TYPE_CHECKING:  # an annotation only: bench/prefilter.py imports this file too
    import pytest

MIN_SIDE = 8  # levels checked: those of at least MIN_SIDE texels a side

CHUNK_ELEMENTS = 1 << 23  # output x source pairs per product (32 MiB per float32 array)


def prefilter_reference(faces: np.ndarray, roughness: float, size: int,
                        out_faces: tuple[int, ...] = tuple(range(6))) -> tuple[np.ndarray, np.ndarray]:
    """The GGX convolution P of `faces` ((6, n, n, C) float, `faces` layout) at the texel centres
    of a size x size cube's `out_faces`, and dP/d(roughness), both (F, size, size, C) float64."""
    outputs = face_directions(size)[list(out_faces)].reshape(-1, 3)
    value, slope = ggx_convolution(faces, roughness, outputs)
    shape = (len(out_faces), size, size, faces.shape[-1])
    return value.reshape(shape), slope.reshape(shape)


def ggx_convolution(faces: np.ndarray, roughness: float, outputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """P of `faces` ((6, n, n, C) float) along unit `outputs` ((K, 3)), and dP/d(roughness), both
    (K, C) float64, alpha = roughness^2 (SPEC §3). dP/dr = (sum dw L - P sum dw) / sum w with
    d ln w / d alpha = -4 alpha (n.h)^2 / d = -4 alpha (1 - 1/d) / (alpha^2 - 1), dalpha/dr = 2 r."""
    n, channels = faces.shape[1], faces.shape[-1]
    alpha = roughness * roughness
    dalpha = 2.0 * roughness
    a2m1 = alpha * alpha - 1.0
    directions = face_directions(n).reshape(-1, 3)
    omega = np.broadcast_to(texel_solid_angles(n), (6, n, n)).reshape(-1, 1)
    # [l, 1] . [n, 0] = n.l and [l, 1] . [n a2m1/2, 1 + a2m1/2] = d; [omega L, omega] . w gives
    # the weighted sum and the normalisation in one product
    sources = np.concatenate([directions, np.ones((len(directions), 1))], axis=1).astype(np.float32)
    weighted = np.concatenate([omega * faces.reshape(-1, channels), omega], axis=1).astype(np.float32)
    sums = np.empty((len(outputs), channels + 1))
    dsums = np.empty_like(sums)
    step = max(1, CHUNK_ELEMENTS // len(sources))
    for start in range(0, len(outputs), step):
        block = outputs[start:start + step]
        # only l.m > cos(pi/2 + rho) can have n.l > 0 (m: the block's mean direction, rho: its radius)
        mean = block.mean(axis=0) / max(float(np.linalg.norm(block.mean(axis=0))), 1e-12)
        rho = np.arccos(np.clip(np.min(block @ mean), -1.0, 1.0))
        near = sources[:, :3] @ mean > np.cos(min(np.pi, 0.5 * np.pi + rho)) - 1e-6
        rows = np.zeros((2 * len(block), 4), np.float32)
        rows[: len(block), :3] = block
        rows[len(block):, :3] = 0.5 * a2m1 * block
        rows[len(block):, 3] = 1.0 + 0.5 * a2m1
        both = rows @ sources[near].T
        w, inv_d = np.maximum(both[: len(block)], 0.0), np.reciprocal(both[len(block):])
        w *= inv_d
        w *= inv_d
        sums[start:start + step] = w @ weighted[near]
        w *= inv_d
        dsums[start:start + step] = sums[start:start + step] - w @ weighted[near]
    dsums *= -4.0 * alpha * dalpha / a2m1
    value = sums[:, :-1] / sums[:, -1:]
    slope = (dsums[:, :-1] - value * dsums[:, -1:]) / sums[:, -1:]
    return value, slope


def blur_faces(faces: np.ndarray, sigma: float = 1.0) -> np.ndarray:
    """Each face blurred by a separable Gaussian of `sigma` texels (edges clamped within the face)."""
    radius = int(np.ceil(3.0 * sigma))
    taps = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
    taps /= taps.sum()
    out = np.asarray(faces, np.float64)
    for axis in (1, 2):
        pad = [(0, 0)] * out.ndim
        pad[axis] = (radius, radius)
        padded = np.pad(out, pad, mode="edge")
        side = out.shape[axis]
        out = sum(t * np.take(padded, np.arange(k, k + side), axis=axis) for k, t in enumerate(taps))
    return out


def psnr(result: np.ndarray, reference: np.ndarray) -> float:
    """10 log10(peak^2 / MSE) in dB, peak = the reference's largest value."""
    mse = float(np.mean((result - reference) ** 2))
    return float("inf") if mse == 0.0 else 10.0 * np.log10(float(np.max(reference)) ** 2 / mse)


def fitted_roughness(result: np.ndarray, value: np.ndarray, slope: np.ndarray, roughness: float) -> float:
    """The roughness r whose convolution best fits `result` (least squares, one Gauss-Newton step
    from `roughness` on the sigma = 1 blurred images): r = r0 + <b(R - P), b(P')> / <b(P'), b(P')>."""
    residual, direction = blur_faces(result - value), blur_faces(slope)
    return roughness + float(np.sum(residual * direction) / np.sum(direction * direction))


def synthetic_source(n: int) -> np.ndarray:
    """A (6, n, n, 4) float32 test cube map: a dim checker (8 squares a face side), three bright
    Gaussian spots (0.08 rad) of different colours, and coverage 0 (colour 0, premultiplied) over
    a cap around -Y."""
    dirs = face_directions(n)
    checker = ((np.floor(np.arctan2(dirs[..., 0], dirs[..., 2]) * 4.0 / np.pi)
                + np.floor(np.arccos(np.clip(dirs[..., 1], -1.0, 1.0)) * 8.0 / np.pi)) % 2)
    rgb = np.repeat((0.05 + 0.15 * checker)[..., None], 3, axis=-1)
    spots = ((0.6, 0.5, 0.62), (-0.7, 0.2, -0.68), (0.1, 0.95, -0.3))
    colours = ((8.0, 4.0, 1.0), (1.0, 6.0, 2.0), (2.0, 2.0, 10.0))
    for centre, colour in zip(spots, colours, strict=True):
        axis = np.asarray(centre) / np.linalg.norm(centre)
        rgb += np.exp(-(1.0 - dirs @ axis) / (0.5 * 0.08 ** 2))[..., None] * np.asarray(colour)
    coverage = (dirs[..., 1] > -0.8).astype(np.float64)[..., None]
    return np.concatenate([rgb * coverage, coverage], axis=-1).astype(np.float32)


def checker_source(n: int, squares: int = 8) -> np.ndarray:
    """A (6, n, n, 4) float32 cube map of fine detail only: on every face a checker of squares x
    squares texel-aligned squares of 0.1 and 1.1, coverage 1. Its convolution is nearly flat, so it
    has no roughness to fit (level_scores' ratio is meaningless on it); a prefilter whose samples
    all read level 0 aliases on it at every level."""
    index = np.arange(n) * squares // n
    checker = ((index[:, None] + index[None, :]) % 2).astype(np.float32)
    rgb = np.broadcast_to((0.1 + checker)[None, :, :, None], (6, n, n, 3))
    return np.concatenate([rgb, np.ones((6, n, n, 1), np.float32)], axis=-1)


def prefiltered_levels(ctx: moderngl.Context, prefilter: Prefilter, faces: np.ndarray) -> list[np.ndarray]:
    """Every level of `prefilter`'s chain of `faces` ((6, n, n, 4), uploaded as an RGBA16F cube
    like a probe's capture), each (6, side, side, 4) float64."""
    n = faces.shape[1]
    source = ctx.texture_cube((n, n), 4, faces.astype("f2").tobytes(), dtype="f2")
    chain = CubeTarget(ctx, n, "prefilter-check", color_mips=True, with_depth=False)
    try:
        prefilter.run(source, n, chain)
        return [chain.read_level(m).astype(np.float64) for m in range(chain.levels)]
    finally:
        chain.release()
        source.release()


@dataclass(frozen=True)
class LevelReference:
    level: int
    roughness: float  # SPEC §3: m / (M - 1)
    faces: tuple[int, ...]  # the faces compared
    value: np.ndarray
    slope: np.ndarray


def chain_references(faces: np.ndarray, out_faces: tuple[int, ...] = tuple(range(6))) -> list[LevelReference]:
    """The reference of every rough level of at least MIN_SIDE texels a side of `faces`' chain."""
    n = faces.shape[1]
    levels = int(n).bit_length()
    return [LevelReference(m, level_roughness(m, levels), out_faces,
                           *prefilter_reference(faces.astype(np.float64), level_roughness(m, levels), n >> m,
                                                out_faces))
            for m in range(1, levels) if n >> m >= MIN_SIDE]


def level_scores(chain: list[np.ndarray], references: list[LevelReference]) -> list[tuple[int, float, float]]:
    """(level, PSNR dB after a sigma = 1 blur, fitted / nominal roughness) per referenced level."""
    scores = []
    for ref in references:
        result = chain[ref.level][list(ref.faces)]
        scores.append((ref.level, psnr(blur_faces(result), blur_faces(ref.value)),
                       fitted_roughness(result, ref.value, ref.slope, ref.roughness) / ref.roughness))
    return scores


# mistakes a prefilter can make, planted by planted_prefilter
PREFILTER_MISTAKES = ("roughness read as alpha", "lod bias doubled", "source mips ignored")


def planted_prefilter(ctx: moderngl.Context, monkeypatch: pytest.MonkeyPatch, mistake: str) -> Prefilter:
    """A Prefilter with one of PREFILTER_MISTAKES (the caller releases it): roughness^2 passed
    as each level's roughness (alpha = r^4, until `monkeypatch` undoes it), the original lod bias
    + 1 doubled (a zero bias doubles to itself), or every sample read from the source's level 0."""
    if mistake == "roughness read as alpha":
        monkeypatch.setattr(prefilter_module, "level_roughness", lambda m, levels: level_roughness(m, levels) ** 2)
        return Prefilter(ctx)
    if mistake == "lod bias doubled":
        return Prefilter(ctx, SAMPLE_COUNT, 2.0 * max(LOD_BIAS, 1.0))
    if mistake == "source mips ignored":
        return Prefilter(ctx, SAMPLE_COUNT, LOD_BIAS, source_levels=1)
    raise ValueError(mistake)
