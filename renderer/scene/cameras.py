"""UsdGeom.Camera -> Camera."""

from __future__ import annotations

import numpy as np
from pxr import UsdGeom

from .types import Camera


def read_camera(camera: UsdGeom.Camera, world: np.ndarray, time) -> Camera:
    """`world` is the camera's local -> render-world matrix (it looks down its -Z, up +Y)."""
    near, far = camera.GetClippingRangeAttr().Get(time)
    return Camera(
        path=str(camera.GetPath()),
        world=world.astype(np.float32),
        projection=str(camera.GetProjectionAttr().Get(time)),
        focal_length=float(camera.GetFocalLengthAttr().Get(time)),
        horizontal_aperture=float(camera.GetHorizontalApertureAttr().Get(time)),
        vertical_aperture=float(camera.GetVerticalApertureAttr().Get(time)),
        horizontal_offset=float(camera.GetHorizontalApertureOffsetAttr().Get(time)),
        vertical_offset=float(camera.GetVerticalApertureOffsetAttr().Get(time)),
        near=float(near),
        far=float(far),
    )
