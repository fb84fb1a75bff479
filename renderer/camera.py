"""Frame camera matrices from UsdGeom.Camera values (GL clip space, column vectors)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .scene.types import Camera

DEFAULT_FOV_X_DEG = 54.4  # a 35 mm lens on a 36 mm aperture
DEFAULT_SIZE = (1280, 720)


@dataclass
class ViewSetup:
    """What a frame pass needs: view, projection, their product and the eye position."""

    view: np.ndarray
    projection: np.ndarray
    eye: np.ndarray

    @property
    def view_projection(self) -> np.ndarray:
        return (self.projection.astype(np.float64) @ self.view.astype(np.float64)).astype(np.float32)


def frame_size(camera: Camera, width: int | None, height: int | None) -> tuple[int, int]:
    """SPEC §2: the image size as given; with only one side, the other from the camera's aspect
    A_h / A_v; with neither, DEFAULT_SIZE."""
    if width is None and height is None:
        return DEFAULT_SIZE
    aspect = camera.horizontal_aperture / camera.vertical_aperture
    if height is None:
        assert width is not None  # both None returned above
        return width, max(1, round(width / aspect))
    if width is None:
        return max(1, round(height * aspect)), height
    return width, height


def conformed_aperture(camera: Camera, aspect: float, conform: str) -> float:
    """The horizontal aperture an image of `aspect` = W / H shows, by CameraUtil's conform policies:
    `horizontal` keeps A_h, `vertical` keeps A_v (A_h' = A_v * aspect), `fit` shows the whole
    aperture (vertical when the image is wider than A_h / A_v), `crop` fills the image with it
    (vertical when the image is narrower). Equal aspects keep A_h."""
    camera_aspect = camera.horizontal_aperture / camera.vertical_aperture
    if conform == "vertical" or (conform == "fit" and aspect > camera_aspect) or (conform == "crop" and aspect < camera_aspect):
        return camera.vertical_aperture * aspect
    return camera.horizontal_aperture


def camera_view(camera: Camera, width: int, height: int, conform: str = "fit") -> ViewSetup:
    """USD camera model: the conformed horizontal aperture A (conformed_aperture) fits the image
    width, so tan(fov_x / 2) = A / (2 focal) and tan(fov_y / 2) = tan(fov_x / 2) * height / width;
    apertures and offsets share units (tenths of a scene unit for orthographic extents)."""
    world = np.asarray(camera.world, np.float64)
    view = np.linalg.inv(world)
    aspect = width / height
    near, far = float(camera.near), float(camera.far)
    aperture = conformed_aperture(camera, aspect, conform)
    half_w_over_focal = aperture / (2.0 * camera.focal_length)
    # offsets shift the image centre: in NDC, 2 * offset / aperture (the conformed apertures A and A / aspect)
    shift_x = 2.0 * camera.horizontal_offset / aperture
    shift_y = 2.0 * camera.vertical_offset / (aperture / aspect)
    projection = np.zeros((4, 4), np.float64)
    if camera.projection == "orthographic":
        half_width = aperture * 0.1 / 2.0
        half_height = half_width / aspect
        projection[0, 0] = 1.0 / half_width
        projection[1, 1] = 1.0 / half_height
        projection[2, 2] = -2.0 / (far - near)
        projection[2, 3] = -(far + near) / (far - near)
        projection[0, 3] = -shift_x
        projection[1, 3] = -shift_y
        projection[3, 3] = 1.0
    else:
        projection[0, 0] = 1.0 / half_w_over_focal
        projection[1, 1] = aspect / half_w_over_focal
        projection[0, 2] = shift_x
        projection[1, 2] = shift_y
        projection[2, 2] = (far + near) / (near - far)
        projection[2, 3] = 2.0 * far * near / (near - far)
        projection[3, 2] = -1.0
    return ViewSetup(view.astype(np.float32), projection.astype(np.float32), world[:3, 3].astype(np.float32))


def default_camera(bounds_min: np.ndarray, bounds_max: np.ndarray) -> Camera:
    """A camera that frames the scene's bounding sphere from the front-right, above (+X, +Y, +Z)."""
    lo = np.asarray(bounds_min, np.float64)
    hi = np.asarray(bounds_max, np.float64)
    if not np.all(np.isfinite(lo)) or not np.all(hi >= lo):
        lo, hi = np.full(3, -1.0), np.full(3, 1.0)
    centre = 0.5 * (lo + hi)
    radius = max(0.5 * float(np.linalg.norm(hi - lo)), 1e-3)
    half_fov = math.radians(DEFAULT_FOV_X_DEG) / 2.0
    # the sphere fits the vertical field of a 16:9 frame: distance = r / sin(fov_y / 2)
    half_fov_y = math.atan(math.tan(half_fov) * 9.0 / 16.0)
    distance = radius / math.sin(half_fov_y)
    direction = np.array([0.5, 0.45, 1.0])
    direction /= np.linalg.norm(direction)
    eye = centre + direction * distance
    world = look_at_inverse(eye, centre, np.array([0.0, 1.0, 0.0]))
    focal = 36.0 / (2.0 * math.tan(half_fov))
    return Camera(path="<default>", world=world.astype(np.float32), focal_length=focal, horizontal_aperture=36.0,
                  vertical_aperture=20.25, near=max(distance - radius, 1e-3) * 0.05, far=(distance + radius) * 2.0)


def look_at_inverse(eye, target, up) -> np.ndarray:
    """Camera -> world matrix of a camera at `eye` looking at `target` (its -Z axis)."""
    eye = np.asarray(eye, np.float64)
    forward = np.asarray(target, np.float64) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, up)
    if np.linalg.norm(right) < 1e-9:
        right = np.cross(forward, np.array([0.0, 0.0, 1.0]))
    right /= np.linalg.norm(right)
    true_up = np.cross(right, forward)
    world = np.eye(4)
    world[:3, 0], world[:3, 1], world[:3, 2], world[:3, 3] = right, true_up, -forward, eye
    return world


def frustum_planes(view_projection: np.ndarray) -> np.ndarray:
    """(6, 4) float64 planes (a, b, c, d) of a GL view-projection's frustum (left, right, bottom,
    top, near, far), unit normals pointing inside: a world point x is inside all six when
    a x + b y + c z + d >= 0 for each (rows of the clip matrix M: M3 +- M0, M3 +- M1, M3 +- M2)."""
    m = np.asarray(view_projection, np.float64)
    planes = np.array([m[3] + m[0], m[3] - m[0], m[3] + m[1], m[3] - m[1], m[3] + m[2], m[3] - m[2]])
    return planes / np.linalg.norm(planes[:, :3], axis=1, keepdims=True)


def boxes_in_view(view_projection: np.ndarray, bounds_min: np.ndarray, bounds_max: np.ndarray) -> np.ndarray:
    """(K,) bool: which world boxes (K, 3) may reach the view: their bounding spheres are not wholly
    outside one frustum plane (conservative)."""
    lo, hi = np.asarray(bounds_min, np.float64).reshape(-1, 3), np.asarray(bounds_max, np.float64).reshape(-1, 3)
    centres, radii = 0.5 * (lo + hi), 0.5 * np.linalg.norm(hi - lo, axis=1)
    planes = frustum_planes(view_projection)
    return (centres @ planes[:, :3].T + planes[:, 3] >= -radii[:, None]).all(axis=1)


def pixels_per_unit(view: ViewSetup, height: int, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """(K,) the most pixels a world unit spans anywhere on each world sphere (centres (K, 3),
    radii (K,)) in a frame `height` pixels tall; inf where a sphere reaches the eye's plane.
    With f = P11 H / 2 pixels per unit of tangent: orthographic, f everywhere; perspective, at a
    view-space point v a unit spans f / (-v_z) pixels across the view ray and f |v| / v_z^2 along
    it (the image plane is oblique to rays off the axis), so |c| / (-c_z - r)^2 bounds the sphere."""
    f = float(view.projection[1, 1]) * height / 2.0
    c = np.asarray(centres, np.float64).reshape(-1, 3) @ view.view[:3, :3].T.astype(np.float64) + view.view[:3, 3]
    r = np.asarray(radii, np.float64).reshape(-1)
    if view.projection[3, 3] != 0.0:  # orthographic
        return np.full(r.shape, f)
    depth = -c[:, 2] - r  # the sphere's nearest view depth
    with np.errstate(divide="ignore"):
        return np.where(depth > 0.0, f * np.linalg.norm(c, axis=1) / np.maximum(depth, 0.0) ** 2, np.inf)
