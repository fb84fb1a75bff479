"""UsdSkel (SPEC §2): a skinned mesh deforms with its SkelAnimation by linear blend skinning, as
UsdSkel's own SkinningQuery.ComputeSkinnedPoints computes it, blend shapes included, skinned on the
GPU once per frame (renderer/gpu_skinning.py) into the vertex buffer every pass draws; authored
normals skinned as UsdSkelSkinNormalsLBS does, others computed from the skinned points."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom

from conftest import save_failure_images
from renderer.options import RenderOptions
from renderer.passes.shadow import kept_key
from renderer.scene import open_scene
from renderer.scene.mesh import area_weighted_normals, triangulate
from renderer.scene.xform import transform_points
from skel_reference import bake, flattened_copy, skinning_targets, usdskel_pose
from usd_builders import camera, distant_light, quad

pytestmark = pytest.mark.gl

CORPUS = Path(__file__).resolve().parents[2] / "shared" / "usd-corpus"
RIGGED = CORPUS / "test_assets" / "USDZ" / "RiggedSimple" / "RiggedSimple.usdz"
RIGGED_MESH = "/RiggedSimple/Geom/Z_UP/Armature/Bone_3/Cylinder_2"
POINT_TOLERANCE = 1e-5  # object units: float32 on the GPU against UsdSkel's float64 blend, meshes of size 1-10
NORMAL_TOLERANCE = 1e-5  # per unit-normal component
BOUNDS_SLACK = 1.5  # a skinned draw's world box against its vertices' box, per axis
# frames: posed on the GPU against UsdSkel's points (and normals) baked into a plain mesh at that
# time, drawn by the same passes: the same pixels up to the float rounding of positions and normals
# (measured: bit-equal for the arm, at most 1.2e-4 for the corpus rig)
FRAME_TOLERANCE = 1e-3  # linear RGBA, every pixel

# two joints along +Y; the child bends about Z from 0° at time 0 to 90° at time 10; a blend
# shape lifts point 3 by 0.5 at full weight (weight 0 -> 1 over the same times)
SKINNED = """#usda 1.0
(
    upAxis = "Y"
    startTimeCode = 0
    endTimeCode = 10
)
def SkelRoot "Root" (
    prepend apiSchemas = ["SkelBindingAPI"]
)
{
    rel skel:skeleton = </Root/Skel>
    rel skel:animationSource = </Root/Anim>
    double3 xformOp:translate = (0.5, 0, 0)
    uniform token[] xformOpOrder = ["xformOp:translate"]

    def Skeleton "Skel"
    {
        uniform token[] joints = ["a", "a/b"]
        uniform matrix4d[] bindTransforms = [((1,0,0,0),(0,1,0,0),(0,0,1,0),(0,0,0,1)), ((1,0,0,0),(0,1,0,0),(0,0,1,0),(0,1,0,1))]
        uniform matrix4d[] restTransforms = [((1,0,0,0),(0,1,0,0),(0,0,1,0),(0,0,0,1)), ((1,0,0,0),(0,1,0,0),(0,0,1,0),(0,1,0,1))]
    }

    def SkelAnimation "Anim"
    {
        uniform token[] joints = ["a", "a/b"]
        float3[] translations = [(0, 0, 0), (0, 1, 0)]
        half3[] scales = [(1, 1, 1), (1, 1, 1)]
        quatf[] rotations.timeSamples = {
            0: [(1, 0, 0, 0), (1, 0, 0, 0)],
            10: [(1, 0, 0, 0), (0.70710677, 0, 0, 0.70710677)],
        }
        uniform token[] blendShapes = ["lift"]
        float[] blendShapeWeights.timeSamples = {0: [0], 10: [1]}
    }

    def Mesh "Arm" (
        prepend apiSchemas = ["SkelBindingAPI"]
    )
    {
        int[] faceVertexCounts = [4, 4]
        int[] faceVertexIndices = [0, 1, 3, 2, 2, 3, 5, 4]
        point3f[] points = [(0, 0, 0), (0.2, 0, 0), (0, 1, 0), (0.2, 1, 0), (0, 2, 0), (0.2, 2, 0)]
        uniform token subdivisionScheme = "none"
        int[] primvars:skel:jointIndices = [0, 0, 0, 0, 0, 1, 0, 1, 1, 0, 1, 0] (
            interpolation = "vertex"
            elementSize = 2
        )
        float[] primvars:skel:jointWeights = [1, 0, 1, 0, 0.5, 0.5, 0.5, 0.5, 1, 0, 1, 0] (
            interpolation = "vertex"
            elementSize = 2
        )
        uniform token[] skel:blendShapes = ["lift"]
        rel skel:blendShapeTargets = </Root/Arm/Lift>
        rel skel:skeleton = </Root/Skel>

        def BlendShape "Lift"
        {
            uniform vector3f[] offsets = [(0, 0.5, 0)]
            uniform int[] pointIndices = [3]
        }
    }
}
"""


@pytest.fixture
def skinned(tmp_path) -> str:
    path = tmp_path / "skinned.usda"
    path.write_text(SKINNED)
    return str(path)


def target(path: str, mesh: str):
    """UsdSkel's (skeleton, skinning) queries of `mesh`, and its stage (held so they stay valid)."""
    stage = Usd.Stage.Open(path)
    return stage, next((skel, skin) for skel, skin in skinning_targets(stage) if str(skin.GetPrim().GetPath()) == mesh)


def gpu_vertices(engine, path: str, time: float, key: str) -> tuple[np.ndarray, np.ndarray, object]:
    """(positions, normals) the GPU wrote into `key`'s vertex buffer for the frame at `time`, and its draw item."""
    loaded = engine.load(path)
    frame = loaded.stage.evaluate(time)
    loaded.gpu.sync(frame)
    vertices = np.frombuffer(loaded.gpu.geometries[key].vbo.read(), np.float32).reshape(-1, 11)
    return vertices[:, :3], vertices[:, 3:6], next(item for item in frame.items if item.geometry_key == key)


def test_a_skinned_vertex_follows_usdskel_at_three_times(engine, skinned):
    scene = open_scene(skinned)
    assert not [w for w in scene.warnings if w.feature == "skinning"]
    stage, (skeleton, skinning) = target(skinned, "/Root/Arm")
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Root/Arm"))
    topology = triangulate(mesh.GetFaceVertexCountsAttr().Get(), mesh.GetFaceVertexIndicesAttr().Get(), 6)
    for time in (0.0, 5.0, 10.0):
        positions, normals, _ = gpu_vertices(engine, skinned, time, "/Root/Arm")
        points, authored = usdskel_pose(skeleton, skinning, time)
        assert authored is None
        np.testing.assert_allclose(positions, points, atol=POINT_TOLERANCE)
        # no authored normals: area-weighted from the skinned points (the CPU loader's rule)
        expected = area_weighted_normals(points, topology.corner_point[topology.triangles])
        np.testing.assert_allclose(normals, expected, atol=NORMAL_TOLERANCE)
    engine.evict(skinned)
    # by hand at time 10: the tip (0, 2, 0) turns 90° about the joint at (0, 1, 0) -> (-1, 1, 0)
    np.testing.assert_allclose(positions[4], (-1.0, 1.0, 0.0), atol=POINT_TOLERANCE)
    # point 3 (0.2, 1, 0) lifted to (0.2, 1.5, 0): half of it stays (joint a), half turns about (0, 1, 0)
    lifted = np.array([0.2, 1.5, 0.0])
    turned = np.array([1.0 - lifted[1], 1.0 + lifted[0], 0.0])
    np.testing.assert_allclose(positions[3], 0.5 * lifted + 0.5 * turned, atol=POINT_TOLERANCE)


@pytest.mark.skipif(not RIGGED.is_file(), reason=f"no USD corpus at {CORPUS}")
def test_the_corpus_rig_skins_points_and_authored_normals_as_usdskel(engine):
    """RiggedSimple authors vertex normals: they are skinned (UsdSkel.SkinNormalsLBS), not recomputed."""
    stage, (skeleton, skinning) = target(str(RIGGED), RIGGED_MESH)
    rest = np.array(UsdGeom.Mesh(skinning.GetPrim()).GetPointsAttr().Get(), np.float64)
    moved = 0.0
    for time in (1.0, 12.0, 25.0, 50.0):
        positions, normals, _ = gpu_vertices(engine, str(RIGGED), time, RIGGED_MESH)
        points, expected_normals = usdskel_pose(skeleton, skinning, time)
        np.testing.assert_allclose(positions, points, atol=POINT_TOLERANCE)
        np.testing.assert_allclose(normals, expected_normals, atol=NORMAL_TOLERANCE)
        moved = max(moved, float(np.abs(positions - rest).max()))
    assert moved > 1.0, "the rig does not bend"
    engine.evict(str(RIGGED))


@pytest.mark.parametrize("scene, key, times", [
    ("skinned", "/Root/Arm", np.linspace(0.0, 10.0, 11)),
    ("rigged", RIGGED_MESH, np.linspace(1.0, 50.0, 8)),
])
def test_culling_bounds_hold_every_skinned_vertex(engine, skinned, scene, key, times):
    """The draw's world bounds (from the pose's joints: Skin._bounds) contain every vertex the GPU
    skinned, so a visible skinned mesh is never culled; and they stay near the vertices' own box
    (measured: up to 1.42× on an axis for the arm, whose middle points weigh both joints half and
    carry a blend shape; 1.02× for the corpus rig)."""
    path = skinned if scene == "skinned" else str(RIGGED)
    if scene == "rigged" and not RIGGED.is_file():
        pytest.skip(f"no USD corpus at {CORPUS}")
    for time in times:
        positions, _, item = gpu_vertices(engine, path, float(time), key)
        world = transform_points(np.asarray(item.world, np.float64), positions.astype(np.float64))
        assert (world >= item.world_bounds_min - POINT_TOLERANCE).all(), time
        assert (world <= item.world_bounds_max + POINT_TOLERANCE).all(), time
        assert (item.world_bounds_max - item.world_bounds_min <= BOUNDS_SLACK * np.ptp(world, axis=0) + 1e-3).all(), time
    engine.evict(path)


def framed(stage: Usd.Stage) -> None:
    """A camera that frames the stage's meshes at its start from their front (-Y of a Z-up stage,
    +Z of a Y-up one) 3 sizes away, a double-sided wall behind them and a DistantLight that casts
    their shadow onto it (the shadow map draws the posed vertices too)."""
    box = UsdGeom.BBoxCache(stage.GetStartTimeCode(), ["default", "render"]).ComputeWorldBound(stage.GetPseudoRoot())
    box = box.ComputeAlignedRange()
    centre, size = (box.GetMin() + box.GetMax()) / 2, max(box.GetSize())
    z_up = UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    front = Gf.Vec3d(0, -1, 0) if z_up else Gf.Vec3d(0, 0, 1)
    camera(stage, "/FrameCamera", centre + 3 * size * front, rotate_xyz=(90.0, 0.0, 0.0) if z_up else (0.0, 0.0, 0.0),
           clip=(0.01, 100 * size))
    wall = quad(stage, "/FrameWall", centre - 0.75 * size * front, 2 * size, "y" if z_up else "z")
    wall.CreateDoubleSidedAttr(True)
    distant_light(stage, "/FrameLight", (70.0, 0.0, 25.0) if z_up else (-20.0, 25.0, 0.0), intensity=3.0)


@pytest.mark.parametrize("scene, times", [("skinned", (0.0, 5.0, 10.0)), ("rigged", (1.0, 25.0, 40.0))])
def test_frames_of_gpu_skinning_equal_usdskel_baked_meshes(engine, skinned, tmp_path, scene, times):
    """A frame posed on the GPU against the frame of the same stage with UsdSkel's points and
    normals at that time baked into a plain mesh (for the arm, which authors no normals, the
    loader computes them from the baked points: the CPU skinning this replaced)."""
    source = skinned if scene == "skinned" else str(RIGGED)
    if scene == "rigged" and not RIGGED.is_file():
        pytest.skip(f"no USD corpus at {CORPUS}")
    posed = str(flattened_copy(source, tmp_path / "posed.usda", framed))
    options = dict(width=160, height=90, reflections="none", msaa=1, camera="/FrameCamera")
    for time in times:
        baked = str(flattened_copy(source, tmp_path / f"baked_{time:g}.usda", lambda s, t=time: (framed(s), bake(s, t))))
        result = engine.render(posed, RenderOptions(time=time, **options)).image
        expected = engine.render(baked, RenderOptions(time=time, **options)).image
        engine.evict(baked)
        assert np.ptp(expected[..., :3]) > 0.05, "nothing drawn"
        difference = float(np.abs(result - expected).max())
        if difference > FRAME_TOLERANCE:
            folder = save_failure_images(f"skinning_{scene}_{time:g}", result, expected)
            pytest.fail(f"pixels differ by up to {difference} (over {FRAME_TOLERANCE}) at time {time} (images in {folder})")
    engine.evict(posed)


def test_a_new_pose_redraws_the_shadow_maps_that_hold_the_mesh(engine, skinned):
    """The vertex buffer stays one object from pose to pose: the shadow passes' kept key
    (passes/shadow.py) changes with the pose, and not when a frame repeats the same pose."""
    loaded = engine.load(skinned)
    keys = []
    for time in (0.0, 0.0, 5.0):
        frame = loaded.stage.evaluate(time)
        loaded.gpu.sync(frame)
        keys.append(kept_key([(item, loaded.gpu.geometries[item.geometry_key]) for item in frame.items]))
    engine.evict(skinned)
    assert keys[0] == keys[1] != keys[2]


def test_a_refined_skinned_mesh_is_skinned_before_it_is_refined(skinned, tmp_path):
    """catmullClark refines the skinned cage (numpy skinning, skinning.py `points`): the refined
    points equal the refinement of UsdSkel's skinned points, baked into a plain mesh."""
    path = tmp_path / "refined.usda"
    path.write_text(SKINNED.replace('uniform token subdivisionScheme = "none"', 'uniform token subdivisionScheme = "catmullClark"'))
    for time in (0.0, 5.0, 10.0):
        geometry = open_scene(str(path)).evaluate(time).geometries["/Root/Arm"]
        assert geometry.skin is None
        baked = flattened_copy(str(path), tmp_path / f"baked_{time:g}.usda", lambda s, t=time: bake(s, t))
        expected = open_scene(str(baked)).evaluate(time).geometries["/Root/Arm"]
        np.testing.assert_allclose(geometry.positions, expected.positions, atol=POINT_TOLERANCE)
        np.testing.assert_allclose(geometry.normals, expected.normals, atol=NORMAL_TOLERANCE)


def test_tangents_of_a_normal_mapped_skinned_mesh_turn_with_its_joints(engine, tmp_path):
    """The tangent buffer (made when a normal-mapped draw first reads it) is posed with the vertices:
    st along +X at rest; at time 10 the points bound only to the bent joint (4, 5) have it turned
    90° about Z to +Y, those bound only to the root joint (0, 1) keep it."""
    path = tmp_path / "textured.usda"
    path.write_text(SKINNED.replace('        uniform token subdivisionScheme = "none"\n', '''        uniform token subdivisionScheme = "none"
        texCoord2f[] primvars:st = [(0, 0), (1, 0), (0, 0.5), (1, 0.5), (0, 1), (1, 1)] (interpolation = "vertex")
'''))
    loaded = engine.load(str(path))
    read = []
    for time in (10.0, 0.0):  # the first carries the tangents over to a pose already written
        loaded.gpu.sync(loaded.stage.evaluate(time))
        geometry = loaded.gpu.geometries["/Root/Arm"]
        read.append(np.frombuffer(geometry.tangent_buffer(engine.ctx).read(), np.float32).reshape(-1, 4))
    engine.evict(str(path))
    bent, rest = read
    np.testing.assert_allclose(rest[:, :3], np.tile([1.0, 0.0, 0.0], (6, 1)), atol=NORMAL_TOLERANCE)
    np.testing.assert_allclose(bent[[0, 1], :3], [[1.0, 0.0, 0.0]] * 2, atol=NORMAL_TOLERANCE)
    np.testing.assert_allclose(bent[[4, 5], :3], [[0.0, 1.0, 0.0]] * 2, atol=NORMAL_TOLERANCE)
    np.testing.assert_array_equal(bent[:, 3], rest[:, 3])


def test_influences_that_do_not_fit_the_points_draw_the_authored_points_with_a_warning(tmp_path):
    path = tmp_path / "short.usda"
    path.write_text(SKINNED.replace("jointIndices = [0, 0, 0, 0, 0, 1, 0, 1, 1, 0, 1, 0]", "jointIndices = [0, 0, 0, 0, 0, 1, 0, 1, 1, 0]")
                    .replace("jointWeights = [1, 0, 1, 0, 0.5, 0.5, 0.5, 0.5, 1, 0, 1, 0]", "jointWeights = [1, 0, 1, 0, 0.5, 0.5, 0.5, 0.5, 1, 0]"))
    scene = open_scene(str(path))
    frame = scene.evaluate(10.0)
    assert [(w.prim, w.feature) for w in scene.warnings] == [("/Root/Arm", "skinning")]
    assert "do not fit its 6 points" in scene.warnings[0].detail
    assert frame.poses == {} and frame.geometries["/Root/Arm"].skin is None
    np.testing.assert_allclose(frame.geometries["/Root/Arm"].positions[4], (0.0, 2.0, 0.0))
