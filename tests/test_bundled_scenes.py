"""The bundled scenes hold what their README.md promises. Read with pxr directly (not the renderer's
loader) and OpenImageIO, so a loader bug cannot hide a scene bug or the other way round."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade, UsdUtils

SCENES_DIR = Path(__file__).resolve().parents[1] / "service" / "bundled_scenes"
SCENE_FILES = ["reflections_showcase.usda", "mirror_room.usda", "stress.usda", "cubemap_markers.usda"]
FACE_AXES = {"px": (1, 0, 0), "nx": (-1, 0, 0), "py": (0, 1, 0), "ny": (0, -1, 0), "pz": (0, 0, 1), "nz": (0, 0, -1)}

_stages: dict[str, Usd.Stage] = {}


def open_scene(name: str) -> Usd.Stage:
    if name not in _stages:
        stage = Usd.Stage.Open(str(SCENES_DIR / name))
        assert stage is not None, name
        _stages[name] = stage
    return _stages[name]


def world_center(prim: Usd.Prim, time: float = 0.0) -> np.ndarray:
    cache = UsdGeom.BBoxCache(time, [UsdGeom.Tokens.default_, UsdGeom.Tokens.render])
    box = cache.ComputeWorldBound(prim).ComputeAlignedRange()
    return np.array(box.GetMidpoint())


def world_matrix(prim: Usd.Prim, time: float = 0.0) -> np.ndarray:
    """4×4 for column vectors (USD stores row vectors, so transpose)."""
    return np.array(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(time)).T


def surface_input(prim: Usd.Prim, name: str):
    material, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
    assert material, f"{prim.GetPath()} has no material"
    shader, _, _ = material.ComputeSurfaceSource()
    value_input = shader.GetInput(name)
    return value_input.Get() if value_input else None


def is_reflective(prim: Usd.Prim) -> bool:
    """SPEC §2: metallic ≥ 0.5 or reflection:amount > 0."""
    amount = prim.GetAttribute("reflection:amount")
    metallic = surface_input(prim, "metallic") if UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()[0] else 0
    return (metallic or 0.0) >= 0.5 or (amount.IsValid() and amount.Get() > 0)


def mesh_arrays(mesh: UsdGeom.Mesh, time: float = 0.0):
    points = np.array(mesh.GetPointsAttr().Get(time), np.float64)
    counts = np.array(mesh.GetFaceVertexCountsAttr().Get(), np.int64)
    indices = np.array(mesh.GetFaceVertexIndicesAttr().Get(), np.int64)
    normals = np.array(mesh.GetNormalsAttr().Get(time), np.float64)
    return points, counts, indices, normals


def triangulate(counts: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """Fan triangles (first corner, k + 1, k + 2) of every polygon, grouped by k."""
    starts = np.cumsum(counts) - counts
    fans = []
    for k in range(int(counts.max()) - 2):
        first = starts[counts >= k + 3]
        fans.append(np.stack([indices[first], indices[first + k + 1], indices[first + k + 2]], axis=1))
    return np.concatenate(fans)


def meshes(stage: Usd.Stage) -> list[UsdGeom.Mesh]:
    return [UsdGeom.Mesh(p) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]


def triangle_count(stage: Usd.Stage) -> int:
    return sum(int(np.sum(np.array(m.GetFaceVertexCountsAttr().Get()) - 2)) for m in meshes(stage))


def probe_prims(stage: Usd.Stage) -> list[Usd.Prim]:
    return [p for p in stage.Traverse() if any(a.GetName().startswith("probe:") for a in p.GetAttributes())
            or p.GetRelationship("probe:owner")]


def latlong_direction(x: float, y: float, width: int, height: int) -> np.ndarray:
    """SPEC §4: (sin λ cos φ, sin φ, cos λ cos φ), λ = −2π(x/(W−1) − ½), φ = −π(y/(H−1) − ½)."""
    lam = -2.0 * math.pi * (x / (width - 1) - 0.5)
    phi = -math.pi * (y / (height - 1) - 0.5)
    return np.array([math.sin(lam) * math.cos(phi), math.sin(phi), math.cos(lam) * math.cos(phi)])


def angle_deg(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return math.degrees(math.acos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1.0, 1.0)))


# ------------------------------------------------------------------------------------------------
# every scene


@pytest.mark.parametrize("name", SCENE_FILES)
def test_stage_metadata_and_camera(name):
    stage = open_scene(name)
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetTimeCodesPerSecond() == 24.0
    assert stage.GetDefaultPrim().GetPath() == "/World"
    assert stage.GetPrimAtPath("/World/Camera").IsA(UsdGeom.Camera)


@pytest.mark.parametrize("name", SCENE_FILES)
def test_every_asset_resolves_inside_the_scenes_folder(name):
    layers, assets, unresolved = UsdUtils.ComputeAllDependencies(str(SCENES_DIR / name))
    assert unresolved == []
    for path in [layer.realPath for layer in layers] + list(assets):
        assert Path(path).resolve().is_relative_to(SCENES_DIR), path
        assert Path(path).is_file(), path


@pytest.mark.parametrize("name", SCENE_FILES)
def test_meshes_are_well_formed_and_wound_like_their_normals(name):
    stage = open_scene(name)
    checked = set()
    for mesh in meshes(stage):
        source = mesh.GetPointsAttr().GetResolveInfo().GetNode().path  # a prototype is checked once
        if source in checked:
            continue
        checked.add(source)
        samples = mesh.GetPointsAttr().GetTimeSamples() or [0.0]
        for time in samples[:: max(1, len(samples) // 4)]:
            points, counts, indices, normals = mesh_arrays(mesh, time)
            assert mesh.GetSubdivisionSchemeAttr().Get() == UsdGeom.Tokens.none
            assert mesh.GetNormalsInterpolation() == UsdGeom.Tokens.vertex
            assert counts.min() >= 3 and counts.sum() == len(indices)
            assert 0 <= indices.min() and indices.max() < len(points)
            assert normals.shape == points.shape
            np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-5)
            tris = triangulate(counts, indices)
            face_normals = np.cross(points[tris[:, 1]] - points[tris[:, 0]], points[tris[:, 2]] - points[tris[:, 0]])
            assert np.linalg.norm(face_normals, axis=1).min() > 0, f"{mesh.GetPath()}: degenerate triangle"
            agreement = np.einsum("ij,ij->i", face_normals, normals[tris].sum(axis=1))
            assert agreement.min() > 0, f"{mesh.GetPath()} at {time}: winding opposes its normals"
            extent = np.array(mesh.GetExtentAttr().Get(time))
            np.testing.assert_allclose(extent, [points.min(axis=0), points.max(axis=0)], atol=1e-6)


def test_regenerating_reproduces_the_committed_files(tmp_path):
    subprocess.run([sys.executable, str(SCENES_DIR / "make_scenes.py"), "--out", str(tmp_path)], check=True,
                   capture_output=True, timeout=120)
    generated = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file())
    hand_written = ("make_scenes.py", "README.md")
    committed = sorted(p.relative_to(SCENES_DIR) for p in SCENES_DIR.rglob("*")
                       if p.is_file() and p.name not in hand_written and "__pycache__" not in p.parts)
    assert generated == committed
    for relative in generated:
        assert (tmp_path / relative).read_bytes() == (SCENES_DIR / relative).read_bytes(), relative


def test_bundled_files_stay_small():
    total = sum(p.stat().st_size for p in SCENES_DIR.rglob("*") if p.is_file())
    assert total < 10 * 2**20


# ------------------------------------------------------------------------------------------------
# reflections_showcase

SHOWCASE_SPHERES = {  # name: (metallic, roughness, reflection:amount, orbits)
    "MirrorSphere": (1.0, 0.0, None, True),
    "BrushedMetalSphere": (1.0, 0.3, None, False),
    "ReflectionAmountSphere": (0.0, 0.1, 0.5, True),
    "GlossyDielectricSphere": (0.0, 0.05, None, False),
    "DiffuseSphere": (0.0, 0.9, None, True),
}


def showcase_spheres() -> dict[str, Usd.Prim]:
    stage = open_scene("reflections_showcase.usda")
    return {p.GetName(): p for p in Usd.PrimRange(stage.GetPrimAtPath("/World/Spheres")) if p.IsA(UsdGeom.Sphere)}


def test_showcase_has_five_spheres_of_stated_reflectivity():
    spheres = showcase_spheres()
    assert set(spheres) == set(SHOWCASE_SPHERES)
    for name, (metallic, roughness, amount, orbits) in SHOWCASE_SPHERES.items():
        prim = spheres[name]
        assert UsdGeom.Sphere(prim).GetRadiusAttr().Get() == pytest.approx(0.6)
        assert surface_input(prim, "metallic") == pytest.approx(metallic)
        assert surface_input(prim, "roughness") == pytest.approx(roughness)
        attribute = prim.GetAttribute("reflection:amount")
        assert (attribute.Get() if attribute else None) == amount
        assert prim.GetParent().GetName().endswith("Orbit") == orbits
    assert {n for n, p in spheres.items() if is_reflective(p)} == {"MirrorSphere", "BrushedMetalSphere",
                                                                   "ReflectionAmountSphere"}
    assert probe_prims(open_scene("reflections_showcase.usda")) == []


def test_showcase_orbits_follow_the_documented_formula():
    stage = open_scene("reflections_showcase.usda")
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0, 47)
    spheres = showcase_spheres()
    ring_order = sorted(spheres, key=lambda n: spheres[n].GetParent().GetCustomDataByKey("orbit")["baseAngleDegrees"]
                        if spheres[n].GetParent().GetName().endswith("Orbit")
                        else math.degrees(math.atan2(*world_center(spheres[n])[[0, 2]])) % 360)
    assert ring_order == list(SHOWCASE_SPHERES)  # 1st, 3rd, 5th orbit
    for prim in spheres.values():
        orbit = prim.GetParent().GetCustomDataByKey("orbit")
        if orbit is None:
            np.testing.assert_allclose(world_center(prim, 0), world_center(prim, 30), atol=1e-9)
            continue
        assert orbit["degreesPerFrame"] == 7.5 and orbit["radius"] == 4.2 and orbit["height"] == 0.6
        assert "θ = " in prim.GetParent().GetMetadata("documentation")
        for time in (0.0, 10.0, 23.5, 47.0):
            theta = math.radians(orbit["baseAngleDegrees"] + orbit["degreesPerFrame"] * time)
            expected = orbit["radius"] * np.array([math.sin(theta), 0, math.cos(theta)]) + [0, orbit["height"], 0]
            np.testing.assert_allclose(world_center(prim, time), expected, atol=1e-4)
    mirror_at_0 = world_center(spheres["MirrorSphere"], 0)
    np.testing.assert_allclose(mirror_at_0, [4.2 * math.sin(math.radians(36)), 0.6, 4.2 * math.cos(math.radians(36))],
                               atol=1e-6)


def test_showcase_spheres_never_touch_each_other_or_the_statue():
    stage = open_scene("reflections_showcase.usda")
    statue_box = UsdGeom.BBoxCache(0, [UsdGeom.Tokens.default_]).ComputeWorldBound(
        stage.GetPrimAtPath("/World/Statue")).ComputeAlignedRange()
    statue_radius = max(abs(statue_box.GetMin()[0]), statue_box.GetMax()[0])
    spheres = list(showcase_spheres().values())
    for time in range(48):
        centers = np.array([world_center(p, time) for p in spheres])
        gaps = np.linalg.norm(centers[:, None] - centers[None], axis=2) + np.eye(len(spheres)) * 1e9
        assert gaps.min() > 2 * 0.6
        assert np.linalg.norm(centers[:, [0, 2]], axis=1).min() > statue_radius + 0.6


def test_showcase_statue_is_a_closed_high_polygon_mesh():
    stage = open_scene("reflections_showcase.usda")
    statue = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Statue"))
    points, counts, indices, _ = mesh_arrays(statue)
    tris = triangulate(counts, indices)
    assert 8000 <= len(tris) <= 10000
    edges = np.sort(np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1)
    _, uses = np.unique(edges, axis=0, return_counts=True)
    assert set(uses) == {2}  # watertight
    p0, p1, p2 = (points[tris[:, k]] for k in range(3))
    signed_volume = np.einsum("ij,ij->i", p0, np.cross(p1, p2)).sum() / 6
    assert signed_volume > 0.5  # outward winding (so, with the winding test, outward normals)
    assert points[:, 1].min() == 0.0 and 2.0 < points[:, 1].max() < 3.0  # stands on the floor


def test_showcase_floor_is_textured_with_the_checker():
    stage = open_scene("reflections_showcase.usda")
    floor = stage.GetPrimAtPath("/World/Floor")
    material, _ = UsdShade.MaterialBindingAPI(floor).ComputeBoundMaterial()
    texture = UsdShade.Shader(material.GetPrim().GetChild("DiffuseTexture"))
    path = texture.GetInput("file").Get().resolvedPath
    image = oiio.ImageInput.open(path)
    spec = image.spec()
    pixels = image.read_image("uint8")
    image.close()
    assert (spec.width, spec.height, spec.nchannels, spec.format) == (64, 64, 3, oiio.TypeDesc("uint8"))
    assert pixels[0, 0, 0] == 200 and pixels[0, 16, 0] == 80 and pixels[16, 16, 0] == 200
    assert UsdGeom.PrimvarsAPI(floor).GetPrimvar("st").Get().__len__() == 4


def test_showcase_sky_texture_and_sun_agree():
    stage = open_scene("reflections_showcase.usda")
    dome = UsdLux.DomeLight(stage.GetPrimAtPath("/World/Sky"))
    stated = dome.GetPrim().GetCustomDataByKey("skyTexture")
    image = oiio.ImageInput.open(dome.GetTextureFileAttr().Get().resolvedPath)
    spec = image.spec()
    radiance = image.read_image("float")
    image.close()
    assert (spec.width, spec.height) == (stated["width"], stated["height"]) == (256, 128)
    assert spec.format == oiio.TypeDesc("float") and spec.nchannels == 3
    assert spec.get_string_attribute("textureformat") == "LatLong Environment"

    luminance = radiance @ [0.2126, 0.7152, 0.0722]
    disc_y, disc_x = np.nonzero(luminance > 10.0)
    disc = np.array([latlong_direction(x, y, 256, 128) for x, y in zip(disc_x, disc_y)])
    solid_angle = np.sqrt(1.0 - disc[:, 1] ** 2)  # texel area ∝ cos(latitude)
    sun = np.array(stated["sunDirection"])
    assert angle_deg(solid_angle @ disc, sun) < 0.5  # the disc is centred on the stated direction
    assert max(angle_deg(d, sun) for d in disc) < stated["sunDiscRadiusDegrees"] + 1.0
    assert 10 <= len(disc) <= 60
    assert math.degrees(math.asin(sun[1])) == pytest.approx(40.0)
    zenith, horizon, ground = radiance[0].mean(axis=0), radiance[64].mean(axis=0), radiance[-20:].mean(axis=(0, 1))
    assert zenith[2] > 2 * zenith[0]  # blue at the zenith
    assert horizon @ [1, 1, 1] > 1.5 * (zenith @ [1, 1, 1]) > 2 * (ground @ [1, 1, 1])

    distant = UsdLux.DistantLight(stage.GetPrimAtPath("/World/Sun"))
    assert distant.GetIntensityAttr().Get() == pytest.approx(3.0)
    travel = world_matrix(distant.GetPrim())[:3, :3] @ [0, 0, -1]  # light travels along its −Z
    np.testing.assert_allclose(travel, -sun, atol=1e-6)


# ------------------------------------------------------------------------------------------------
# mirror_room

ROOM_MIN, ROOM_MAX = np.array([-4.0, 0.0, -4.0]), np.array([4.0, 4.0, 4.0])
ROOM_SURFACES = {  # name: (axis, coordinate, dominant colour test)
    "WallPosX": (0, 4.0, lambda c: c[0] > 2 * max(c[1], c[2])),
    "WallNegX": (0, -4.0, lambda c: c[1] > 2 * max(c[0], c[2])),
    "WallPosZ": (2, 4.0, lambda c: c[2] > 2 * max(c[0], c[1])),
    "WallNegZ": (2, -4.0, lambda c: min(c[0], c[1]) > 3 * c[2]),
    "Floor": (1, 0.0, None),
    "Ceiling": (1, 4.0, lambda c: min(c) > 0.85),
}


def test_mirror_room_is_closed_by_inward_facing_single_sided_surfaces():
    stage = open_scene("mirror_room.usda")
    center = 0.5 * (ROOM_MIN + ROOM_MAX)
    for name, (axis, coordinate, colour_test) in ROOM_SURFACES.items():
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath(f"/World/Room/{name}"))
        points, _, _, normals = mesh_arrays(mesh)
        assert not mesh.GetDoubleSidedAttr().Get()
        inward = np.zeros(3)
        inward[axis] = np.sign(center[axis] - coordinate)
        np.testing.assert_allclose(normals, np.broadcast_to(inward, normals.shape))
        expected_min, expected_max = ROOM_MIN.copy(), ROOM_MAX.copy()
        expected_min[axis] = expected_max[axis] = coordinate  # spans the whole face of the box
        np.testing.assert_allclose([points.min(axis=0), points.max(axis=0)], [expected_min, expected_max])
        if colour_test is not None:
            assert colour_test(mesh.GetDisplayColorAttr().Get()[0]), name
    floor = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Room/Floor"))
    colours = np.array(floor.GetDisplayColorAttr().Get(), np.float64)[:, 0].reshape(8, 8)
    assert floor.GetDisplayColorPrimvar().GetInterpolation() == UsdGeom.Tokens.uniform
    assert set(np.round(colours.ravel(), 3)) == {0.3, 0.6}
    assert np.all(colours[:, 1:] != colours[:, :-1]) and np.all(colours[1:] != colours[:-1])  # checker


def test_mirror_room_walls_carry_one_to_four_markers():
    stage = open_scene("mirror_room.usda")
    for count, wall in enumerate(["WallPosX", "WallNegX", "WallPosZ", "WallNegZ"], start=1):
        markers = [p for p in stage.GetPrimAtPath("/World/Room").GetChildren()
                   if p.GetName().startswith(f"{wall}_Marker")]
        assert len(markers) == count
        axis, coordinate, _ = ROOM_SURFACES[wall]
        for marker in markers:
            assert abs(world_center(marker)[axis] - coordinate) == pytest.approx(0.01)


def test_mirror_room_probe_boxes_the_room_around_the_mirror():
    stage = open_scene("mirror_room.usda")
    sphere = stage.GetPrimAtPath("/World/MirrorSphere")
    center = world_center(sphere)
    assert UsdGeom.Sphere(sphere).GetRadiusAttr().Get() == pytest.approx(0.8)
    assert surface_input(sphere, "metallic") == 1.0 and surface_input(sphere, "roughness") == 0.0
    assert np.linalg.norm(center - 0.5 * (ROOM_MIN + ROOM_MAX)) > 0.3  # near, not at, the centre
    assert min((center - ROOM_MIN).min(), (ROOM_MAX - center).min()) > 0.8
    assert probe_prims(stage) == [stage.GetPrimAtPath("/World/RoomProbe")]

    probe = stage.GetPrimAtPath("/World/RoomProbe")
    to_world = world_matrix(probe)
    np.testing.assert_allclose(to_world[:3, 3], center, atol=1e-6)
    for attribute, expected in (("probe:boxMin", ROOM_MIN), ("probe:boxMax", ROOM_MAX)):
        local = probe.GetAttribute(attribute)
        assert local.GetTypeName() == Sdf.ValueTypeNames.Float3 and local.GetVariability() == Sdf.VariabilityUniform
        np.testing.assert_allclose((to_world @ [*local.Get(), 1.0])[:3], expected, atol=1e-5)
    assert probe.GetAttribute("probe:resolution").Get() == 256
    assert probe.GetRelationship("probe:owner").GetTargets() == [sphere.GetPath()]


def test_mirror_room_lights_a_closed_room_with_a_garish_outside_dome():
    stage = open_scene("mirror_room.usda")
    lamp = stage.GetPrimAtPath("/World/CeilingLamp")
    assert lamp.IsA(UsdLux.SphereLight)
    position = world_matrix(lamp)[:3, 3]
    assert np.all(position > ROOM_MIN) and np.all(position < ROOM_MAX) and position[1] > 3.5
    dome = UsdLux.DomeLight(stage.GetPrimAtPath("/World/OutsideDome"))
    assert tuple(dome.GetColorAttr().Get()) == (1.0, 0.0, 1.0) and 0 < dome.GetIntensityAttr().Get() < 0.2
    assert dome.GetDiffuseAttr().Get() == 0.0  # lights nothing: only a leak can show it
    assert not dome.GetTextureFileAttr().Get()
    eye = world_matrix(stage.GetPrimAtPath("/World/Camera"))[:3, 3]
    assert np.all(eye > ROOM_MIN) and np.all(eye < ROOM_MAX)


# ------------------------------------------------------------------------------------------------
# stress


def test_stress_is_heavy_and_varied():
    stage = open_scene("stress.usda")
    gprims = [p for p in stage.Traverse() if p.IsA(UsdGeom.Gprim)]
    assert 100 <= len(gprims) <= 200
    assert triangle_count(stage) >= 200_000
    moving = [p for p in gprims if UsdGeom.Xformable(p).TransformMightBeTimeVarying()]
    assert len(moving) >= 5
    for prim in moving:
        assert not np.allclose(world_matrix(prim, 0), world_matrix(prim, 12))
    deforming = [UsdGeom.Mesh(p) for p in gprims
                 if p.IsA(UsdGeom.Mesh) and UsdGeom.Mesh(p).GetPointsAttr().ValueMightBeTimeVarying()]
    assert len(deforming) >= 3
    for mesh in deforming:
        assert np.abs(mesh_arrays(mesh, 0)[0] - mesh_arrays(mesh, 12)[0]).max() > 0.05
    assert 1 <= sum(is_reflective(p) for p in gprims) <= 3
    assert (SCENES_DIR / "assets" / "stress_assets.usdc").read_bytes()[:8] == b"PXR-USDC"


def test_stress_objects_surround_the_probe_on_all_six_faces():
    stage = open_scene("stress.usda")
    (probe,) = probe_prims(stage)
    to_world = world_matrix(probe)
    position = to_world[:3, 3]
    box_min = (to_world @ [*probe.GetAttribute("probe:boxMin").Get(), 1])[:3]
    box_max = (to_world @ [*probe.GetAttribute("probe:boxMax").Get(), 1])[:3]
    owner = probe.GetRelationship("probe:owner").GetTargets()
    objects = [p for p in stage.Traverse() if p.IsA(UsdGeom.Gprim) and p.GetPath() not in owner
               and p.GetName() != "Floor"]
    centers = np.array([world_center(p) for p in objects])
    assert np.all(centers > box_min) and np.all(centers < box_max)
    offsets = centers - position
    axis = np.argmax(np.abs(offsets), axis=1)
    faces = [("p" if offsets[i, a] > 0 else "n") + "xyz"[a] for i, a in enumerate(axis)]
    for face in FACE_AXES:
        assert faces.count(face) >= 20, (face, faces.count(face))
    gaps = np.linalg.norm(centers[:, None] - centers[None], axis=2) + np.eye(len(centers)) * 1e9
    assert gaps.min() > 1.0  # distinct places


# ------------------------------------------------------------------------------------------------
# cubemap_markers


def degrees_from_face_edge(direction: np.ndarray) -> float:
    """Angle to the nearest cube edge plane |d_a| = |d_b| (a = the dominant axis, b another one)."""
    magnitude = np.abs(direction) / np.linalg.norm(direction)
    a = int(np.argmax(magnitude))
    return min(math.degrees(math.asin((magnitude[a] - magnitude[b]) / math.sqrt(2))) for b in range(3) if b != a)


def marker_table() -> dict:
    return open_scene("cubemap_markers.usda").GetRootLayer().customLayerData


def test_markers_lie_where_the_layer_table_says():
    stage = open_scene("cubemap_markers.usda")
    data = marker_table()
    probe = stage.GetPrimAtPath(data["probe"])
    position = world_matrix(probe)[:3, 3]
    np.testing.assert_allclose(position, data["probePosition"])
    np.testing.assert_allclose(position, [0, 1, 0])
    assert not probe.GetAttribute("probe:boxMin") and probe.GetAttribute("probe:resolution").Get() == 256
    assert probe_prims(stage) == [probe]
    for marker in data["markers"].values():
        prim = stage.GetPrimAtPath(marker["prim"])
        direction = np.array(marker["direction"])
        offset = world_center(prim) - position
        assert np.linalg.norm(offset) == pytest.approx(data["markerDistance"])
        np.testing.assert_allclose(offset / np.linalg.norm(offset), direction, atol=1e-6)
        assert np.linalg.norm(direction) == pytest.approx(1.0)
        axis = int(np.argmax(np.abs(direction)))
        assert marker["face"] == ("p" if direction[axis] > 0 else "n") + "xyz"[axis]
        points, _, _, normals = mesh_arrays(UsdGeom.Mesh(prim))
        assert not UsdGeom.Mesh(prim).GetDoubleSidedAttr().Get()
        assert np.all(normals @ direction < -0.999)  # single-sided, facing the probe
        assert 2 * data["markerHalfSize"] == pytest.approx(np.linalg.norm(points[1] - points[0]))
        np.testing.assert_allclose(surface_input(prim, "emissiveColor"), marker["emissiveColor"])
        assert surface_input(prim, "diffuseColor") == Gf.Vec3f(0, 0, 0)


def test_marker_table_covers_every_face_edges_and_a_corner():
    data = marker_table()
    stage = open_scene("cubemap_markers.usda")
    position = np.array(data["probePosition"])
    directions = {n: np.array(m["direction"]) for n, m in data["markers"].items()}
    for face, axis in FACE_AXES.items():
        assert any(np.allclose(d, axis) for d in directions.values()), face
    off_axis = [n for n, d in directions.items() if np.sort(np.abs(d))[1] > 0.05]
    assert len(off_axis) >= 4
    faces_touched = {}
    for name, marker in data["markers"].items():
        corners, _, _, _ = mesh_arrays(UsdGeom.Mesh(stage.GetPrimAtPath(marker["prim"])))
        faces_touched[name] = {("p" if c[a] > 0 else "n") + "xyz"[a]
                               for c in corners - position for a in [int(np.argmax(np.abs(c)))]}
    straddling = [n for n, faces in faces_touched.items() if len(faces) > 1]
    assert straddling == ["corner_px_py_pz"] and len(faces_touched["corner_px_py_pz"]) == 3
    near_edge = [n for n in off_axis if n not in straddling and degrees_from_face_edge(directions[n]) < 5.0]
    assert sorted(near_edge) == ["edge_px_near_pz", "edge_py_near_nz", "edge_pz_near_px"]
    half_angle = math.degrees(math.atan(data["markerHalfSize"] / data["markerDistance"]))
    assert all(degrees_from_face_edge(directions[n]) > half_angle for n in near_edge)  # wholly on one face
    colours = np.array([m["emissiveColor"] for m in data["markers"].values()])
    assert colours.min() >= 0 and colours.max(axis=1).min() >= 1.0  # bright
    separation = np.linalg.norm(colours[:, None] - colours[None], axis=2) + np.eye(len(colours)) * 1e9
    assert separation.min() >= 0.4 * colours.max()


def test_markers_scene_is_dark_apart_from_the_markers():
    stage = open_scene("cubemap_markers.usda")
    lights = [p for p in stage.Traverse() if p.HasAPI(UsdLux.LightAPI)]
    assert [p.GetPath() for p in lights] == ["/World/BlackSky"]
    dome = UsdLux.DomeLight(lights[0])
    assert tuple(dome.GetColorAttr().Get()) == (0, 0, 0) and not dome.GetTextureFileAttr().Get()
    camera = stage.GetPrimAtPath("/World/Camera")
    np.testing.assert_allclose(world_matrix(camera)[:3, 3], marker_table()["probePosition"], atol=1e-9)
    np.testing.assert_allclose(world_matrix(camera)[:3, :3] @ [0, 0, -1], [0, 0, -1], atol=1e-9)
