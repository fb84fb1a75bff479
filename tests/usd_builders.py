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


def sphere_mesh(stage: Usd.Stage, path: str, centre, radius: float, rings: int = 12, segments: int = 24) -> UsdGeom.Mesh:
    """A UV sphere as a Mesh of rings x segments quads (poles as thin quads), outward faces
    counter-clockwise: 2 rings segments triangles."""
    import numpy as np

    theta = np.linspace(0.0, np.pi, rings + 1)[:, None]  # from +y down
    phi = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)[None, :]
    points = np.stack([np.sin(theta) * np.sin(phi), np.cos(theta) * np.ones_like(phi), np.sin(theta) * np.cos(phi)], axis=-1)
    points = (radius * points + np.asarray(centre, np.float64)).reshape(-1, 3)
    ring, seg = np.meshgrid(np.arange(rings), np.arange(segments), indexing="ij")
    after = (seg + 1) % segments
    quads = np.stack([ring * segments + seg, (ring + 1) * segments + seg, (ring + 1) * segments + after, ring * segments + after], axis=-1)
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr([Gf.Vec3f(*p) for p in points.tolist()])
    mesh.CreateFaceVertexCountsAttr([4] * (rings * segments))
    mesh.CreateFaceVertexIndicesAttr(quads.ravel().tolist())
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    return mesh


def wall_scene(path: Path, columns: int = 8, rows: int = 5, end: float = 10.0, sphere_rings: int = 12,
               sphere_segments: int = 24) -> None:
    """Occlusion: a wall (a 16 x 10 x 0.5 cube at z = 0) between camera /Front (z = 20, looking
    down -z) and a grid of columns x rows spheres of radius 0.6, 1.5 apart, at z = -5, all hidden
    from /Front; a red sphere /World/Mover that slides from behind the wall (x = 0 at time 0) into
    view (x = 11.5 at `end`); camera /Back (z = -30, looking down +z) sees the grid."""
    stage = new_stage(path, 0.0, end)
    camera(stage, "/Front", (0.0, 0.0, 20.0))
    camera(stage, "/Back", (0.0, 0.0, -30.0), rotate_xyz=(0.0, 180.0, 0.0))
    distant_light(stage, "/World/Sun", (-40.0, 30.0, 0.0), intensity=3.0)
    dome_light(stage, "/World/Sky", (0.5, 0.5, 0.5))
    wall = UsdGeom.Cube.Define(stage, "/World/Wall")
    wall.CreateSizeAttr(1.0)
    UsdGeom.XformCommonAPI(wall).SetScale(Gf.Vec3f(16.0, 10.0, 0.5))
    bind(wall, preview_material(stage, "/World/Looks/Wall", diffuseColor=(0.6, 0.6, 0.6)))
    grey = preview_material(stage, "/World/Looks/Grid", diffuseColor=(0.2, 0.4, 0.8))
    for row in range(rows):
        for column in range(columns):
            centre = (1.5 * (column - (columns - 1) / 2), 1.5 * (row - (rows - 1) / 2), -5.0)
            bind(sphere_mesh(stage, f"/World/Grid/S{row}_{column}", centre, 0.6, sphere_rings, sphere_segments), grey)
    mover = sphere_mesh(stage, "/World/Mover", (0.0, 0.0, 0.0), 0.6)
    bind(mover, preview_material(stage, "/World/Looks/Mover", diffuseColor=(0.9, 0.05, 0.05)))
    translate = mover.AddTranslateOp()
    translate.Set(Gf.Vec3d(0.0, 0.0, -5.0), 0.0)
    translate.Set(Gf.Vec3d(11.5, 0.0, -5.0), end)
    stage.GetRootLayer().Save()
