"""UsdLux lights -> Light / Sky (current `inputs:` attribute names).

Units: radiance = color · intensity · 2^exposure. With `inputs:normalize` on, a SphereLight's
radiance is divided by its world surface area 4πr² and a RectLight's by its world area w·h, so
that its emitted power no longer depends on its size. A DistantLight's radiance fills its cone of
`inputs:angle` (degrees): its irradiance on a surface facing it is radiance · 2π(1 − cos(angle/2)),
or the radiance itself with normalize on or an angle of 0 (a delta light), as Storm draws it. A
DomeLight's value is a radiance per direction: normalize leaves it unchanged.
"""

from __future__ import annotations

import math

import numpy as np
from pxr import Usd, UsdLux

from .assets import TextureCatalog, asset_attribute_path
from .types import Light, Sky, vec3
from .xform import axis_scales, transform_direction, transform_points

LIGHT_TYPES = {"DistantLight": "distant", "SphereLight": "sphere", "RectLight": "rect", "DomeLight": "dome", "DomeLight_1": "dome"}

# SPEC §2 fallback lighting of a stage with no UsdLux light: a uniform environment of radiance 0.25
FALLBACK_SKY = Sky(path="<fallback environment>", radiance=(0.25, 0.25, 0.25))

# lat-long texture pole +Y -> dome-local +Z, for a DomeLight_1 whose pole axis is Z: rotation of +90° about X
_POLE_Y_TO_Z = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], dtype=np.float64)


def light_type(prim: Usd.Prim) -> str | None:
    """"distant" | "sphere" | "rect" | "dome" for a supported light; None for anything else."""
    return LIGHT_TYPES.get(prim.GetTypeName())


def is_light(prim: Usd.Prim) -> bool:
    return prim.HasAPI(UsdLux.LightAPI)


def camera_light(camera_world: np.ndarray) -> Light:
    """SPEC §2 fallback camera light: a DistantLight along the camera's view direction (its -Z),
    irradiance 1 on a surface facing it, casting no shadow."""
    direction = transform_direction(camera_world, (0.0, 0.0, -1.0))
    return Light(path="<camera light>", type="distant", radiance=(1.0, 1.0, 1.0),
                 direction=vec3(direction), angle=0.0, shadow=False)


def _radiance(light: UsdLux.LightAPI, time) -> np.ndarray:
    color = np.asarray(light.GetColorAttr().Get(time), dtype=np.float64)
    intensity = light.GetIntensityAttr().Get(time)
    exposure = light.GetExposureAttr().Get(time)
    return color * intensity * 2.0**exposure


def cone_solid_angle(angle_deg: float) -> float:
    """Solid angle (sr) of a cone of angular diameter `angle_deg`: 2π(1 − cos(angle/2))."""
    return 2.0 * math.pi * (1.0 - math.cos(math.radians(angle_deg) / 2.0))


def _rotation(world: np.ndarray) -> np.ndarray:
    """The nearest rotation to the 3x3 part (scale and shear removed by polar decomposition)."""
    u, _, vt = np.linalg.svd(world[:3, :3])
    rotation = u @ vt
    if np.linalg.det(rotation) < 0:
        rotation = u @ np.diag([1.0, 1.0, -1.0]) @ vt
    return rotation


def _multiplier(api: UsdLux.LightAPI, name: str, time) -> float:
    """inputs:diffuse / inputs:specular (UsdLux default 1)."""
    attr = api.GetDiffuseAttr() if name == "diffuse" else api.GetSpecularAttr()
    value = attr.Get(time) if attr else None
    return 1.0 if value is None else float(value)


def dome_texture(prim: Usd.Prim, time, textures: TextureCatalog) -> str | None:
    """The readable file of a DomeLight's `inputs:texture:file` (checked by the catalog), or None."""
    attr = prim.GetAttribute("inputs:texture:file")
    file = asset_attribute_path(attr, time) if attr else None
    return textures.check(file, str(prim.GetPath())) if file is not None else None


def read_light(prim: Usd.Prim, world: np.ndarray, time, up_axis: str, textures: TextureCatalog) -> Light | Sky:
    """A supported light (see light_type) with `world` its local -> render-world matrix."""
    kind = light_type(prim)
    assert kind is not None, "read_light is only called for a supported light"
    api = UsdLux.LightAPI(prim)
    radiance = _radiance(api, time)
    normalize = bool(api.GetNormalizeAttr().Get(time))
    path = str(prim.GetPath())
    if kind == "dome":
        rotation = _rotation(world)
        pole_axis = prim.GetAttribute("poleAxis").Get(time) if prim.HasAttribute("poleAxis") else "Y"
        if pole_axis == "Z" or (pole_axis == "scene" and up_axis == "Z"):
            rotation = rotation @ _POLE_Y_TO_Z
        return Sky(
            path=path,
            radiance=vec3(radiance),
            texture_file=dome_texture(prim, time, textures),
            diffuse=_multiplier(api, "diffuse", time),
            world_to_local=rotation.T.astype(np.float32),
        )
    scale = axis_scales(world)
    light = Light(
        path=path,
        type=kind,
        radiance=(0.0, 0.0, 0.0),
        position=vec3(transform_points(world, np.zeros((1, 3)))[0]),
        direction=vec3(transform_direction(world, (0.0, 0.0, -1.0))),
        world=world.astype(np.float32),
        diffuse=_multiplier(api, "diffuse", time),
        specular=_multiplier(api, "specular", time),
    )
    if kind == "sphere":
        light.radius = float(UsdLux.SphereLight(prim).GetRadiusAttr().Get(time) * scale.mean())
        area = 4.0 * math.pi * light.radius**2
    elif kind == "rect":
        rect = UsdLux.RectLight(prim)
        light.width = float(rect.GetWidthAttr().Get(time) * scale[0])
        light.height = float(rect.GetHeightAttr().Get(time) * scale[1])
        area = light.width * light.height
    else:
        light.angle = float(UsdLux.DistantLight(prim).GetAngleAttr().Get(time))
        area = 1.0
        if not normalize and light.angle > 0:
            radiance = radiance * cone_solid_angle(light.angle)  # -> irradiance
    if normalize and area > 0:
        radiance = radiance / area
    light.radiance = vec3(radiance)
    return light
