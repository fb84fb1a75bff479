"""UsdGeom.Camera -> Camera."""

from __future__ import annotations

import math

import numpy as np
from pxr import UsdGeom

from .types import Camera, Warnings

USD_FALLBACKS = Camera(path="", world=np.eye(4, dtype=np.float32))  # the dataclass defaults are USD's fallbacks


def read_camera(camera: UsdGeom.Camera, world: np.ndarray, time, warnings: Warnings) -> Camera:
    """`world` is the camera's local -> render-world matrix (it looks down its -Z, up +Y). A focal
    length or aperture that is not a positive number, an offset that is not finite, or a clipping
    range that is not 0 < near < far gets USD's fallback value and a warning."""
    where = str(camera.GetPath())

    def positive(name: str, value) -> float:
        if value is not None and math.isfinite(value) and value > 0:
            return float(value)
        fallback = getattr(USD_FALLBACKS, name)
        warnings.add(where, "camera", f"{name} {value} is not a positive number; {fallback:g} used")
        return fallback

    def finite(name: str, value) -> float:
        if value is not None and math.isfinite(value):
            return float(value)
        warnings.add(where, "camera", f"{name} {value} is not finite; 0 used")
        return 0.0

    near, far = camera.GetClippingRangeAttr().Get(time)
    if not (math.isfinite(near) and math.isfinite(far) and 0 < near < far):
        warnings.add(where, "camera", f"clippingRange ({near:g}, {far:g}) is not 0 < near < far; "
                                      f"({USD_FALLBACKS.near:g}, {USD_FALLBACKS.far:g}) used")
        near, far = USD_FALLBACKS.near, USD_FALLBACKS.far
    return Camera(
        path=where,
        world=world.astype(np.float32),
        projection=str(camera.GetProjectionAttr().Get(time)),
        focal_length=positive("focal_length", camera.GetFocalLengthAttr().Get(time)),
        horizontal_aperture=positive("horizontal_aperture", camera.GetHorizontalApertureAttr().Get(time)),
        vertical_aperture=positive("vertical_aperture", camera.GetVerticalApertureAttr().Get(time)),
        horizontal_offset=finite("horizontal_offset", camera.GetHorizontalApertureOffsetAttr().Get(time)),
        vertical_offset=finite("vertical_offset", camera.GetVerticalApertureOffsetAttr().Get(time)),
        near=float(near),
        far=float(far),
    )
