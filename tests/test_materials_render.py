"""SPEC §2's UsdPreviewSurface row drawn, checked by value: generated scenes of emissive (unlit)
surfaces, so each pixel is the input's value exactly."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Sdf, UsdGeom, UsdShade

from renderer.options import RenderOptions
from renderer.scene import open_scene
from tests.usd_builders import bind, camera, new_stage, preview_material

pytestmark = pytest.mark.gl

UNLIT = RenderOptions(width=160, height=90, reflections="sky", fallback_light="none", msaa=1)


def strip(stage, path: str, faces: int = 3) -> UsdGeom.Mesh:
    """`faces` unit squares side by side along x, centred on the origin, facing +Z."""
    x0 = -faces / 2.0
    points = [(x0 + i, y, 0.0) for y in (-0.5, 0.5) for i in range(faces + 1)]
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr(points)
    mesh.CreateFaceVertexCountsAttr([4] * faces)
    mesh.CreateFaceVertexIndicesAttr([k for i in range(faces) for k in (i, i + 1, faces + 2 + i, faces + 1 + i)])
    return mesh


def emissive(stage, path: str, colour) -> UsdShade.Material:
    return preview_material(stage, path, diffuseColor=(0.0, 0.0, 0.0), emissiveColor=colour, ior=1.0)


def face_colours(image: np.ndarray, faces: int = 3) -> list[np.ndarray]:
    """The pixel at each face's centre of a strip seen by camera_on_strip()."""
    width, height = image.shape[1], image.shape[0]
    # camera 4 units away, focal 35, aperture 36: a world unit spans 35 / 36 / 4 * width pixels
    per_unit = 35.0 / 36.0 / 4.0 * width
    return [image[height // 2, int(width / 2 + (i - (faces - 1) / 2) * per_unit), :3] for i in range(faces)]


def camera_on_strip(stage) -> None:
    camera(stage, "/World/Camera", (0.0, 0.0, 4.0))


def test_geom_subsets_bind_their_materials_to_their_faces(engine, tmp_path):
    stage = new_stage(tmp_path / "subsets.usda")
    mesh = strip(stage, "/World/Strip")
    bind(mesh, emissive(stage, "/World/Red", (1.0, 0.0, 0.0)))
    binding = UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim())
    green = binding.CreateMaterialBindSubset("Green", [2], UsdGeom.Tokens.face)
    blue = binding.CreateMaterialBindSubset("Blue", [0], UsdGeom.Tokens.face)
    bind(green, emissive(stage, "/World/Green", (0.0, 1.0, 0.0)))
    bind(blue, emissive(stage, "/World/Blue", (0.0, 0.0, 1.0)))
    camera_on_strip(stage)
    stage.Save()
    path = str(tmp_path / "subsets.usda")
    colours = face_colours(engine.render(path, UNLIT).image)
    assert np.array_equal(np.array(colours), [(0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)])
    scene = open_scene(path)
    items = {item.path: item for item in scene.evaluate().items}
    assert set(items) == {"/World/Strip", "/World/Strip/Green", "/World/Strip/Blue"}
    assert not scene.info()["warnings"]
    geometries = scene.evaluate().geometries
    assert [geometries[items[p].geometry_key].triangle_count for p in sorted(items)] == [2, 2, 2]
