"""The split-sum environment BRDF as a lookup table (Karis 2013): for n.v and perceptual roughness,
the scale A and bias B of the specular weight F0 * A + F90 * B of a GGX lobe under uniform light,

    A = 1/N sum (1 - Fc) G_vis,   B = 1/N sum Fc G_vis,   Fc = (1 - v.h)^5,
    G_vis = V(n.v, n.l, alpha) 4 (n.l) (v.h) / (n.h)     (height-correlated Smith V, as in direct light)

over N Hammersley samples of the GGX distribution of h (alpha = roughness^2). Computed once per
process with numpy and uploaded as an RG32F texture (x: n.v, y: roughness)."""

from __future__ import annotations

from functools import lru_cache

import moderngl
import numpy as np

LUT_SIZE = 32
LUT_SAMPLES = 1024
MIN_ALPHA = 1e-3  # GGX degenerates at alpha 0: the mirror limit is reached through a tiny lobe


def _hammersley(count: int) -> tuple[np.ndarray, np.ndarray]:
    i = np.arange(count, dtype=np.uint32)
    bits: np.ndarray = i.copy()  # uint32 throughout: numpy keeps the dtype, its stubs widen it
    bits = ((bits << 16) | (bits >> 16)) & 0xFFFFFFFF
    bits = ((bits & 0x55555555) << 1) | ((bits & 0xAAAAAAAA) >> 1)
    bits = ((bits & 0x33333333) << 2) | ((bits & 0xCCCCCCCC) >> 2)
    bits = ((bits & 0x0F0F0F0F) << 4) | ((bits & 0xF0F0F0F0) >> 4)
    bits = ((bits & 0x00FF00FF) << 8) | ((bits & 0xFF00FF00) >> 8)
    return i / count, bits.astype(np.float64) / 2.0**32


@lru_cache(maxsize=1)
def environment_brdf_table(size: int = LUT_SIZE, samples: int = LUT_SAMPLES) -> np.ndarray:
    """(size, size, 2) float32: [roughness row, n.v column] -> (A, B), cell centres (k + 0.5)/size."""
    centres = (np.arange(size) + 0.5) / size
    no_v = centres[None, :, None]  # (1, size, 1)
    roughness = centres[:, None, None]
    alpha = np.maximum(roughness * roughness, MIN_ALPHA)
    u, v = _hammersley(samples)
    cos_h = np.sqrt((1.0 - v) / (1.0 + (alpha * alpha - 1.0) * v))  # (size, 1, samples)
    sin_h = np.sqrt(1.0 - cos_h * cos_h)
    phi = 2.0 * np.pi * u
    # view in the x-z plane: v = (sin, 0, cos); h from the GGX sample; l = reflect(-v, h)
    view = np.stack([np.sqrt(1.0 - no_v * no_v), np.zeros_like(no_v), no_v], axis=-1)  # (1, size, 1, 3)
    half = np.stack([sin_h * np.cos(phi), sin_h * np.sin(phi), cos_h], axis=-1)  # (size, 1, samples, 3)
    vo_h = np.sum(view * half, axis=-1)  # (size, size, samples)
    no_l = np.clip(2.0 * vo_h * half[..., 2] - view[..., 2], 0.0, 1.0)
    no_h = np.broadcast_to(half[..., 2], no_l.shape)
    a2 = np.broadcast_to(alpha * alpha, no_l.shape)
    nv = np.broadcast_to(no_v, no_l.shape)
    visibility = 0.5 / np.maximum(no_l * np.sqrt(nv * nv * (1.0 - a2) + a2) + nv * np.sqrt(no_l * no_l * (1.0 - a2) + a2), 1e-12)
    g_vis = np.where(no_l > 0.0, visibility * 4.0 * no_l * np.clip(vo_h, 0.0, 1.0) / np.maximum(no_h, 1e-12), 0.0)
    fresnel = (1.0 - np.clip(vo_h, 0.0, 1.0)) ** 5
    table = np.stack([np.mean((1.0 - fresnel) * g_vis, axis=-1), np.mean(fresnel * g_vis, axis=-1)], axis=-1)
    return table.astype(np.float32)


def environment_brdf_texture(ctx: moderngl.Context) -> moderngl.Texture:
    table = environment_brdf_table()
    texture = ctx.texture((table.shape[1], table.shape[0]), 2, table.tobytes(), dtype="f4")
    texture.filter = (moderngl.LINEAR, moderngl.LINEAR)
    texture.repeat_x = texture.repeat_y = False
    return texture
