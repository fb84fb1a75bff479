"""SH9 projection and irradiance: white furnace, a clamped cosine lobe with known coefficients,
basis order and sign, and the shader packing."""

import math

import numpy as np
import pytest

from renderer.cubemap.faces import face_directions, texel_solid_angles
from renderer.cubemap.sh import project_sh9, sh9_shader_uniform, sh_basis, sh_irradiance
from renderer.errors import BadOption


def test_basis_order_and_constants():
    x, y, z = 0.48, 0.6, 0.64  # a unit vector
    expected = [
        0.282095,
        0.488603 * y,
        0.488603 * z,
        0.488603 * x,
        1.092548 * x * y,
        1.092548 * y * z,
        0.315392 * (3 * z * z - 1),
        1.092548 * x * z,
        0.546274 * (x * x - y * y),
    ]
    np.testing.assert_allclose(sh_basis([x, y, z]), expected, rtol=1e-12)


def test_white_furnace():
    radiance = np.array([1.0, 2.0, 0.5])
    faces = np.broadcast_to(np.append(radiance, 1.0), (6, 12, 12, 4)).astype(np.float32)
    c = project_sh9(faces)
    assert c.shape == (9, 3)
    np.testing.assert_allclose(c[0], 2 * math.sqrt(math.pi) * radiance, rtol=1e-5)
    np.testing.assert_allclose(c[1:], 0.0, atol=1e-9)
    normals = np.random.default_rng(0).normal(size=(20, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    np.testing.assert_allclose(sh_irradiance(c, normals), np.broadcast_to(math.pi * radiance, (20, 3)), rtol=1e-5)


def test_clamped_cosine_lobe_has_its_zonal_coefficients():
    """L(d) = max(0, d.a): zonal coefficients z_l = (sqrt(pi)/2, sqrt(pi/3), sqrt(5 pi)/8), and
    c_lm = sqrt(4 pi / (2l + 1)) z_l Y_lm(a). SH9 irradiance along a is pi (1/4 + 1/3 + 5/64)
    = 127 pi / 192 against the exact 2 pi / 3."""
    n = 64
    axis = np.array([1.0, 2.0, -2.0]) / 3.0
    lobe = np.maximum(face_directions(n) @ axis, 0.0)
    faces = np.repeat(lobe[..., None], 3, axis=-1) * np.array([1.0, 0.5, 2.0])
    c = project_sh9(faces)
    zonal = np.array([math.sqrt(math.pi) / 2, math.sqrt(math.pi / 3), math.sqrt(5 * math.pi) / 8])
    band = np.array([0, 1, 1, 1, 2, 2, 2, 2, 2])
    expected = np.sqrt(4 * np.pi / (2 * band + 1)) * zonal[band] * sh_basis(axis)
    np.testing.assert_allclose(c[:, 0], expected, atol=2e-4)
    np.testing.assert_allclose(c[:, 2], 2 * expected, atol=4e-4)
    assert sh_irradiance(c, axis)[0] == pytest.approx(127 * math.pi / 192, rel=1e-3)
    assert sh_irradiance(c, -axis)[0] == pytest.approx(-math.pi / 192, abs=2e-3)  # SH9 ringing behind the lobe
    # brute-force irradiance at a side normal: E(n) = sum L(d) max(0, n.d) d_omega
    side = np.array([2.0, -1.0, 0.0]) / math.sqrt(5)
    exact = np.sum(lobe * np.maximum(face_directions(n) @ side, 0.0) * texel_solid_angles(n))
    assert sh_irradiance(c, side)[0] == pytest.approx(exact, abs=0.03)


def test_large_faces_project_in_blocks_close_to_the_exact_sum():
    n = 256  # 4 x 4 texel blocks
    dirs = face_directions(n)
    lobe = np.maximum(dirs @ (np.array([1.0, 2.0, -2.0]) / 3.0), 0.0) ** 8  # a sharp highlight
    exact = np.einsum("fjik,fji->k", sh_basis(dirs) * texel_solid_angles(n)[None, :, :, None], lobe)
    blocked = project_sh9(np.repeat(lobe[..., None], 3, axis=-1))
    np.testing.assert_allclose(blocked, np.repeat(exact[:, None], 3, axis=1), atol=1e-4)


def test_a_linear_gradient_along_y_fills_y_coefficient_only():
    n = 16
    faces = np.repeat(face_directions(n)[..., 1:2], 3, axis=-1)  # L(d) = d.y
    c = project_sh9(faces)
    np.testing.assert_allclose(c[1], 0.488603 * 4 * math.pi / 3, rtol=1e-4)  # integral of y^2 = 4 pi / 3
    np.testing.assert_allclose(np.delete(c, 1, axis=0), 0.0, atol=1e-9)


def test_shader_packing_evaluates_to_the_same_irradiance():
    rng = np.random.default_rng(5)
    c = rng.normal(size=(9, 3))
    packed = np.array(sh9_shader_uniform(c))
    assert packed.shape == (9, 3) and all(isinstance(v, float) for v in sh9_shader_uniform(c)[4])
    normals = rng.normal(size=(10, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    for nrm in normals:
        x, y, z = nrm
        glsl = (packed[0] + packed[1] * y + packed[2] * z + packed[3] * x + packed[4] * x * y + packed[5] * y * z
                + packed[6] * (3 * z * z - 1) + packed[7] * x * z + packed[8] * (x * x - y * y))
        np.testing.assert_allclose(glsl, sh_irradiance(c, nrm), rtol=1e-12)


def test_bad_shapes_are_refused():
    with pytest.raises(BadOption, match="9 x 3"):
        sh_irradiance(np.zeros((4, 3)), [0, 0, 1])
    with pytest.raises(BadOption, match="RGB faces"):
        project_sh9(np.zeros((6, 2, 2, 1)))


def test_radiance_sh9_box_filters_large_faces_without_changing_low_order_sh():
    """A smooth radiance (linear in the direction) keeps its SH9 through the 32 x 32 box filter."""
    from renderer.cubemap.sh import radiance_sh9

    dirs = face_directions(128)
    radiance = np.concatenate([1.0 + 0.5 * dirs, np.ones(dirs.shape[:-1] + (1,))], axis=-1).astype(np.float32)
    np.testing.assert_allclose(radiance_sh9(radiance), project_sh9(radiance), atol=2e-3)
