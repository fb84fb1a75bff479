"""faces.py against SPEC §4's `faces` table, written out here independently of the module."""

import math

import numpy as np
import pytest

from renderer.cubemap.faces import (
    FACE_NAMES,
    Face,
    capture_projection,
    capture_views,
    direction,
    direction_to_face_texel,
    face_directions,
    face_frustum_planes,
    spheres_visible,
    texel_solid_angles,
)
from renderer.errors import BadOption
from tests.spec_tables import SPEC_FACES, spec_direction, spec_texel


def test_face_enum_is_gl_layer_order_with_spec_names():
    assert [int(f) for f in Face] == [0, 1, 2, 3, 4, 5]
    assert [f.label for f in Face] == ["px", "nx", "py", "ny", "pz", "nz"] == list(FACE_NAMES)
    assert Face.parse("ny") is Face.NY
    with pytest.raises(BadOption, match="face must be one of px, nx, py, ny, pz, nz"):
        Face.parse("qx")


@pytest.mark.parametrize("n", [1, 4, 5])
def test_face_directions_match_spec_table(n):
    dirs = face_directions(n)
    assert dirs.shape == (6, n, n, 3)
    for f, name in enumerate(FACE_NAMES):
        for j in range(n):
            for i in range(n):
                np.testing.assert_allclose(dirs[f, j, i], spec_direction(name, i, j, n), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=-1), 1.0, atol=1e-12)


def test_direction_accepts_arrays_and_fractional_texels():
    # texel (-0.5, -0.5) is the face's corner: sc = tc = -1
    np.testing.assert_allclose(direction(Face.PX, -0.5, -0.5, 8), np.array([1, 1, 1]) / math.sqrt(3))
    d = direction(np.array([0, 2]), np.array([1, 3]), np.array([2, 0]), 4)
    np.testing.assert_allclose(d[0], spec_direction("px", 1, 2, 4))
    np.testing.assert_allclose(d[1], spec_direction("py", 3, 0, 4))


def test_direction_to_face_texel_inverts_directions():
    n = 7
    face, s, t = direction_to_face_texel(face_directions(n))
    assert np.all(face == np.arange(6)[:, None, None])
    np.testing.assert_allclose(s, np.broadcast_to((np.arange(n) + 0.5) / n, (6, n, n)), atol=1e-12)
    np.testing.assert_allclose(t, np.broadcast_to(((np.arange(n) + 0.5) / n)[:, None], (6, n, n)), atol=1e-12)

    rng = np.random.default_rng(1)
    dirs = rng.normal(size=(500, 3)) * rng.uniform(0.1, 10, size=(500, 1))  # any length
    face, s, t = direction_to_face_texel(dirs)
    for d, f, si, ti in zip(dirs, face, s, t):
        name, column, row = spec_texel(d, 64)
        assert FACE_NAMES[f] == name
        assert (min(int(si * 64), 63), min(int(ti * 64), 63)) == (column, row)
        back = np.array(SPEC_FACES[name](2 * si - 1, 2 * ti - 1))
        np.testing.assert_allclose(back / np.linalg.norm(back), d / np.linalg.norm(d), atol=1e-12)
    with pytest.raises(BadOption, match="zero-length"):
        direction_to_face_texel([0.0, 0.0, 0.0])


def look_at(eye, target, up):
    """gluLookAt, written out: rows s, u, -f with f = normalise(target - eye), s = f x up."""
    f = np.asarray(target, float) - eye
    f /= np.linalg.norm(f)
    s = np.cross(f, up)
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def test_capture_views_are_look_at_with_the_spec_up_vectors():
    eye = np.array([0.5, -2.0, 3.0])
    axes = {"px": (1, 0, 0), "nx": (-1, 0, 0), "py": (0, 1, 0), "ny": (0, -1, 0), "pz": (0, 0, 1), "nz": (0, 0, -1)}
    ups = {"px": (0, -1, 0), "nx": (0, -1, 0), "py": (0, 0, 1), "ny": (0, 0, -1), "pz": (0, -1, 0), "nz": (0, -1, 0)}
    views = capture_views(eye)
    assert views.shape == (6, 4, 4) and views.dtype == np.float32
    for f, name in enumerate(FACE_NAMES):
        np.testing.assert_allclose(views[f], look_at(eye, eye + axes[name], ups[name]), atol=1e-6)
        assert np.linalg.det(views[f, :3, :3]) == pytest.approx(1.0)  # proper rotation: winding kept


def window_position(view, projection, point, n):
    """GL: clip = P V p, NDC = clip.xyz / w, window = (NDC.xy + 1)/2 * n; depth in [0, 1]."""
    clip = projection.astype(float) @ view.astype(float) @ np.append(point, 1.0)
    ndc = clip[:3] / clip[3]
    return (ndc[0] + 1) / 2 * n, (ndc[1] + 1) / 2 * n, (ndc[2] + 1) / 2


def test_projecting_each_texel_direction_lands_on_that_texel():
    n, eye = 8, np.array([1.0, 2.0, -3.0])
    views, projection = capture_views(eye), capture_projection(0.05, 1000.0)
    for f, name in enumerate(FACE_NAMES):
        for j in range(n):
            for i in range(n):
                point = eye + 7.0 * spec_direction(name, i, j, n)
                wx, wy, depth = window_position(views[f], projection, point, n)
                # window y = 0 is row 0 of the texture, so the pixel centre (i + 1/2, j + 1/2)
                assert (wx, wy) == (pytest.approx(i + 0.5, abs=1e-4), pytest.approx(j + 0.5, abs=1e-4))
                assert 0.0 < depth < 1.0


def test_front_faces_stay_counter_clockwise_in_every_face():
    """A triangle facing the probe, counter-clockwise seen from the probe (its front face),
    must be counter-clockwise in window coordinates so GL's default culling keeps it."""
    eye = np.zeros(3)
    views, projection = capture_views(eye), capture_projection(0.1, 100.0)
    for f, name in enumerate(FACE_NAMES):
        centre = 5.0 * spec_direction(name, 3.2, 4.1, 8)
        normal = -centre / np.linalg.norm(centre)  # towards the probe
        a = np.cross(normal, [0.3, 0.5, 0.7])
        a /= np.linalg.norm(a)
        b = np.cross(normal, a)  # (a, b, normal) right-handed: a -> b is counter-clockwise about normal
        corners = [centre + 0.5 * a, centre + 0.5 * b, centre - 0.5 * a - 0.2 * b]
        w = [window_position(views[f], projection, c, 8)[:2] for c in corners]
        signed_area = (w[1][0] - w[0][0]) * (w[2][1] - w[0][1]) - (w[2][0] - w[0][0]) * (w[1][1] - w[0][1])
        assert signed_area > 0, name


def test_capture_projection_is_gl_perspective_90_degrees():
    p = capture_projection(0.5, 50.0).astype(float)
    for z, depth in ((-0.5, -1.0), (-50.0, 1.0)):
        clip = p @ np.array([z, z, z, 1.0])  # a point on the frustum's corner ray
        np.testing.assert_allclose(clip[:3] / clip[3], [-1.0, -1.0, depth], atol=1e-6)
    with pytest.raises(BadOption, match="0 < near < far"):
        capture_projection(1.0, 0.5)


def test_frustum_planes_agree_with_the_face_lookup():
    eye = np.array([2.0, -1.0, 0.5])
    near, far = 0.2, 30.0
    planes = face_frustum_planes(eye, near, far)
    assert planes.shape == (6, 6, 4)
    np.testing.assert_allclose(np.linalg.norm(planes[..., :3], axis=-1), 1.0)
    rng = np.random.default_rng(7)
    offsets = rng.normal(size=(2000, 3)) * 12.0
    points = eye + offsets
    inside = np.all(planes[:, :, :3] @ points.T + planes[:, :, 3:4] >= 0, axis=1)  # (6, K)
    face, _, _ = direction_to_face_texel(offsets)
    distance_along_axis = np.max(np.abs(offsets), axis=1)
    in_range = (distance_along_axis > near) & (distance_along_axis < far)
    for k in np.flatnonzero(in_range):
        assert inside[face[k], k]
        assert inside[:, k].sum() == 1  # random points never lie exactly on a face edge
    assert not inside[:, ~in_range].any()


def test_spheres_visible_culls_whole_faces():
    planes = face_frustum_planes([0.0, 0.0, 0.0], 0.1, 100.0)
    visible = spheres_visible(planes, [[10.0, 0.0, 0.0], [10.0, 0.0, 10.0], [0.0, 0.0, 0.0], [0.0, 300.0, 0.0]], [1.0, 1.0, 0.5, 5.0])
    assert visible[:, 0].tolist() == [True, False, False, False, False, False]  # only px
    assert visible[:, 1].tolist() == [True, False, False, False, True, False]  # on the px/pz edge
    assert visible[:, 2].all()  # around the probe
    assert not visible[:, 3].any()  # beyond far


def test_texel_solid_angles_are_exact():
    n = 6
    omega = texel_solid_angles(n)
    assert 6 * omega.sum() == pytest.approx(4 * math.pi, rel=1e-12)
    # numeric check of one texel: d_omega = dx dy / (x^2 + y^2 + 1)^(3/2) on the plane z = 1
    i, j, k = 1, 4, 400
    x = -1 + (i + (np.arange(k) + 0.5) / k) * 2 / n
    y = -1 + (j + (np.arange(k) + 0.5) / k) * 2 / n
    xx, yy = np.meshgrid(x, y)
    numeric = np.sum((2 / n / k) ** 2 / (xx**2 + yy**2 + 1) ** 1.5)
    assert omega[j, i] == pytest.approx(numeric, rel=1e-5)
    np.testing.assert_allclose(omega, omega.T)
    assert omega[0, 0] < omega[2, 2]  # corners subtend less
