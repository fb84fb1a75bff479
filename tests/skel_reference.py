"""UsdSkel's own results for a skinned mesh, to test against: blend shapes (BlendShapeQuery),
points (SkinningQuery.ComputeSkinnedPoints) and authored normals (SkinNormalsLBS), in the mesh's
own space; and stages with them baked in as plain points and normals."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pxr import Gf, Usd, UsdGeom, UsdSkel, Vt


def skinning_targets(stage: Usd.Stage):
    """(skeleton query, skinning query) of every skinned mesh of the stage."""
    cache = UsdSkel.Cache()
    for prim in stage.Traverse():
        if prim.IsA(UsdSkel.Root):
            cache.Populate(UsdSkel.Root(prim), Usd.PrimDefaultPredicate)
            for binding in cache.ComputeSkelBindings(UsdSkel.Root(prim), Usd.PrimDefaultPredicate):
                skeleton = cache.GetSkelQuery(binding.GetSkeleton())
                for target in binding.GetSkinningTargets():
                    yield skeleton, target


def upper3(matrix: Gf.Matrix4d) -> Gf.Matrix3d:
    return Gf.Matrix3d(*[matrix[i][j] for i in range(3) for j in range(3)])


def usdskel_pose(skeleton, skinning, time: float) -> tuple[np.ndarray, np.ndarray | None]:
    """(P, 3) skinned points and (N, 3) unit skinned normals (None where the mesh authors none;
    vertex interpolation only) in the mesh's space at `time`."""
    code = Usd.TimeCode(time)
    mesh = UsdGeom.Mesh(skinning.GetPrim())
    points = mesh.GetPointsAttr().Get(code)
    anim = skeleton.GetAnimQuery()
    if skinning.HasBlendShapes() and anim:
        shapes = UsdSkel.BlendShapeQuery(UsdSkel.BindingAPI(mesh.GetPrim()))
        mapper = skinning.GetBlendShapeMapper()
        weights = anim.ComputeBlendShapeWeights(code)
        weights = mapper.Remap(weights) if mapper and not mapper.IsNull() else weights
        sub_weights, shape_indices, sub_indices = shapes.ComputeSubShapeWeights(weights)
        assert shapes.ComputeDeformedPoints(sub_weights, shape_indices, sub_indices, shapes.ComputeBlendShapePointIndices(),
                                            shapes.ComputeSubShapePointOffsets(), points)
    xforms = skeleton.ComputeSkinningTransforms(code)
    assert skinning.ComputeSkinnedPoints(xforms, points, code)  # in place, skeleton space
    to_mesh = (UsdGeom.Xformable(skeleton.GetPrim()).ComputeLocalToWorldTransform(code)
               * mesh.ComputeLocalToWorldTransform(code).GetInverse())
    skinned = np.array([to_mesh.Transform(p) for p in points], np.float64)
    primvar = UsdGeom.PrimvarsAPI(mesh.GetPrim()).GetPrimvar("normals")
    if not primvar or not primvar.HasAuthoredValue():
        return skinned, None
    normals = primvar.Get(code)
    indices, weights = skinning.ComputeVaryingJointInfluences(len(points), code)
    bind = upper3(skinning.GetGeomBindTransform(code).GetInverse().GetTranspose())
    joints = Vt.Matrix3dArray([upper3(x.GetInverse().GetTranspose()) for x in xforms])
    assert UsdSkel.SkinNormalsLBS(bind, joints, indices, weights, skinning.GetNumInfluencesPerComponent(), normals)
    normals = np.array(normals, np.float64) @ np.array(upper3(to_mesh.GetInverse().GetTranspose()))
    return skinned, normals / np.linalg.norm(normals, axis=1, keepdims=True)


def flattened_copy(source: str, path: Path, edit=None) -> Path:
    """The stage flattened into one layer at `path`, `edit(stage)` applied first."""
    stage = Usd.Stage.Open(Usd.Stage.Open(source).Flatten())
    if edit is not None:
        edit(stage)
    stage.GetRootLayer().Export(str(path))
    return path


def bake(stage: Usd.Stage, time: float) -> None:
    """The stage's skinned meshes as plain meshes posed at `time` with UsdSkel's points and
    normals (its SkelRoots become Xforms)."""
    posed = [(skinning.GetPrim().GetPath(), *usdskel_pose(skeleton, skinning, time))
             for skeleton, skinning in skinning_targets(stage)]
    for prim in list(stage.Traverse()):
        if prim.IsA(UsdSkel.Root):
            prim.SetTypeName("Xform")
    for path, points, normals in posed:
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath(path))
        mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(points.astype(np.float32)))
        if normals is not None:
            UsdGeom.PrimvarsAPI(mesh.GetPrim()).GetPrimvar("normals").Set(Vt.Vec3fArray.FromNumpy(normals.astype(np.float32)))
        mesh.GetPrim().RemoveAPI(UsdSkel.BindingAPI)
