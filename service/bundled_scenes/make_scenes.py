"""Generate the bundled scenes: `python service/bundled_scenes/make_scenes.py [--out DIR]` (default: this folder).

Every scene is Y-up, metersPerUnit 1, 24 time codes per second. Output is deterministic: running the
script again writes the same bytes (no random numbers, no timestamps). Asset paths are relative
(`./assets/...`) so a scene only reaches files inside its own folder.

Geometry conventions: polygons are counter-clockwise seen from the side their normal points to
(USD's rightHanded orientation); meshes carry per-vertex normals and `subdivisionScheme = none`.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import OpenImageIO as oiio
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade, Vt

FPS = 24.0
ASSETS = "assets"

# ---------------------------------------------------------------------------------------------
# Geometry


@dataclass
class MeshData:
    points: np.ndarray  # (V, 3) float64
    face_counts: np.ndarray  # (F,) int
    face_indices: np.ndarray  # (sum(face_counts),) int
    normals: np.ndarray | None = None  # (V, 3) per vertex, unit length
    st: np.ndarray | None = None  # (V, 2) per vertex

    def with_normals(self) -> MeshData:
        """Area-weighted vertex normals: sum of the fan triangles' cross products at each vertex."""
        starts = np.cumsum(self.face_counts) - self.face_counts
        per_face = self.face_counts - 2
        face_of_tri = np.repeat(np.arange(len(self.face_counts)), per_face)
        corner = np.arange(len(face_of_tri)) - np.repeat(np.cumsum(per_face) - per_face, per_face)
        first = starts[face_of_tri]
        tris = self.face_indices[np.stack([first, first + corner + 1, first + corner + 2], axis=1)]
        p0, p1, p2 = (self.points[tris[:, k]] for k in range(3))
        face_normals = np.cross(p1 - p0, p2 - p0)
        summed = np.zeros_like(self.points)
        for k in range(3):
            np.add.at(summed, tris[:, k], face_normals)
        normals = summed / np.linalg.norm(summed, axis=1, keepdims=True)
        return MeshData(self.points, self.face_counts, self.face_indices, normals, self.st)


def resample_polyline(control: list[tuple[float, float]], count: int) -> np.ndarray:
    """`count` points evenly spaced by arc length along the polyline through `control`."""
    control_points = np.asarray(control, np.float64)
    lengths = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(control_points, axis=0), axis=1))])
    samples = np.linspace(0.0, lengths[-1], count)
    return np.stack([np.interp(samples, lengths, control_points[:, k]) for k in range(2)], axis=1)


def sphere_profile(rings: int) -> np.ndarray:
    """(radius, height) of a unit sphere from the south to the north pole: rings + 2 rows."""
    latitude = np.linspace(-0.5 * math.pi, 0.5 * math.pi, rings + 2)
    profile = np.stack([np.cos(latitude), np.sin(latitude)], axis=1)
    profile[[0, -1], 0] = 0.0  # exact poles
    return profile


def surface_of_revolution(profile: np.ndarray, segments: int, radial_scale=None, closed: bool = False) -> MeshData:
    """Revolve a (radius, height) profile about +Y.

    Vertex (ring k, segment j) sits at (r·sin φ, y, r·cos φ), φ = 2π·j/segments, r = profile radius ×
    radial_scale(φ, y). The profile runs counter-clockwise in the (radius, height) half plane (up the
    outside), so normals point outward. A first or last row with radius 0 becomes a pole closed by a
    triangle fan; `closed` joins the last ring to the first (a torus).
    """
    bottom_pole = profile[0, 0] == 0.0
    top_pole = profile[-1, 0] == 0.0
    rings = profile[int(bottom_pole) : len(profile) - int(top_pole)]
    phi = 2.0 * math.pi * np.arange(segments) / segments
    scale = np.ones((1, segments)) if radial_scale is None else radial_scale(phi[None, :], rings[:, 1:])
    radius = rings[:, :1] * scale
    height = np.broadcast_to(rings[:, 1:], radius.shape)
    points = [np.stack([radius * np.sin(phi), height, radius * np.cos(phi)], axis=-1).reshape(-1, 3)]

    ring_count = len(rings)
    j = np.arange(segments)
    j_next = (j + 1) % segments
    faces = []
    for k in range(ring_count if closed else ring_count - 1):
        k_next = (k + 1) % ring_count
        faces.append(np.stack([k * segments + j, k * segments + j_next,
                               k_next * segments + j_next, k_next * segments + j], axis=1))
    quads = np.concatenate(faces)
    counts = [np.full(len(quads), 4)]
    indices = [quads.ravel()]
    vertex_count = ring_count * segments
    if bottom_pole:  # fan seen from below: pole, next, this
        points.append(np.array([[0.0, profile[0, 1], 0.0]]))
        indices.append(np.stack([np.full(segments, vertex_count), j_next, j], axis=1).ravel())
        counts.append(np.full(segments, 3))
        vertex_count += 1
    if top_pole:  # fan seen from above: pole, this, next
        last = (ring_count - 1) * segments
        points.append(np.array([[0.0, profile[-1, 1], 0.0]]))
        indices.append(np.stack([np.full(segments, vertex_count), last + j, last + j_next], axis=1).ravel())
        counts.append(np.full(segments, 3))
    return MeshData(np.concatenate(points), np.concatenate(counts), np.concatenate(indices)).with_normals()


def planar_grid(center, normal, up, half_width: float, half_height: float, columns: int = 1, rows: int = 1,
                st_per_unit: float | None = None) -> MeshData:
    """A flat grid of quads facing unit `normal`. Seen from the front, right = up × normal points right;
    faces run row by row from the bottom-left. st (optional) = position along (right, up) × st_per_unit,
    from the bottom-left corner."""
    normal = np.asarray(normal, np.float64)
    right = np.cross(up, normal)
    right /= np.linalg.norm(right)
    up = np.cross(normal, right)  # `up` made perpendicular to the normal
    u = np.linspace(-half_width, half_width, columns + 1)
    v = np.linspace(-half_height, half_height, rows + 1)
    uu, vv = np.meshgrid(u, v)  # (rows + 1, columns + 1)
    points = np.asarray(center, np.float64) + uu[..., None] * right + vv[..., None] * up
    c = np.arange(columns)
    r = np.arange(rows)[:, None]
    first = r * (columns + 1) + c
    quads = np.stack([first, first + 1, first + columns + 2, first + columns + 1], axis=-1).reshape(-1, 4)
    st = None
    if st_per_unit is not None:
        st = np.stack([uu + half_width, vv + half_height], axis=-1).reshape(-1, 2) * st_per_unit
    normals = np.broadcast_to(normal, (len(u) * len(v), 3)).copy()
    return MeshData(points.reshape(-1, 3), np.full(len(quads), 4), quads.ravel(), normals, st)


def statue() -> MeshData:
    """A lathed figure on a pedestal, 2.62 high, with a fluted, twisted body: 96 segments × 46 bands
    of quads between 47 rings, plus two pole fans = 9024 triangles."""
    body = [(0.9, 0.0), (0.9, 0.35), (0.75, 0.42), (0.6, 0.5), (0.45, 0.62), (0.32, 1.0), (0.38, 1.4),
            (0.3, 1.8), (0.2, 2.0), (0.3, 2.15), (0.32, 2.35), (0.22, 2.52)]
    profile = np.concatenate([[[0.0, 0.0]], resample_polyline(body, 47), [[0.0, 2.62]]])

    def flutes(phi, y):
        # 8 flutes twisting 1.5 rad per unit of height, faded in over y 0.6..0.8 and out over 1.8..1.95
        fade = np.clip((y - 0.6) / 0.2, 0.0, 1.0) * np.clip((1.95 - y) / 0.15, 0.0, 1.0)
        return 1.0 + 0.12 * fade * np.cos(8.0 * (phi + 1.5 * y))

    return surface_of_revolution(profile, 96, flutes)


# ---------------------------------------------------------------------------------------------
# USD authoring helpers


def vec3(values) -> Gf.Vec3d:
    return Gf.Vec3d(*(rounded(v) for v in values))


def rounded(value: float) -> float:
    """Rounded to 1e-9 (and −0 made 0) so the written text does not depend on libm's last bit."""
    return round(float(value), 9) + 0.0


def new_stage(path: Path, start: float, end: float, doc: str) -> Usd.Stage:
    path.unlink(missing_ok=True)
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetTimeCodesPerSecond(FPS)
    stage.SetFramesPerSecond(FPS)
    stage.SetStartTimeCode(start)
    stage.SetEndTimeCode(end)
    stage.GetRootLayer().documentation = doc
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    UsdGeom.Scope.Define(stage, "/World/Looks")
    return stage


def define_mesh(stage: Usd.Stage, path: str, mesh: MeshData, display_color=None, face_colors=None,
                time=Usd.TimeCode.Default()) -> UsdGeom.Mesh:
    """A polygon mesh with vertex normals; colour as one displayColor or one per face. The shape
    (points, extent, normals) is authored at `time`: the default value, or a first time sample."""
    usd_mesh = UsdGeom.Mesh.Define(stage, path)
    usd_mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(mesh.face_counts.astype(np.int32)))
    usd_mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(mesh.face_indices.astype(np.int32)))
    usd_mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    usd_mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    set_mesh_shape(usd_mesh, mesh, time)
    if mesh.st is not None:
        st = UsdGeom.PrimvarsAPI(usd_mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                                          UsdGeom.Tokens.vertex)
        st.Set(Vt.Vec2fArray.FromNumpy(mesh.st.astype(np.float32)))
    if display_color is not None:
        usd_mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set([Gf.Vec3f(*display_color)])
    if face_colors is not None:
        usd_mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.uniform).Set(
            Vt.Vec3fArray.FromNumpy(np.asarray(face_colors, np.float32)))
    return usd_mesh


def set_mesh_shape(usd_mesh: UsdGeom.Mesh, mesh: MeshData, time=Usd.TimeCode.Default()) -> None:
    assert mesh.normals is not None, "meshes are authored with their vertex normals (MeshData.with_normals)"
    points = Vt.Vec3fArray.FromNumpy(mesh.points.astype(np.float32))
    usd_mesh.GetPointsAttr().Set(points, time)
    usd_mesh.GetExtentAttr().Set(UsdGeom.Mesh.ComputeExtent(points), time)
    usd_mesh.GetNormalsAttr().Set(Vt.Vec3fArray.FromNumpy(mesh.normals.astype(np.float32)), time)


def define_sphere(stage: Usd.Stage, path: str, center, radius: float) -> UsdGeom.Sphere:
    sphere = UsdGeom.Sphere.Define(stage, path)
    sphere.CreateRadiusAttr(radius)
    sphere.CreateExtentAttr([Gf.Vec3f(-radius), Gf.Vec3f(radius)])
    sphere.AddTranslateOp().Set(vec3(center))
    return sphere


def define_material(stage: Usd.Stage, path: str, diffuse=(0.18, 0.18, 0.18), metallic: float = 0.0,
                    roughness: float = 0.5, emissive=None, diffuse_texture: str | None = None) -> UsdShade.Material:
    """A UsdPreviewSurface; `diffuse_texture` (an 8-bit sRGB file) feeds diffuseColor through primvar st."""
    material = UsdShade.Material.Define(stage, path)
    surface = UsdShade.Shader.Define(stage, f"{path}/PreviewSurface")
    surface.CreateIdAttr("UsdPreviewSurface")
    surface.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(metallic)
    surface.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(roughness)
    diffuse_input = surface.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f)
    if diffuse_texture is None:
        diffuse_input.Set(Gf.Vec3f(*diffuse))
    else:
        reader = UsdShade.Shader.Define(stage, f"{path}/StReader")
        reader.CreateIdAttr("UsdPrimvarReader_float2")
        reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
        texture = UsdShade.Shader.Define(stage, f"{path}/DiffuseTexture")
        texture.CreateIdAttr("UsdUVTexture")
        texture.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath(diffuse_texture))
        texture.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("sRGB")
        texture.CreateInput("wrapS", Sdf.ValueTypeNames.Token).Set("repeat")
        texture.CreateInput("wrapT", Sdf.ValueTypeNames.Token).Set("repeat")
        texture.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(
            reader.CreateOutput("result", Sdf.ValueTypeNames.Float2))
        diffuse_input.ConnectToSource(texture.CreateOutput("rgb", Sdf.ValueTypeNames.Float3))
    if emissive is not None:
        surface.CreateInput("emissiveColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*emissive))
    material.CreateSurfaceOutput().ConnectToSource(surface.ConnectableAPI(), "surface")
    return material


def bind(prim_schema, material: UsdShade.Material) -> None:
    UsdShade.MaterialBindingAPI.Apply(prim_schema.GetPrim()).Bind(material)


def define_camera(stage: Usd.Stage, path: str, eye, target, focal_length: float,
                  clipping=(0.05, 200.0)) -> UsdGeom.Camera:
    """A 16:9 perspective camera at `eye` looking at `target` (up +Y); horizontal aperture 36."""
    camera = UsdGeom.Camera.Define(stage, path)
    camera.CreateFocalLengthAttr(focal_length)
    camera.CreateHorizontalApertureAttr(36.0)
    camera.CreateVerticalApertureAttr(20.25)
    camera.CreateClippingRangeAttr(Gf.Vec2f(*clipping))
    world_to_camera = Gf.Matrix4d().SetLookAt(Gf.Vec3d(*eye), Gf.Vec3d(*target), Gf.Vec3d(0, 1, 0))
    camera_to_world = world_to_camera.GetInverse()
    camera.AddTransformOp().Set(Gf.Matrix4d(*(rounded(v) for row in camera_to_world for v in row)))
    return camera


INFLUENCE_MARGIN = 0.6  # influence box = proxy box grown by more than the 0.5 default blend distance


def define_probe(stage: Usd.Stage, path: str, position, resolution: int = 256, box=None,
                 owner: str | None = None) -> Usd.Prim:
    """A reflection probe (SPEC §2): an Xform whose origin is the capture position; `box` = (min, max)
    proxy box in its local space. The influence box is the proxy box grown by INFLUENCE_MARGIN, so
    that surfaces on the proxy box (walls) still get the probe's full weight, not the fade."""
    probe = UsdGeom.Xform.Define(stage, path)
    probe.AddTranslateOp().Set(vec3(position))
    prim = probe.GetPrim()
    uniform = Sdf.VariabilityUniform
    prim.CreateAttribute("probe:resolution", Sdf.ValueTypeNames.Int, False, uniform).Set(resolution)
    if box is not None:
        prim.CreateAttribute("probe:boxMin", Sdf.ValueTypeNames.Float3, False, uniform).Set(Gf.Vec3f(*box[0]))
        prim.CreateAttribute("probe:boxMax", Sdf.ValueTypeNames.Float3, False, uniform).Set(Gf.Vec3f(*box[1]))
        grown = [[c - INFLUENCE_MARGIN for c in box[0]], [c + INFLUENCE_MARGIN for c in box[1]]]
        prim.CreateAttribute("probe:influenceMin", Sdf.ValueTypeNames.Float3, False, uniform).Set(Gf.Vec3f(*grown[0]))
        prim.CreateAttribute("probe:influenceMax", Sdf.ValueTypeNames.Float3, False, uniform).Set(Gf.Vec3f(*grown[1]))
    if owner is not None:
        prim.CreateRelationship("probe:owner", False).SetTargets([Sdf.Path(owner)])
    return prim


def aim_rotation_xyz(direction) -> Gf.Vec3d:
    """rotateXYZ angles (degrees) turning the prim's +Z onto `direction`: first X by −elevation,
    then Y by the azimuth atan2(x, z)."""
    x, y, z = np.asarray(direction, np.float64) / np.linalg.norm(direction)
    return vec3((-math.degrees(math.asin(y)), math.degrees(math.atan2(x, z)), 0.0))


def latlong_directions(width: int, height: int) -> np.ndarray:
    """(H, W, 3) directions of an OpenEXR lat-long map (SPEC §4): (sin λ cos φ, sin φ, cos λ cos φ),
    λ = −2π(x/(W−1) − ½), φ = −π(y/(H−1) − ½); +Y on the top row, +Z at the centre column."""
    longitude = -2.0 * math.pi * (np.arange(width) / (width - 1) - 0.5)
    latitude = -math.pi * (np.arange(height) / (height - 1) - 0.5)
    lam, phi = np.meshgrid(longitude, latitude)
    return np.stack([np.sin(lam) * np.cos(phi), np.sin(phi), np.cos(lam) * np.cos(phi)], axis=-1)


def write_image(path: Path, pixels: np.ndarray, pixel_type: str, **attributes) -> None:
    height, width, channels = pixels.shape
    spec = oiio.ImageSpec(width, height, channels, pixel_type)
    spec.attribute("DateTime", "")  # no timestamp: the output must be reproducible
    for name, value in attributes.items():
        spec.attribute(name, value)
    output = oiio.ImageOutput.create(str(path))
    if output is None or not output.open(str(path), spec) or not output.write_image(pixels) or not output.close():
        raise RuntimeError(f"cannot write {path}: {oiio.geterror()}")


# ---------------------------------------------------------------------------------------------
# 1. reflections_showcase

ORBIT_DEGREES_PER_FRAME = 7.5  # one turn per 48 frames (2 s)
SPHERE_RADIUS = 0.6
STATIC_RING_RADIUS = 2.6
ORBIT_RADIUS = 4.2
SUN_ELEVATION_DEG = 40.0
SUN_AZIMUTH_DEG = 70.0  # λ of the lat-long map: +Z is 0, +X is 90
SUN_DISC_RADIUS_DEG = 2.5
SKY_SIZE = (256, 128)


def sun_direction() -> np.ndarray:
    """Unit vector towards the sun: (sin λ cos e, sin e, cos λ cos e)."""
    lam, elev = math.radians(SUN_AZIMUTH_DEG), math.radians(SUN_ELEVATION_DEG)
    return np.array([math.sin(lam) * math.cos(elev), math.sin(elev), math.cos(lam) * math.cos(elev)])


def write_sky(path: Path) -> None:
    """Linear radiance: zenith blue → bright horizon (blend weight √y), darker ground below, a sun
    disc of radius 2.5° (radiance 30, fading out over 1° past its edge)."""
    directions = latlong_directions(*SKY_SIZE)
    up = directions[..., 1:2]
    zenith = np.array([0.15, 0.35, 0.9])
    horizon = np.array([1.1, 1.05, 0.95])
    ground = np.array([0.2, 0.17, 0.13])
    sky = horizon + (zenith - horizon) * np.sqrt(np.clip(up, 0.0, 1.0))
    below = np.clip(-up / 0.05, 0.0, 1.0)  # ground fades in over the first 0.05 of −y
    radiance = sky * (1.0 - below) + ground * below
    angle = np.degrees(np.arccos(np.clip(directions @ sun_direction(), -1.0, 1.0)))
    sun = np.clip(SUN_DISC_RADIUS_DEG + 1.0 - angle, 0.0, 1.0)[..., None]
    radiance = radiance + sun * 30.0 * np.array([1.0, 0.95, 0.85])
    write_image(path, radiance.astype(np.float32), "float", compression="zip",
                textureformat="LatLong Environment")


def write_checker(path: Path) -> None:
    """64×64 sRGB 8-bit: 4×4 cells of 16 px, values 200 and 80."""
    cells = (np.arange(64)[:, None] // 16 + np.arange(64)[None, :] // 16) % 2
    gray = np.where(cells == 0, 200, 80).astype(np.uint8)
    write_image(path, np.repeat(gray[..., None], 3, axis=2), "uint8")


def orbit_doc(base_angle_deg: float) -> str:
    return (f"Orbit about the world Y axis: rotateY(t) = {ORBIT_DEGREES_PER_FRAME}·t degrees (samples at 0 and 48). "
            f"Child sphere centre at time t: (R·sin θ, h, R·cos θ), θ = {base_angle_deg}° + "
            f"{ORBIT_DEGREES_PER_FRAME}°·t, R = {ORBIT_RADIUS}, h = {SPHERE_RADIUS}.")


def build_reflections_showcase(out: Path) -> None:
    stage = new_stage(out / "reflections_showcase.usda", 0, 47,
                      "Five spheres of different reflectivity around a statue on a checker floor, under an HDR "
                      "sky with a sun. The 1st, 3rd and 5th sphere orbit the Y axis; see each orbit's doc.")
    floor_material = define_material(stage, "/World/Looks/Checker", roughness=0.8,
                                     diffuse_texture=f"./{ASSETS}/checker.png")
    # 30 × 30 floor at y = 0; st = metres / 2, so a 4×4-cell texture tile covers 2 m (0.5 m cells)
    floor = define_mesh(stage, "/World/Floor", planar_grid((0, 0, 0), (0, 1, 0), (0, 0, -1), 15, 15, st_per_unit=0.5))
    bind(floor, floor_material)

    statue_mesh = define_mesh(stage, "/World/Statue", statue())
    bind(statue_mesh, define_material(stage, "/World/Looks/Marble", diffuse=(0.85, 0.83, 0.78), roughness=0.4))

    # (name, material inputs, extra reflection:amount, orbits?) in ring order, θ = 36° + 72°·index
    spheres: list[tuple[str, dict[str, Any], float | None, bool]] = [
        ("MirrorSphere", dict(diffuse=(1.0, 1.0, 1.0), metallic=1.0, roughness=0.0), None, True),
        ("BrushedMetalSphere", dict(diffuse=(1.0, 0.78, 0.34), metallic=1.0, roughness=0.3), None, False),
        ("ReflectionAmountSphere", dict(diffuse=(0.8, 0.1, 0.08), metallic=0.0, roughness=0.1), 0.5, True),
        ("GlossyDielectricSphere", dict(diffuse=(0.05, 0.2, 0.8), metallic=0.0, roughness=0.05), None, False),
        ("DiffuseSphere", dict(diffuse=(0.2, 0.65, 0.25), metallic=0.0, roughness=0.9), None, True),
    ]
    UsdGeom.Scope.Define(stage, "/World/Spheres")
    for index, (name, material_inputs, reflection_amount, orbits) in enumerate(spheres):
        base_angle = 36.0 + 72.0 * index
        ring = ORBIT_RADIUS if orbits else STATIC_RING_RADIUS
        theta = math.radians(base_angle)
        center = (ring * math.sin(theta), SPHERE_RADIUS, ring * math.cos(theta))
        parent = "/World/Spheres"
        if orbits:
            parent = f"/World/Spheres/{name.removesuffix('Sphere')}Orbit"
            orbit = UsdGeom.Xform.Define(stage, parent)
            rotate = orbit.AddRotateYOp()
            rotate.Set(0.0, 0.0)
            rotate.Set(ORBIT_DEGREES_PER_FRAME * 48.0, 48.0)
            orbit.GetPrim().SetDocumentation(orbit_doc(base_angle))
            orbit.GetPrim().SetCustomDataByKey("orbit", {
                "radius": ORBIT_RADIUS, "height": SPHERE_RADIUS, "baseAngleDegrees": base_angle,
                "degreesPerFrame": ORBIT_DEGREES_PER_FRAME, "axis": Gf.Vec3d(0, 1, 0)})
        sphere = define_sphere(stage, f"{parent}/{name}", center, SPHERE_RADIUS)
        bind(sphere, define_material(stage, f"/World/Looks/{name.removesuffix('Sphere')}", **material_inputs))
        if reflection_amount is not None:
            amount = sphere.GetPrim().CreateAttribute("reflection:amount", Sdf.ValueTypeNames.Float, False)
            amount.Set(reflection_amount)

    sky = UsdLux.DomeLight.Define(stage, "/World/Sky")
    sky.CreateTextureFileAttr(Sdf.AssetPath(f"./{ASSETS}/showcase_sky.exr"))
    sky.CreateTextureFormatAttr(UsdLux.Tokens.latlong)
    sky.CreateIntensityAttr(1.0)
    sky.GetPrim().SetCustomDataByKey("skyTexture", {
        "width": SKY_SIZE[0], "height": SKY_SIZE[1], "sunDirection": vec3(sun_direction()),
        "sunDiscRadiusDegrees": SUN_DISC_RADIUS_DEG})
    sun = UsdLux.DistantLight.Define(stage, "/World/Sun")
    sun.CreateIntensityAttr(3.0)
    sun.CreateNormalizeAttr(True)  # irradiance 3, whatever the disc's angle
    sun.CreateColorAttr(Gf.Vec3f(1.0, 0.95, 0.85))
    sun.CreateAngleAttr(2.0 * SUN_DISC_RADIUS_DEG)
    sun.AddRotateXYZOp().Set(aim_rotation_xyz(sun_direction()))  # light travels along −Z = −sunDirection

    define_camera(stage, "/World/Camera", eye=(0.0, 2.8, 9.0), target=(0.0, 0.8, 0.0), focal_length=30.0)
    stage.GetRootLayer().Save()
    write_sky(out / ASSETS / "showcase_sky.exr")
    write_checker(out / ASSETS / "checker.png")


# ---------------------------------------------------------------------------------------------
# 2. mirror_room

ROOM_MIN = (-4.0, 0.0, -4.0)
ROOM_MAX = (4.0, 4.0, 4.0)
MIRROR_CENTER = (0.6, 1.4, -0.5)


def build_mirror_room(out: Path) -> None:
    stage = new_stage(out / "mirror_room.usda", 0, 0,
                      "A closed 8 × 4 × 8 room (inner box (-4,0,-4)..(4,4,4)) with coloured single-sided walls "
                      "facing inward, a mirror sphere and an authored box probe at its centre. The magenta dome outside "
                      "must never show.")
    half = 4.0
    # (name, centre, inward normal, up, colour, marker count): +X red, −X green, +Z blue, −Z yellow
    walls = [
        ("WallPosX", (half, 2, 0), (-1, 0, 0), (0, 1, 0), (0.7, 0.15, 0.12), 1),
        ("WallNegX", (-half, 2, 0), (1, 0, 0), (0, 1, 0), (0.15, 0.6, 0.2), 2),
        ("WallPosZ", (0, 2, half), (0, 0, -1), (0, 1, 0), (0.15, 0.25, 0.7), 3),
        ("WallNegZ", (0, 2, -half), (0, 0, 1), (0, 1, 0), (0.75, 0.65, 0.15), 4),
    ]
    UsdGeom.Scope.Define(stage, "/World/Room")
    for name, center, normal, up, color, marker_count in walls:
        define_mesh(stage, f"/World/Room/{name}", planar_grid(center, normal, up, half, 2.0), display_color=color)
        # white 0.5 m squares at height 2.8, 1 cm off the wall, counted from the wall's left (seen from inside)
        right = np.cross(up, normal)
        for m in range(marker_count):
            marker_center = np.add(center, 0.01 * np.asarray(normal)) + (-3.0 + 1.0 * m) * right + (0, 0.8, 0)
            define_mesh(stage, f"/World/Room/{name}_Marker{m + 1}",
                        planar_grid(marker_center, normal, up, 0.25, 0.25), display_color=(0.95, 0.95, 0.95))
    # floor: 8 × 8 checker of 1 m cells, per-face displayColor, grey 0.6 where (column + row) is even
    cells = np.add.outer(np.arange(8), np.arange(8)) % 2
    define_mesh(stage, "/World/Room/Floor", planar_grid((0, 0, 0), (0, 1, 0), (0, 0, -1), half, half, 8, 8),
                face_colors=np.where(cells.ravel()[:, None] == 0, 0.6, 0.3) * np.ones(3))
    define_mesh(stage, "/World/Room/Ceiling", planar_grid((0, 4, 0), (0, -1, 0), (0, 0, 1), half, half),
                display_color=(0.9, 0.9, 0.9))

    mirror = define_sphere(stage, "/World/MirrorSphere", MIRROR_CENTER, 0.8)
    bind(mirror, define_material(stage, "/World/Looks/Mirror", diffuse=(1.0, 1.0, 1.0), metallic=1.0, roughness=0.0))
    box = (np.subtract(ROOM_MIN, MIRROR_CENTER), np.subtract(ROOM_MAX, MIRROR_CENTER))  # local = world − centre
    define_probe(stage, "/World/RoomProbe", MIRROR_CENTER, 256, box, owner="/World/MirrorSphere")

    lamp = UsdLux.SphereLight.Define(stage, "/World/CeilingLamp")
    lamp.CreateRadiusAttr(0.15)
    lamp.CreateIntensityAttr(150.0)  # radiance; irradiance at the floor below ≈ 150·π·0.15²/3.6² ≈ 0.82
    lamp.CreateColorAttr(Gf.Vec3f(1.0, 0.97, 0.9))
    lamp.AddTranslateOp().Set(vec3((0.0, 3.6, 0.0)))
    outside = UsdLux.DomeLight.Define(stage, "/World/OutsideDome")
    outside.CreateColorAttr(Gf.Vec3f(1.0, 0.0, 1.0))
    outside.CreateIntensityAttr(0.02)
    outside.CreateDiffuseAttr(0.0)  # it lights nothing inside: it may only show through a leak

    define_camera(stage, "/World/Camera", eye=(-2.0, 1.8, 3.6), target=MIRROR_CENTER, focal_length=20.0)
    stage.GetRootLayer().Save()


# ---------------------------------------------------------------------------------------------
# 3. stress

STRESS_PROBE_POSITION = (0.0, 8.0, 0.0)
STRESS_FACE_OFFSETS = (-3.0, -1.5, 0.0, 1.5, 3.0)  # in-plane grid of each face's 5 × 5 objects
STRESS_FACE_DISTANCES = (5.0, 6.5)  # alternating distance of a face's objects from the probe


def stress_layout() -> list[tuple[np.ndarray, np.ndarray]]:
    """(position, outward axis) of 150 objects: for each cube face (+X −X +Y −Y +Z −Z) a 5 × 5 grid
    at 1.5 spacing on a plane 5 or 6.5 from the probe along the face's axis, so every face of the
    probe's cubemap sees 25 objects."""
    layout = []
    for axis in range(3):
        for sign in (1.0, -1.0):
            outward = np.zeros(3)
            outward[axis] = sign
            b, c = (k for k in range(3) if k != axis)
            for i, u in enumerate(STRESS_FACE_OFFSETS):
                for j, v in enumerate(STRESS_FACE_OFFSETS):
                    offset = STRESS_FACE_DISTANCES[(i + j) % 2] * outward
                    offset[b], offset[c] = u, v
                    layout.append((np.asarray(STRESS_PROBE_POSITION) + offset, outward))
    return layout


JELLY_FRAMES = 48


def jelly_scale(t: float):
    """Radial wobble of the jelly: 1 + 0.15·sin(3φ + 2πt/48)·(1 − y²), period 48 frames."""
    return lambda phi, y: 1.0 + 0.15 * np.sin(3.0 * phi + 2.0 * math.pi * t / JELLY_FRAMES) * (1.0 - y * y)


def stress_prototypes() -> dict[str, MeshData]:
    """Unit-sized meshes (within radius ~1 of the origin), 1.5k–3k triangles each."""
    vase = [(0.5, -1.0), (0.55, -0.9), (0.35, -0.6), (0.6, 0.0), (0.5, 0.5), (0.25, 0.8), (0.35, 1.0)]
    spindle = [(0.5, -0.3), (0.6, 0.0), (0.5, 0.3)]
    tube = np.linspace(0.0, 2.0 * math.pi, 24, endpoint=False)
    return {
        "Vase": surface_of_revolution(np.concatenate([[[0.0, -1.0]], resample_polyline(vase, 24), [[0.0, 1.0]]]), 48,
                                      lambda phi, y: 1.0 + 0.06 * np.cos(12.0 * phi)),
        "Blob": surface_of_revolution(sphere_profile(24), 48,
                                      lambda phi, y: 1.0 + 0.1 * np.sin(5.0 * phi) * np.cos(4.0 * y)),
        "Torus": surface_of_revolution(np.stack([0.7 + 0.3 * np.cos(tube), 0.3 * np.sin(tube)], axis=1), 48,
                                       closed=True),
        "Spindle": surface_of_revolution(np.concatenate([[[0.0, -1.0]], resample_polyline(spindle, 12), [[0.0, 1.0]]]),
                                         64, lambda phi, y: 1.0 + 0.15 * np.cos(6.0 * phi + 3.0 * y)),
    }


def write_stress_assets(path: Path) -> None:
    """Crate layer with /Prototypes/{Vase,Blob,Torus,Spindle} and /Prototypes/Jelly, whose points are
    sampled at every frame 0..47 (jelly_scale)."""
    path.unlink(missing_ok=True)
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetTimeCodesPerSecond(FPS)
    UsdGeom.Scope.Define(stage, "/Prototypes")
    for name, mesh in stress_prototypes().items():
        define_mesh(stage, f"/Prototypes/{name}", mesh)
    shapes = [surface_of_revolution(sphere_profile(16), 32, jelly_scale(frame)) for frame in range(JELLY_FRAMES)]
    jelly = define_mesh(stage, "/Prototypes/Jelly", shapes[0], time=0)
    for frame, shape in enumerate(shapes[1:], start=1):
        set_mesh_shape(jelly, shape, frame)
    stage.GetRootLayer().Save()


def build_stress(out: Path) -> None:
    write_stress_assets(out / ASSETS / "stress_assets.usdc")
    stage = new_stage(out / "stress.usda", 0, 47,
                      "Stress scene: 150 distinct meshes, 25 in front of each cube face of one box probe, 13 "
                      "spinning, 12 moving to and from the probe, 6 with time-sampled points; a mirror sphere "
                      "owning the probe and a chrome torus beside it.")
    asset = f"./{ASSETS}/stress_assets.usdc"
    palette = [((0.8, 0.2, 0.15), 0.6), ((0.2, 0.6, 0.25), 0.5), ((0.15, 0.3, 0.8), 0.4), ((0.85, 0.7, 0.2), 0.7),
               ((0.6, 0.25, 0.7), 0.5), ((0.2, 0.7, 0.75), 0.3), ((0.75, 0.75, 0.72), 0.8)]
    looks = [define_material(stage, f"/World/Looks/Palette{k}", diffuse=color, roughness=rough)
             for k, (color, rough) in enumerate(palette)]
    prototype_names = ["Vase", "Blob", "Torus", "Spindle"]
    UsdGeom.Scope.Define(stage, "/World/Objects")
    for index, (position, outward) in enumerate(stress_layout()):
        prototype = "Jelly" if index % 24 == 11 else prototype_names[index % 4]
        prim = stage.DefinePrim(f"/World/Objects/Object{index:03d}", "Mesh")
        prim.GetReferences().AddReference(asset, f"/Prototypes/{prototype}")
        xformable = UsdGeom.Xformable(prim)
        translate = xformable.AddTranslateOp()
        rotate = xformable.AddRotateYOp()
        heading = (index * 137.5) % 360.0  # golden-angle headings
        if index % 12 == 0:  # spin: one turn per 48 frames
            rotate.Set(heading, 0.0)
            rotate.Set(heading + 360.0, 48.0)
        else:
            rotate.Set(heading)
        if index % 12 == 6:  # breathe along the face axis: position + 0.5·sin(2πt/48)·outward
            for frame in range(48):
                translate.Set(vec3(position + 0.5 * math.sin(2.0 * math.pi * frame / 48.0) * outward), frame)
        else:
            translate.Set(vec3(position))
        xformable.AddScaleOp().Set(Gf.Vec3f(0.45 + 0.2 * ((index * 0.618034) % 1.0)))  # radius ≤ 0.65
        bind(UsdGeom.Mesh(prim), looks[index % len(looks)])

    define_mesh(stage, "/World/Floor", planar_grid((0, 0, 0), (0, 1, 0), (0, 0, -1), 14, 14),
                display_color=(0.45, 0.45, 0.45))
    mirror = define_sphere(stage, "/World/ProbeMirror", STRESS_PROBE_POSITION, 1.0)
    bind(mirror, define_material(stage, "/World/Looks/Mirror", diffuse=(1.0, 1.0, 1.0), metallic=1.0, roughness=0.0))
    torus = stage.DefinePrim("/World/ChromeTorus", "Mesh")
    torus.GetReferences().AddReference(asset, "/Prototypes/Torus")
    UsdGeom.Xformable(torus).AddTranslateOp().Set(vec3(np.add(STRESS_PROBE_POSITION, (2.5, -1.0, 2.5))))
    bind(UsdGeom.Mesh(torus), define_material(stage, "/World/Looks/Chrome", diffuse=(0.95, 0.95, 0.95),
                                              metallic=1.0, roughness=0.25))
    # box in probe space: world x, z in ±8.5, y in 0..16 (the floor)
    define_probe(stage, "/World/StressProbe", STRESS_PROBE_POSITION, 256,
                 ((-8.5, -8.0, -8.5), (8.5, 8.0, 8.5)), owner="/World/ProbeMirror")

    dome = UsdLux.DomeLight.Define(stage, "/World/Sky")
    dome.CreateColorAttr(Gf.Vec3f(0.6, 0.7, 0.9))
    dome.CreateIntensityAttr(0.8)
    sun = UsdLux.DistantLight.Define(stage, "/World/Sun")
    sun.CreateIntensityAttr(2.0)
    sun.CreateNormalizeAttr(True)  # irradiance 2
    sun.AddRotateXYZOp().Set(aim_rotation_xyz((0.4, 0.8, 0.45)))
    define_camera(stage, "/World/Camera", eye=(3.0, 9.5, 3.5), target=STRESS_PROBE_POSITION, focal_length=16.0)
    stage.GetRootLayer().Save()


# ---------------------------------------------------------------------------------------------
# 4. cubemap_markers

MARKER_PROBE_POSITION = (0.0, 1.0, 0.0)
MARKER_DISTANCE = 4.0
MARKER_HALF_SIZE = 0.12  # half side of each square, so ≈ 1.7° half-width seen from the probe
MARKER_EMISSION = 4.0
# (name, direction from the probe, unnormalised; colour). Edge markers lie 3° inside their face, the corner
# marker straddles +X, +Y and +Z, the off-axis one lies 16° from its face's nearest edge.
MARKERS = [
    ("px", (1, 0, 0), (1, 0, 0)),
    ("nx", (-1, 0, 0), (0, 1, 1)),
    ("py", (0, 1, 0), (0, 1, 0)),
    ("ny", (0, -1, 0), (1, 0, 1)),
    ("pz", (0, 0, 1), (0, 0, 1)),
    ("nz", (0, 0, -1), (1, 1, 0)),
    ("corner_px_py_pz", (1, 1, 1), (1, 1, 1)),
    ("edge_px_near_pz", (1, 0.25, 0.9), (1, 0.5, 0)),
    ("edge_pz_near_px", (0.9, -0.25, 1), (0.5, 0, 1)),
    ("edge_py_near_nz", (0.3, 1, -0.9), (1, 0.4, 0.7)),
    ("off_axis_pz", (-0.45, -0.3, 0.85), (0.5, 1, 0)),
]
FACE_NAMES = ("px", "nx", "py", "ny", "pz", "nz")


def dominant_face(direction: np.ndarray) -> str:
    """The cube face whose axis has the largest |component| (SPEC §4 face names)."""
    axis = int(np.argmax(np.abs(direction)))
    return FACE_NAMES[2 * axis + int(direction[axis] < 0)]


def build_cubemap_markers(out: Path) -> None:
    stage = new_stage(out / "cubemap_markers.usda", 0, 0,
                      "Emissive square markers at known directions around /World/MarkerProbe, black sky, no lights. "
                      "customLayerData.markers lists each marker's direction, colour and face.")
    probe_position = np.asarray(MARKER_PROBE_POSITION, np.float64)
    table = {}
    UsdGeom.Scope.Define(stage, "/World/Markers")
    for name, raw_direction, color in MARKERS:
        direction = np.asarray(raw_direction, np.float64) / np.linalg.norm(raw_direction)
        up = (0, 0, 1) if abs(direction[1]) > 0.9 else (0, 1, 0)
        # single-sided, facing the probe
        quad = planar_grid(probe_position + MARKER_DISTANCE * direction, -direction, up,
                           MARKER_HALF_SIZE, MARKER_HALF_SIZE)
        path = f"/World/Markers/{name}"
        marker = define_mesh(stage, path, quad)
        emission = MARKER_EMISSION * np.asarray(color, np.float64)
        bind(marker, define_material(stage, f"/World/Looks/{name}", diffuse=(0, 0, 0), roughness=1.0,
                                     emissive=emission))
        table[name] = {"prim": path, "direction": vec3(direction), "emissiveColor": Gf.Vec3f(*emission),
                       "face": dominant_face(direction)}
    define_probe(stage, "/World/MarkerProbe", MARKER_PROBE_POSITION, 256)
    black = UsdLux.DomeLight.Define(stage, "/World/BlackSky")
    black.CreateColorAttr(Gf.Vec3f(0.0, 0.0, 0.0))
    define_camera(stage, "/World/Camera", eye=MARKER_PROBE_POSITION, target=(0.0, 1.0, -1.0), focal_length=18.0)
    stage.GetRootLayer().customLayerData = {
        "probe": "/World/MarkerProbe", "probePosition": vec3(probe_position), "markerDistance": MARKER_DISTANCE,
        "markerHalfSize": MARKER_HALF_SIZE, "markers": table}
    stage.GetRootLayer().Save()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent, help="output folder")
    out = parser.parse_args(argv).out
    (out / ASSETS).mkdir(parents=True, exist_ok=True)
    build_reflections_showcase(out)
    build_mirror_room(out)
    build_stress(out)
    build_cubemap_markers(out)


if __name__ == "__main__":
    main()
