"""The split-sum table against a brute-force integral of the same GGX lobe over the hemisphere."""

from __future__ import annotations

import numpy as np
import pytest

from renderer.shading.brdf_lut import LUT_SIZE, environment_brdf_table


def directional_albedo(no_v: float, roughness: float, steps: int = 400) -> float:
    """F0 = 1 (F = 1): integral of D(h) V(n.v, n.l) (n.l) over l, midpoint rule in (theta, phi)."""
    alpha = max(roughness * roughness, 1e-3)
    theta = (np.arange(steps) + 0.5) / steps * (np.pi / 2)
    phi = (np.arange(2 * steps) + 0.5) / (2 * steps) * (2 * np.pi)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    light = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=-1)
    view = np.array([np.sqrt(1 - no_v * no_v), 0.0, no_v])
    half = light + view
    half /= np.linalg.norm(half, axis=-1, keepdims=True)
    no_h, no_l = half[..., 2], light[..., 2]
    a2 = alpha * alpha
    d = a2 / (np.pi * (no_h * no_h * (a2 - 1) + 1) ** 2)
    v = 0.5 / (no_l * np.sqrt(no_v * no_v * (1 - a2) + a2) + no_v * np.sqrt(no_l * no_l * (1 - a2) + a2))
    solid_angle = np.sin(t) * (np.pi / 2 / steps) * (2 * np.pi / (2 * steps))
    return float(np.sum(d * v * no_l * solid_angle))


@pytest.mark.parametrize("row, column", [(4, 24), (16, 16), (16, 31), (24, 8), (31, 28)])
def test_table_matches_the_hemisphere_integral(row, column):
    table = environment_brdf_table()
    roughness, no_v = (row + 0.5) / LUT_SIZE, (column + 0.5) / LUT_SIZE
    assert table[row, column].sum() == pytest.approx(directional_albedo(no_v, roughness), rel=0.02)


def test_mirror_limit_keeps_all_energy_and_fresnel_is_small_at_normal_incidence():
    table = environment_brdf_table()
    assert table[0, LUT_SIZE // 2:].sum(axis=-1) == pytest.approx(1.0, abs=0.005)
    assert np.all(table[:, -1, 1] < 0.01), "Schlick's (1 - v.h)^5 vanishes at normal incidence"
