"""Meshes that UsdSkel skins, read as the points it would draw: a character's body as a
deforming collider is most often a skinned mesh (its ``points`` the bind pose, a Skeleton and
its SkelAnimation moving them, blend shapes on top), as Maya, Houdini and Blender export one."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class SkinnedMesh:
    """A mesh prim that UsdSkel skins: its skinning query, its skeleton's query and prim."""

    prim: object
    skinning: object  # UsdSkel.SkinningQuery
    skeleton: object  # UsdSkel.SkeletonQuery
    skeleton_prim: object

    def local_points(self, rest_points, times, world_from_local: np.ndarray) -> np.ndarray:
        """The skinned points (len(times), n, 3) at each of ``times``, in the mesh's own space
        [stage units], from its ``rest_points`` (its authored points): its blend shapes at their
        animated weights added (``_BlendShapes``), skinned into the skeleton's space,
        carried to world by the skeleton's transform, and back into the mesh's space by the
        inverse of its ``world_from_local`` (K, 4, 4, row-vector convention) at those times, as
        UsdSkel's BakeSkinning writes them."""
        from pxr import Usd, UsdGeom, Vt

        skeleton_xform = UsdGeom.Xformable(self.skeleton_prim)
        shapes = _BlendShapes(self) if self.skinning.HasBlendShapes() else None
        frames = []
        for time, mesh_world in zip(times, world_from_local):
            code = Usd.TimeCode(float(time))
            points = Vt.Vec3fArray.FromNumpy(np.asarray(rest_points, dtype=np.float32))
            if shapes is not None:
                shapes.add_to(points, code)
            transforms = self.skeleton.ComputeSkinningTransforms(code)
            if not self.skinning.ComputeSkinnedPoints(transforms, points, code):
                raise ValueError(f"UsdSkel could not skin its points at time {time:g}")
            skeleton_world = np.array(skeleton_xform.ComputeLocalToWorldTransform(code), dtype=np.float64)
            to_local = skeleton_world @ np.linalg.inv(mesh_world)  # row vectors: skeleton -> world -> mesh
            skinned = np.asarray(points, dtype=np.float64)
            frames.append(skinned @ to_local[:3, :3] + to_local[3, :3])
        return np.stack(frames)


class _BlendShapes:
    """A skinned mesh's blend shapes (UsdSkel BlendShape prims its binding names, in-betweens
    included), added to its points at the weights its SkelAnimation gives them."""

    def __init__(self, mesh: SkinnedMesh):
        from pxr import UsdSkel

        self.query = UsdSkel.BlendShapeQuery(UsdSkel.BindingAPI(mesh.prim))
        self.point_indices = self.query.ComputeBlendShapePointIndices()
        self.offsets = self.query.ComputeSubShapePointOffsets()
        self.animation = mesh.skeleton.GetAnimQuery()
        self.mapper = mesh.skinning.GetBlendShapeMapper()  # the animation's shapes to the mesh's

    def add_to(self, points, time) -> None:
        """Add the shapes to ``points`` (a Vt.Vec3fArray, in place) at their weights at ``time``."""
        if not self.animation or self.mapper is None or self.mapper.IsNull():
            return  # nothing animates the mesh's shapes: they stay at weight 0
        weights = self.animation.ComputeBlendShapeWeights(time)
        if not self.mapper.IsIdentity():
            weights = self.mapper.Remap(weights)
        sub_weights, shape_indices, sub_indices = self.query.ComputeSubShapeWeights(weights)
        self.query.ComputeDeformedPoints(sub_weights, shape_indices, sub_indices, self.point_indices, self.offsets,
                                         points)


def skinned_mesh(prim) -> SkinnedMesh | None:
    """The UsdSkel skinning of a mesh prim (SkelBindingAPI with joint influences, under a
    SkelRoot, bound to a Skeleton), or None where UsdSkel does not skin it."""
    from pxr import Usd, UsdSkel

    if not prim.HasAPI(UsdSkel.BindingAPI):
        return None
    root = UsdSkel.Root.Find(prim)
    skeleton = UsdSkel.BindingAPI(prim).GetInheritedSkeleton()
    if not root or not skeleton:
        return None
    cache = UsdSkel.Cache()
    cache.Populate(root, Usd.TraverseInstanceProxies())
    skinning = cache.GetSkinningQuery(prim)
    skeleton_query = cache.GetSkelQuery(skeleton)
    if not skinning or not skinning.HasJointInfluences() or not skeleton_query:
        return None
    return SkinnedMesh(prim, skinning, skeleton_query, skeleton.GetPrim())
