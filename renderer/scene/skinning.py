"""UsdSkel: what a skinned mesh uploads once (SkinBinding) and what it uploads at each time
(SkinPose); gpu_skinning.py blends them on the GPU.

UsdSkel (usd-core) gives the joint skinning transforms, influences, blend shapes and
geomBindTransform. Skinned points lie in the skeleton's space; SkinPose.skel_to_mesh brings them
into the mesh's own space so that the mesh's transform still places them:
p_mesh = p_skel · SkelToWorld · MeshToWorld⁻¹ (USD's row vectors). A refined mesh (catmullClark or
loop) is refined after skinning, so its points are skinned here, in numpy (`points`), each time.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pxr import Usd, UsdGeom, UsdSkel

from .types import SkinBinding, SkinPose, Warnings
from .xform import box_corners

TRAVERSAL = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
F32 = np.float32


@dataclass
class _Extent:
    """What conservative bounds of the skinned points need, from the rest points and influences."""

    joints: np.ndarray  # (U,) the joints some point weighs (weight not 0)
    joint_min: np.ndarray  # (U, 3) the box of the rest points that weigh each of them
    joint_max: np.ndarray
    shape_min: np.ndarray  # (B, 3) each blend shape's offsets' box, 0 included (points it leaves)
    shape_max: np.ndarray
    sums: np.ndarray  # (S, 2) the distinct (Σ positive, Σ |negative|) weights of a point


@dataclass
class Skin:
    """One skinned mesh: UsdSkel's queries for it and its skeleton."""

    mesh: Usd.Prim
    skinning: UsdSkel.SkinningQuery
    skeleton: UsdSkel.SkeletonQuery
    _extent: _Extent | None = field(default=None, repr=False)

    def bind(self, points: np.ndarray, time: Usd.TimeCode, warnings: Warnings) -> SkinBinding | None:
        """The binding of (P, 3) rest points, `vertex_points` and `point_triangles` left for the
        caller (mesh.py) to fill; None, with a warning, where the influences do not fit the points
        (the authored points are drawn)."""
        if self.skinning.GetSkinningMethod() != UsdSkel.Tokens.classicLinear:
            warnings.add(self.mesh.GetPath(), "skinning",
                         f"skinningMethod {self.skinning.GetSkinningMethod()} approximated by classicLinear")
        count = len(points)
        if self.skinning.HasJointInfluences():
            influences = self.skinning.ComputeVaryingJointInfluences(count, time)
            if not influences:
                warnings.add(self.mesh.GetPath(), "skinning",
                             f"joint influences do not fit its {count} points; the authored points are drawn")
                return None
            k = self.skinning.GetNumInfluencesPerComponent()
            indices = np.clip(np.asarray(influences[0], np.int64).reshape(count, k), 0, len(self.joint_transforms(time)) - 1)
            weights = np.asarray(influences[1], np.float64).reshape(count, k)
        else:  # blend shapes alone: one identity joint (pose)
            indices, weights = np.zeros((count, 1), np.int64), np.ones((count, 1))
        starts, offsets, shape_index, shape_min, shape_max = self._blend_shapes(count, warnings)
        signed = np.stack([np.where(weights > 0, weights, 0).sum(1), np.where(weights < 0, -weights, 0).sum(1)], axis=1)
        point, influence = np.nonzero(weights)
        joints, slot = np.unique(indices[point, influence], return_inverse=True)
        joint_min, joint_max = np.full((len(joints), 3), np.inf), np.full((len(joints), 3), -np.inf)
        np.minimum.at(joint_min, slot, points[point])
        np.maximum.at(joint_max, slot, points[point])
        self._extent = _Extent(joints, joint_min, joint_max, shape_min, shape_max, np.unique(signed, axis=0))
        empty = np.zeros(0, np.int32)
        return SkinBinding(rest_points=points.astype(F32), joint_indices=indices.astype(np.int32),
                           joint_weights=weights.astype(F32), shape_starts=starts, shape_offsets=offsets,
                           shape_index=shape_index, point_triangles=empty.reshape(0, 3), vertex_points=empty,
                           authored_normals=False)

    def pose(self, time: Usd.TimeCode) -> SkinPose:
        """The transforms and blend-shape weights at `time` (after `bind`), with conservative bounds."""
        assert self._extent is not None, "bind before pose"
        if self.skinning.HasJointInfluences():
            bind = np.array(self.skinning.GetGeomBindTransform(time), np.float64)
            joints = bind @ self.joint_transforms(time)
            skel_world = np.array(UsdGeom.Xformable(self.skeleton.GetPrim()).ComputeLocalToWorldTransform(time), np.float64)
            mesh_world = np.array(UsdGeom.Xformable(self.mesh).ComputeLocalToWorldTransform(time), np.float64)
            to_mesh = skel_world @ np.linalg.inv(mesh_world)
        else:
            joints, to_mesh = np.eye(4)[None], np.eye(4)
        weights = self._shape_weights(time)
        lo, hi = self._bounds(joints, to_mesh, weights)
        return SkinPose(joints=joints.astype(F32), joint_normals=inverse_transposes(joints[:, :3, :3]).astype(F32),
                        skel_to_mesh=to_mesh.astype(F32), mesh_normal=inverse_transposes(to_mesh[None, :3, :3])[0].astype(F32),
                        shape_weights=weights.astype(F32), bounds_min=lo.astype(F32), bounds_max=hi.astype(F32))

    def points(self, points: np.ndarray, time: Usd.TimeCode, warnings: Warnings) -> np.ndarray:
        """(P, 3) float64 rest points -> the skinned points at `time`, in the mesh's space, in numpy
        (for meshes refined after skinning): SkinPose's formula."""
        binding = self.bind(points, time, warnings)
        if binding is None:
            return points
        pose = self.pose(time)
        blended = points.copy()
        point_of = np.repeat(np.arange(len(points)), np.diff(binding.shape_starts))
        np.add.at(blended, point_of, pose.shape_weights[binding.shape_index, None].astype(np.float64) * binding.shape_offsets)
        homogeneous = np.concatenate([blended, np.ones((len(points), 1))], axis=1)
        joints = pose.joints.astype(np.float64)
        skel = np.einsum("pk,pi,pkij->pj", binding.joint_weights.astype(np.float64), homogeneous,
                         joints[binding.joint_indices])[:, :3]
        to_mesh = pose.skel_to_mesh.astype(np.float64)
        return skel @ to_mesh[:3, :3] + to_mesh[3, :3]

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

    def _blend_shapes(self, count: int, warnings: Warnings):
        """The blend shapes' offsets grouped by point: (P + 1,) starts, (E, 3) offsets, (E,) shape
        index in the mesh's blendShapes order; and each shape's (B, 3) offset box. Inbetween shapes
        are not interpolated; normalOffsets are not applied."""
        names = self._shape_names()
        targets = UsdSkel.BindingAPI(self.mesh).GetBlendShapeTargetsRel().GetForwardedTargets() if names else []
        points, offsets, shapes = [np.zeros(0, np.int64)], [np.zeros((0, 3))], [np.zeros(0, np.int64)]
        shape_min, shape_max = np.zeros((len(names), 3)), np.zeros((len(names), 3))
        for b, (name, target) in enumerate(zip(names, targets)):
            shape = UsdSkel.BlendShape.Get(self.mesh.GetStage(), target)
            if not shape:
                continue
            if shape.GetInbetweens():
                warnings.add(self.mesh.GetPath(), "skinning", f"inbetweens of blend shape {name} are not interpolated")
            if len(shape.GetNormalOffsetsAttr().Get() or []):
                warnings.add(self.mesh.GetPath(), "skinning", f"normalOffsets of blend shape {name} are not applied")
            values = np.asarray(shape.GetOffsetsAttr().Get() or [], np.float64).reshape(-1, 3)
            where = shape.GetPointIndicesAttr().Get()
            where = np.arange(len(values)) if where is None or len(where) == 0 else np.asarray(where, np.int64)
            if len(where) != len(values) or (where.size and (where.max() >= count or where.min() < 0)):
                warnings.add(self.mesh.GetPath(), "skinning", f"blend shape {name} does not fit the points; ignored")
                continue
            points.append(where)
            offsets.append(values)
            shapes.append(np.full(len(where), b))
            if len(values):
                shape_min[b], shape_max[b] = np.minimum(values.min(axis=0), 0), np.maximum(values.max(axis=0), 0)
        point, offset, shape = np.concatenate(points), np.concatenate(offsets), np.concatenate(shapes)
        order = np.argsort(point, kind="stable")
        starts = np.concatenate([[0], np.cumsum(np.bincount(point, minlength=count))]).astype(np.int32)
        return starts, offset[order].astype(F32), shape[order].astype(np.int32), shape_min, shape_max

    def _shape_names(self) -> list[str]:
        """The mesh's blend shapes (skel:blendShapes), in its order."""
        return list(map(str, self.skinning.GetBlendShapeOrder() or [])) if self.skinning.HasBlendShapes() else []

    def _shape_weights(self, time: Usd.TimeCode) -> np.ndarray:
        """(B,) the SkelAnimation's weight of each of the mesh's blend shapes (0 where it has none)."""
        names = self._shape_names()
        anim = self.skeleton.GetAnimQuery()
        if not names or not anim:
            return np.zeros(len(names))
        anim_weights = dict(zip(map(str, anim.GetBlendShapeOrder()), anim.ComputeBlendShapeWeights(time)))
        return np.array([anim_weights.get(name, 0.0) for name in names], np.float64)

    def _bounds(self, joints: np.ndarray, to_mesh: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mesh-space bounds of every point the pose can give. A blended point lies in its rest
        point's box grown by g = Σ_b v_b·(shape b's box); each q_k = [p, 1]·joints[j_k] in the box
        [L, U] of joint j's points' boxes, so grown, moved by j, over the weighed joints j; then
        Σ_k w_k q_k, with Σ w⁺ = s and Σ |w⁻| = n, lies in [s L − n U, s U − n L]."""
        e = self._extent
        assert e is not None
        grow_lo = np.minimum(weights[:, None] * e.shape_min, weights[:, None] * e.shape_max).sum(axis=0)
        grow_hi = np.maximum(weights[:, None] * e.shape_min, weights[:, None] * e.shape_max).sum(axis=0)
        corners = box_corners(e.joint_min + grow_lo, e.joint_max + grow_hi)  # (U, 8, 3)
        moved = np.einsum("jci,jik->jck", np.concatenate([corners, np.ones(corners.shape[:2] + (1,))], axis=2),
                          joints[e.joints])[..., :3]
        low, high = (moved.min(axis=(0, 1)), moved.max(axis=(0, 1))) if moved.size else (np.zeros(3), np.zeros(3))
        s, n = e.sums[:, :1], e.sums[:, 1:]
        lo, hi = (s * low - n * high).min(axis=0), (s * high - n * low).max(axis=0)
        mesh_corners = box_corners(lo, hi) @ to_mesh[:3, :3] + to_mesh[3, :3]
        return mesh_corners.min(axis=0), mesh_corners.max(axis=0)


def inverse_transposes(matrices: np.ndarray) -> np.ndarray:
    """(N, 3, 3) (A⁻¹)ᵀ of each A: what carries normals as row vectors (n · (A⁻¹)ᵀ) where p · A
    carries points; a singular A gives zeros (its normals then fall back, gpu_skinning.py)."""
    singular = np.abs(np.linalg.det(matrices)) < 1e-30
    safe = np.where(singular[:, None, None], np.eye(3), matrices)
    return np.where(singular[:, None, None], 0.0, np.linalg.inv(safe).transpose(0, 2, 1))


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
