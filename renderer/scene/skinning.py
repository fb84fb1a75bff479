"""UsdSkel: a skinned mesh's points at a time code, by linear blend skinning in numpy.

UsdSkel (usd-core) gives the joint skinning transforms, influences and geomBindTransform; the
blend (blend shapes, then LBS) is vectorised here, once per mesh and time. Skinned points lie in
the skeleton's space; they are returned in the mesh's own space so that the mesh's transform
still places them: p_mesh = p_skel · SkelToWorld · MeshToWorld⁻¹ (USD's row vectors).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pxr import Usd, UsdGeom, UsdSkel

from .types import Warnings

TRAVERSAL = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)


@dataclass
class Skin:
    """One skinned mesh: UsdSkel's queries for it and its skeleton."""

    mesh: Usd.Prim
    skinning: UsdSkel.SkinningQuery
    skeleton: UsdSkel.SkeletonQuery

    def points(self, points: np.ndarray, time: Usd.TimeCode, warnings: Warnings) -> np.ndarray:
        """(P, 3) float64 rest points -> the skinned points at `time`, in the mesh's space."""
        points = self._blend_shapes(points, time, warnings)
        skinned = self._lbs(points, time, warnings)
        skel_world = np.array(UsdGeom.Xformable(self.skeleton.GetPrim()).ComputeLocalToWorldTransform(time), np.float64)
        mesh_world = np.array(UsdGeom.Xformable(self.mesh).ComputeLocalToWorldTransform(time), np.float64)
        to_mesh = skel_world @ np.linalg.inv(mesh_world)
        return skinned @ to_mesh[:3, :3] + to_mesh[3, :3]

    def joint_transforms(self, time: Usd.TimeCode) -> np.ndarray:
        """(J, 4, 4) row-vector skinning transforms (joint bind⁻¹ · joint skel-space) in the mesh's
        joint order; a joint the skeleton lacks stays identity (UsdSkel's mapper does the same)."""
        xforms = np.array(self.skeleton.ComputeSkinningTransforms(time), np.float64).reshape(-1, 4, 4)
        order = self.skinning.GetJointOrder()
        if order is None:
            return xforms
        skel_index = {str(name): i for i, name in enumerate(self.skeleton.GetJointOrder())}
        out = np.tile(np.eye(4), (len(order), 1, 1))
        mapped = np.array([skel_index.get(str(name), -1) for name in order])
        out[mapped >= 0] = xforms[mapped[mapped >= 0]]
        return out

    def _lbs(self, points: np.ndarray, time: Usd.TimeCode, warnings: Warnings) -> np.ndarray:
        """p_skel = Σ_k w_k · ([p, 1] · G · X_{j_k}), G the geomBindTransform, X the skinning transforms."""
        if self.skinning.GetSkinningMethod() != UsdSkel.Tokens.classicLinear:
            warnings.add(self.mesh.GetPath(), "skinning",
                         f"skinningMethod {self.skinning.GetSkinningMethod()} approximated by classicLinear")
        xforms = self.joint_transforms(time)
        bind = np.array(self.skinning.GetGeomBindTransform(time), np.float64)
        indices, weights = self.skinning.ComputeJointInfluences(time)
        k = self.skinning.GetNumInfluencesPerComponent()
        indices = np.clip(np.asarray(indices, np.int64).reshape(-1, k), 0, len(xforms) - 1)
        weights = np.asarray(weights, np.float64).reshape(-1, k)
        blended = np.einsum("pk,pkij->pij", weights, xforms[indices])  # (P or 1, 4, 4)
        homogeneous = np.concatenate([points, np.ones((len(points), 1))], axis=1) @ bind
        if self.skinning.IsRigidlyDeformed():
            return (homogeneous @ blended[0])[:, :3]
        if len(blended) != len(points):
            warnings.add(self.mesh.GetPath(), "skinning",
                         f"{len(blended)} joint influences for {len(points)} points; the authored points are drawn")
            return homogeneous[:, :3]
        return np.einsum("pi,pij->pj", homogeneous, blended)[:, :3]

    def _blend_shapes(self, points: np.ndarray, time: Usd.TimeCode, warnings: Warnings) -> np.ndarray:
        """p += Σ_b w_b · offsets_b (at pointIndices_b where authored), weights from the
        SkelAnimation's blendShapeWeights; inbetween shapes are not interpolated."""
        anim = self.skeleton.GetAnimQuery()
        if not self.skinning.HasBlendShapes() or not anim:
            return points
        anim_weights = dict(zip(map(str, anim.GetBlendShapeOrder()), anim.ComputeBlendShapeWeights(time)))
        targets = UsdSkel.BindingAPI(self.mesh).GetBlendShapeTargetsRel().GetForwardedTargets()
        points = points.copy()
        for name, target in zip(map(str, self.skinning.GetBlendShapeOrder()), targets):
            shape = UsdSkel.BlendShape.Get(self.mesh.GetStage(), target)
            weight = anim_weights.get(name, 0.0)
            if not shape or weight == 0.0:
                continue
            if shape.GetInbetweens():
                warnings.add(self.mesh.GetPath(), "skinning", f"inbetweens of blend shape {name} are not interpolated")
            offsets = np.asarray(shape.GetOffsetsAttr().Get() or [], np.float64).reshape(-1, 3)
            where = shape.GetPointIndicesAttr().Get()
            where = np.arange(len(offsets)) if where is None or len(where) == 0 else np.asarray(where, np.int64)
            if len(where) != len(offsets) or (where.size and where.max() >= len(points)):
                warnings.add(self.mesh.GetPath(), "skinning", f"blend shape {name} does not fit the points; ignored")
                continue
            np.add.at(points, where, weight * offsets)
        return points


class SkinFinder:
    """Skinned meshes of a stage, found through UsdSkel.Cache once per SkelRoot."""

    def __init__(self) -> None:
        self._cache = UsdSkel.Cache()
        self._skins: dict[str, Skin] = {}
        self._roots: set[str] = set()

    def find(self, mesh: Usd.Prim) -> Skin | None:
        root = UsdSkel.Root.Find(mesh)
        if not root:
            return None
        key = str(root.GetPath())
        if key not in self._roots:
            self._roots.add(key)
            self._cache.Populate(root, TRAVERSAL)
            for binding in self._cache.ComputeSkelBindings(root, TRAVERSAL):
                skeleton = self._cache.GetSkelQuery(binding.GetSkeleton())
                for target in binding.GetSkinningTargets():
                    if target.HasJointInfluences() or target.HasBlendShapes():
                        self._skins[str(target.GetPrim().GetPath())] = Skin(target.GetPrim(), target, skeleton)
        return self._skins.get(str(mesh.GetPath()))
