"""Tiny USD scenes for renderer tests, authored with pxr into a temporary folder."""

from __future__ import annotations

from pathlib import Path

from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade


def new_stage(path: Path, start: float = 0.0, end: float = 0.0) -> Usd.Stage:
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    stage.SetStartTimeCode(start)
    stage.SetEndTimeCode(end)
    UsdGeom.Xform.Define(stage, "/World")
    return stage


def preview_material(stage: Usd.Stage, path: str, **inputs) -> UsdShade.Material:
    """A UsdPreviewSurface material; inputs by UsdPreviewSurface name (diffuseColor=(r, g, b),
    roughness=0.5, useSpecularWorkflow=True: a bool is an int input)."""
    material = UsdShade.Material.Define(stage, path)
    shader = UsdShade.Shader.Define(stage, f"{path}/Surface")
    shader.CreateIdAttr("UsdPreviewSurface")
    for name, value in inputs.items():
        if isinstance(value, bool):
            shader.CreateInput(name, Sdf.ValueTypeNames.Int).Set(int(value))
            continue
        kind = Sdf.ValueTypeNames.Color3f if isinstance(value, tuple) else Sdf.ValueTypeNames.Float
        shader.CreateInput(name, kind).Set(Gf.Vec3f(*value) if isinstance(value, tuple) else float(value))
    material.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
    return material


def bind(prim, material: UsdShade.Material) -> None:
    UsdShade.MaterialBindingAPI.Apply(prim.GetPrim() if hasattr(prim, "GetPrim") else prim).Bind(material)


def quad(stage: Usd.Stage, path: str, centre, half_size: float, normal_axis: str = "z") -> UsdGeom.Mesh:
    """A square facing +normal_axis (counter-clockwise seen from that side)."""
    cx, cy, cz = centre
    h = half_size
    if normal_axis == "z":
        points = [(cx - h, cy - h, cz), (cx + h, cy - h, cz), (cx + h, cy + h, cz), (cx - h, cy + h, cz)]
    elif normal_axis == "y":
        points = [(cx - h, cy, cz + h), (cx + h, cy, cz + h), (cx + h, cy, cz - h), (cx - h, cy, cz - h)]
    else:
        raise ValueError(normal_axis)
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr(points)
    mesh.CreateFaceVertexCountsAttr([4])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    return mesh


def camera(stage: Usd.Stage, path: str, position, rotate_xyz=(0.0, 0.0, 0.0), focal: float = 35.0,
           aperture: float = 36.0, clip=(0.1, 1000.0)) -> UsdGeom.Camera:
    cam = UsdGeom.Camera.Define(stage, path)
    cam.CreateFocalLengthAttr(focal)
    cam.CreateHorizontalApertureAttr(aperture)
    cam.CreateVerticalApertureAttr(aperture * 9.0 / 16.0)
    cam.CreateClippingRangeAttr(Gf.Vec2f(*clip))
    xform = UsdGeom.XformCommonAPI(cam)
    xform.SetTranslate(Gf.Vec3d(*position))
    xform.SetRotate(Gf.Vec3f(*rotate_xyz))
    return cam


def distant_light(stage: Usd.Stage, path: str, rotate_xyz, intensity: float = 1.0) -> UsdLux.DistantLight:
    """Normalized: its irradiance is `intensity`, whatever its angle."""
    light = UsdLux.DistantLight.Define(stage, path)
    light.CreateIntensityAttr(intensity)
    light.CreateNormalizeAttr(True)
    UsdGeom.XformCommonAPI(light).SetRotate(Gf.Vec3f(*rotate_xyz))
    return light


def dome_light(stage: Usd.Stage, path: str, color, intensity: float = 1.0) -> UsdLux.DomeLight:
    light = UsdLux.DomeLight.Define(stage, path)
    light.CreateColorAttr(Gf.Vec3f(*color))
    light.CreateIntensityAttr(intensity)
    return light
