"""UsdSkel (SPEC §2): a skinned mesh deforms with its SkelAnimation by linear blend skinning, as
UsdSkel's own SkinningQuery.ComputeSkinnedPoints computes it, blend shapes included."""

from __future__ import annotations

import numpy as np
from pxr import Gf, Usd, UsdGeom, UsdSkel

from renderer.scene import open_scene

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


def usdskel_points(path: str, time: float) -> np.ndarray:
    """UsdSkel's own result, in the mesh's space: blend shapes, then ComputeSkinnedPoints (skel space)."""
    stage = Usd.Stage.Open(path)
    code = Usd.TimeCode(time)
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetPrimAtPath("/Root"))
    cache.Populate(root, Usd.PrimDefaultPredicate)
    (binding,) = cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate)
    skel = cache.GetSkelQuery(binding.GetSkeleton())
    (skinning,) = binding.GetSkinningTargets()
    points = UsdGeom.Mesh(skinning.GetPrim()).GetPointsAttr().Get(code)
    weights = skel.GetAnimQuery().ComputeBlendShapeWeights(code)
    points[3] += Gf.Vec3f(0, 0.5 * float(weights[0]), 0)
    assert skinning.ComputeSkinnedPoints(skel.ComputeSkinningTransforms(code), points, code)  # in place
    to_mesh = (UsdGeom.Xformable(skel.GetPrim()).ComputeLocalToWorldTransform(code)
               * UsdGeom.Xformable(skinning.GetPrim()).ComputeLocalToWorldTransform(code).GetInverse())
    return np.array([to_mesh.Transform(p) for p in points], np.float64)


def test_a_skinned_vertex_follows_usdskel_at_two_times(tmp_path):
    path = tmp_path / "skinned.usda"
    path.write_text(SKINNED)
    scene = open_scene(str(path))
    assert not [w for w in scene.warnings if w.feature == "skinning"]
    for time in (0.0, 10.0):
        geometry = scene.evaluate(time).geometries["/Root/Arm"]
        np.testing.assert_allclose(geometry.positions, usdskel_points(str(path), time), atol=1e-5)
    # by hand at time 10: the tip (0, 2, 0) turns 90° about the joint at (0, 1, 0) -> (-1, 1, 0)
    np.testing.assert_allclose(geometry.positions[4], (-1.0, 1.0, 0.0), atol=1e-5)
    # point 3 (0.2, 1, 0) lifted to (0.2, 1.5, 0): half of it stays (joint a), half turns about (0, 1, 0)
    lifted = np.array([0.2, 1.5, 0.0])
    turned = np.array([1.0 - lifted[1], 1.0 + lifted[0], 0.0])
    np.testing.assert_allclose(geometry.positions[3], 0.5 * lifted + 0.5 * turned, atol=1e-5)
