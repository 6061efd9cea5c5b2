"""Shared fixtures: small stages written to a temporary folder, and the CLI."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import usdcloth  # noqa: F401  (registers the schema before any stage opens)
from pxr import Gf, Sdf, Usd, UsdGeom

from usdcloth.polygons import triangulate
from usdcloth.scene import Collider, ColliderShape
from usdcloth.shapes import quad_grid

REPO_ROOT = Path(__file__).resolve().parent.parent
SAMPLES = REPO_ROOT / "samples"


def new_stage(path: Path, *, meters_per_unit: float = 1.0, up_axis: str = "Y", frames=(1, 24), fps: float = 24):
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageMetersPerUnit(stage, meters_per_unit)
    UsdGeom.SetStageUpAxis(stage, up_axis)
    if frames is not None:
        stage.SetStartTimeCode(frames[0])
        stage.SetEndTimeCode(frames[1])
    stage.SetTimeCodesPerSecond(fps)
    return stage


def add_mesh(stage, path: str, points, counts, indices, *, cloth: bool = True, **cloth_attributes):
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr([Gf.Vec3f(*map(float, p)) for p in points])
    mesh.CreateFaceVertexCountsAttr([int(c) for c in counts])
    mesh.CreateFaceVertexIndicesAttr([int(i) for i in indices])
    if cloth:
        mesh.GetPrim().ApplyAPI("ClothAPI")
        for name, value in cloth_attributes.items():
            mesh.GetPrim().GetAttribute(f"cloth:{name}").Set(value)
    return mesh


def add_instance(stage, path: str, asset: str, translate=(0.0, 0.0, 0.0), scale=None):
    """An Xform at ``path`` moved by ``translate`` (and scaled by ``scale``), referencing the
    asset file ``asset`` (its default prim) as an instanceable reference, as a set's props are."""
    placed = UsdGeom.Xform.Define(stage, path)
    placed.AddTranslateOp().Set(Gf.Vec3d(*map(float, translate)))
    if scale is not None:
        placed.AddScaleOp().Set(Gf.Vec3f(*map(float, scale)))
    placed.GetPrim().GetReferences().AddReference(asset)
    placed.GetPrim().SetInstanceable(True)
    return placed


def add_grid_cloth(stage, path: str = "/Cloth", columns: int = 6, rows: int = 6, size: float = 1.0, **attributes):
    points, counts, indices = quad_grid(columns, rows, size, size)
    return add_mesh(stage, path, points, counts, indices, **attributes)


def add_skinned_mesh(stage, root: str, points, counts, indices, *, joint_translations, joint_rotations,
                     root_translate=(0.0, 0.0, 0.0)):
    """A UsdSkel character at ``root`` (a SkelRoot moved by ``root_translate``): a Skeleton of two
    joints, "hip" at the origin and "hip/arm" 1 up it, a SkelAnimation setting the arm's
    translation and rotation at each time of ``joint_translations`` / ``joint_rotations``
    ({time: (x, y, z)}, {time: degrees about +z}), and a Mesh of ``points`` etc. bound rigidly
    (constant weights) to the arm, its geomBindTransform the identity: its points are the bind
    pose, and UsdSkel carries them with the arm. Returns the mesh."""
    from pxr import UsdSkel, Vt

    skel_root = UsdSkel.Root.Define(stage, root)
    UsdGeom.Xformable(skel_root).AddTranslateOp().Set(Gf.Vec3d(*map(float, root_translate)))
    skeleton = UsdSkel.Skeleton.Define(stage, f"{root}/Skeleton")
    skeleton.CreateJointsAttr(["hip", "hip/arm"])
    arm_rest = Gf.Matrix4d().SetTranslate(Gf.Vec3d(0.0, 1.0, 0.0))
    skeleton.CreateBindTransformsAttr([Gf.Matrix4d(1.0), arm_rest])  # joints in skeleton space
    skeleton.CreateRestTransformsAttr([Gf.Matrix4d(1.0), arm_rest])  # each in its parent's space
    animation = UsdSkel.Animation.Define(stage, f"{root}/Skeleton/Animation")
    animation.CreateJointsAttr(["hip", "hip/arm"])
    animation.CreateScalesAttr().Set(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1), Gf.Vec3h(1, 1, 1)]))
    translations = animation.CreateTranslationsAttr()
    for time, offset in joint_translations.items():
        translations.Set(Vt.Vec3fArray([Gf.Vec3f(0, 0, 0), Gf.Vec3f(*map(float, offset))]), time)
    rotations = animation.CreateRotationsAttr()
    for time, degrees in joint_rotations.items():
        quat = Gf.Quatf(Gf.Rotation(Gf.Vec3d(0, 0, 1), float(degrees)).GetQuat())
        rotations.Set(Vt.QuatfArray([Gf.Quatf(1, 0, 0, 0), quat]), time)
    UsdSkel.BindingAPI.Apply(skeleton.GetPrim()).CreateAnimationSourceRel().SetTargets([animation.GetPath()])
    mesh = add_mesh(stage, f"{root}/Body", points, counts, indices, cloth=False)
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skeleton.GetPath()])
    binding.CreateJointIndicesPrimvar(constant=True, elementSize=1).Set([1])
    binding.CreateJointWeightsPrimvar(constant=True, elementSize=1).Set([1.0])
    binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1.0))
    return mesh


def skinned_platform_stage(path: Path) -> Path:
    """A 2 m platform skinned to the arm joint (``add_skinned_mesh``), which rises 0.3 m from 1 m
    over frames 1 to 24, and a 0.5 m cloth of 6 x 6 points lying 5 cm above it."""
    stage = new_stage(path, frames=(1, 24))
    points, counts, indices = quad_grid(3, 3, 2.0, 2.0)
    platform = add_skinned_mesh(stage, "/Character", np.asarray(points) @ [[1, 0, 0], [0, 0, -1], [0, 1, 0]]
                                + [0, 1, 0], counts, indices, joint_translations={1: (0, 1, 0), 24: (0, 1.3, 0)},
                                joint_rotations={1: 0.0})
    platform.GetPrim().ApplyAPI("ClothColliderAPI")
    cloth = add_grid_cloth(stage, "/Cloth", 6, 6, size=0.5)
    cloth.AddTranslateOp().Set(Gf.Vec3d(0.0, 1.05, 0.0))
    cloth.AddRotateXOp().Set(-90.0)
    stage.GetRootLayer().Save()
    return path


def swinging_cloth_stage(path: Path):
    """A stage in cm, frames 5..15, with a 5 x 5 cloth 40 cm wide under a group moved up 1 m,
    turned 30 degrees about y and lying horizontal, pinned at two corners of one edge: it
    swings down from there. Returned unsaved, to add to."""
    stage = new_stage(path, meters_per_unit=0.01, frames=(5, 15))
    group = UsdGeom.Xform.Define(stage, "/World")
    group.AddTranslateOp().Set(Gf.Vec3d(0.0, 100.0, 0.0))
    cloth = add_grid_cloth(stage, "/World/Cloth", 5, 5, size=40.0, pinnedPoints=[0, 4])
    cloth.AddRotateYOp().Set(30.0)
    cloth.AddRotateXOp().Set(-90.0)
    return stage


def corrugated_roof_height(x):
    """The height [m] of a roof 0.25 m from ridge to ridge with 45-degree slopes, valleys at
    y = -0.0625 (x = -1, -0.75, ... 1) and ridges at +0.0625 halfway between (samples/roof.usda's
    too: samples/make_samples.py's ``corrugated_height``, which does not import the tests).
    Here, not in the package, so that an A/B script builds the same roof for every tree."""
    phase = np.mod(x + 1.0, 0.25) / 0.25
    return 0.0625 * (1.0 - 2.0 * np.abs(2.0 * phase - 1.0))


def corrugated_roof_stage(path, panels: bool = False, gap: float = 0.0, doubled: str = "",
                          prims: bool = False) -> str:
    """A stage (saved at ``path``, returned as a string) of an open 2 m roof of 16 x 16 quads,
    ``corrugated_roof_height``, with a 1 m 32 x 32 cloth 0.3 m above it, frames 1-12. With
    ``panels`` each slope is a panel of its own points, meeting the next at coincident ones or,
    each narrowed by ``gap`` [m] across, that far apart along x at every ridge and valley; with
    ``prims`` too, each panel a mesh prim of its own (/Roof/Panel0 .. 15), a collider each. With
    ``doubled`` "triangles" the roof is triangles, each followed by a reversed copy (made
    double-sided so); "quads", each quad followed by one."""
    stage = new_stage(path, frames=(1, 12))
    if panels:  # 16 slopes of 2 x 17 points, 16 quads each
        points, counts, indices = quad_grid(2, 17, 0.125 - gap, 2.0)
        points = np.concatenate([points + [-0.9375 + 0.125 * k, 0, 0] for k in range(16)])
        counts = np.tile(counts, 16)
        indices = np.concatenate([np.asarray(indices) + 34 * k for k in range(16)])
    else:
        points, counts, indices = quad_grid(17, 17, 2.0, 2.0)
    roof = points[:, [0, 2, 1]] * [1.0, 1.0, -1.0]  # the XZ plane, its normal up
    roof[:, 1] = corrugated_roof_height(roof[:, 0])
    if doubled:
        faces = np.asarray(indices).reshape(-1, 4)
        if doubled == "triangles":
            faces = np.concatenate([faces[:, [0, 1, 2]], faces[:, [0, 2, 3]]])
        indices = np.stack([faces, faces[:, ::-1]], axis=1).ravel()
        counts = np.full(2 * len(faces), faces.shape[1])
    parts = [("/Roof", roof, counts, indices)]
    if prims:  # 34 points and 16 quads a panel
        parts = [(f"/Roof/Panel{k}", roof[34 * k:34 * (k + 1)], counts[:16], np.asarray(indices[:64]))
                 for k in range(16)]
    for name, part_points, part_counts, part_indices in parts:
        panel = add_mesh(stage, name, part_points, part_counts, part_indices, cloth=False)
        panel.GetPrim().ApplyAPI("ClothColliderAPI")
        stage.GetPrimAtPath(name).GetAttribute("cloth:collider:friction").Set(0.4)
    cloth = add_grid_cloth(stage, "/Cloth", 32, 32, size=1.0, density=0.15)
    cloth.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.3, 0.0))
    cloth.AddRotateXOp().Set(-90.0)
    stage.GetRootLayer().Save()
    return str(path)


def folded_sheet(bend_gap: float = 0.0) -> Collider:
    """An open mesh collider (/Fold, no thickness or friction) folded into a U: arms at y = 0 and
    y = 4 mm from x = 1 (their free edges) to x = 0, the bend up x = 0, 1 m wide in z; one welded
    piece, or (``bend_gap`` [m] > 0) two panels, the lower arm with the bend up to y = 2 mm and the
    upper arm from ``bend_gap`` above it."""
    lower = [(1 - 0.1 * k, 0.0) for k in range(11)] + [(0.0, 0.002)]
    upper = [(0.0, 0.002 + bend_gap)] + [(0.1 * k, 0.004) for k in range(1, 11)]
    paths = [lower, upper] if bend_gap > 0.0 else [lower + upper[1:]]
    points, quads = [], []
    for path in paths:
        first = len(points)
        points += [[x, y, z] for x, y in path for z in np.linspace(-0.5, 0.5, 11)]
        quads += [[first + 11 * i + j, first + 11 * i + j + 1, first + 11 * (i + 1) + j + 1, first + 11 * (i + 1) + j]
                  for i in range(len(path) - 1) for j in range(10)]
    return Collider("/Fold", ColliderShape.MESH, np.eye(3), np.zeros(3), np.zeros(3), 0.0, 0.0,
                    mesh_points=np.array(points, dtype=float),
                    mesh_triangles=triangulate(np.full(len(quads), 4), np.ravel(quads)))


def cape_rig_stage(tmp_path: Path, *, target="/Rig/Shoulders", attached=range(90, 100), mirrored=False):
    """A 10 x 10 cape 50 cm wide (cm stage, frames 1..12) hung by ``attached`` (its top row) from
    ``target``, the shoulders of a rig that turns and hops: a capsule collider, moving poses and
    an attachment. Saved as tmp_path / "in.usda", which it returns."""
    stage = new_stage(tmp_path / "in.usda", meters_per_unit=0.01, frames=(1, 12))
    rig = UsdGeom.Xform.Define(stage, "/Rig")
    turn, hop = rig.AddRotateYOp(), rig.AddTranslateOp()
    if mirrored:  # a rig's mirrored side: its shoulders (a collider too) and the attachment with it
        rig.AddScaleOp().Set(Gf.Vec3f(-1.0, 1.0, 1.0))
    for time, angle, height in ((1, 0.0, 0.0), (6, 45.0, 30.0), (12, 90.0, 0.0)):
        turn.Set(angle, time)
        hop.Set(Gf.Vec3d(0.0, height, 0.0), time)
    shoulders = UsdGeom.Capsule.Define(stage, "/Rig/Shoulders")
    shoulders.CreateAxisAttr("X")
    shoulders.CreateRadiusAttr(8.0)
    shoulders.CreateHeightAttr(30.0)
    shoulders.AddTranslateOp().Set(Gf.Vec3d(0.0, 150.0, 0.0))
    shoulders.GetPrim().ApplyAPI("ClothColliderAPI")
    cape = add_grid_cloth(stage, "/Cape", 10, 10, size=50.0)
    cape.AddTranslateOp().Set(Gf.Vec3d(0.0, 135.0, -12.0))
    prim = cape.GetPrim()
    prim.GetAttribute("cloth:attachedPoints").Set(list(attached))  # the top row
    if target:
        prim.GetRelationship("cloth:attachmentTarget").SetTargets([Sdf.Path(target)])
    stage.GetRootLayer().Save()
    return tmp_path / "in.usda"


@pytest.fixture
def run_cli(capsys):
    """Run ``usdcloth`` in-process: returns (exit code, stdout, stderr)."""
    from usdcloth.cli import main

    def run(*args):
        try:
            code = main([str(a) for a in args])
        except SystemExit as exc:  # argparse exits on bad flags
            code = exc.code
        out, err = capsys.readouterr()
        return code, out, err

    return run


@pytest.fixture(scope="session")
def python_executable():
    return sys.executable


def revolved_profile(shape: ColliderShape, bottom: float, top: float, half: float, samples: int = 4000):
    """A frustum's or tapered capsule's (rho, z) profile from pole to pole, densely sampled
    (``samples`` points a piece), worked out apart from the kernels: the frustum's four corners
    joined by straight lines; the tapered capsule's two spheres' outlines (centres at z = -half
    and z = half), each kept where it lies outside the other's and beyond their tangent line,
    which the hull follows in between."""
    if shape == ColliderShape.FRUSTUM:
        corners = np.array([[0.0, -half], [bottom, -half], [top, half], [0.0, half]])
        t = np.linspace(0.0, 1.0, samples)[:, None]
        return np.vstack([a + t * (b - a) for a, b in zip(corners[:-1], corners[1:])])
    theta = np.linspace(-np.pi / 2, np.pi / 2, 3 * samples)  # the arcs are the longer pieces
    low = np.stack([bottom * np.cos(theta), -half + bottom * np.sin(theta)], 1)
    high = np.stack([top * np.cos(theta), half + top * np.sin(theta)], 1)
    # The hull of the two circles: each outline point is on the hull iff no point of the
    # other circle lies beyond its tangent there (support function test).
    normal_low = np.stack([np.cos(theta), np.sin(theta)], 1)
    keep_low = (normal_low @ [0.0, half] + top) <= (normal_low @ [0.0, -half] + bottom) + 1e-12
    keep_high = (normal_low @ [0.0, -half] + bottom) <= (normal_low @ [0.0, half] + top) + 1e-12
    kept_low, kept_high = low[keep_low], high[keep_high]
    t = np.linspace(0.0, 1.0, samples)[:, None]
    bridge = kept_low[-1] + t * (kept_high[0] - kept_low[-1]) if len(kept_low) and len(kept_high) else low[:0]
    return np.vstack([kept_low, bridge, kept_high])


def revolved_signed_distance(shape: ColliderShape, dims, local: np.ndarray) -> np.ndarray:
    """Signed distance [m] of canonical-frame points ``local`` (N, 3) to a frustum or tapered
    capsule of ``dims`` (bottom radius, top radius, half height), from ``revolved_profile``:
    the nearest sampled outline point in each point's meridian half-plane, negative inside
    (the profile is convex: inside its outline's every edge)."""
    profile = revolved_profile(shape, *dims)
    q = np.stack([np.hypot(local[:, 0], local[:, 1]), local[:, 2]], 1)
    closed = np.vstack([profile, profile[::-1][1:-1] * [-1.0, 1.0]])  # mirrored across the axis
    edges = np.roll(closed, -1, axis=0) - closed
    keep = np.linalg.norm(edges, axis=1) > 0
    closed, edges = closed[keep], edges[keep]
    out = np.empty(len(q))
    for start in range(0, len(q), 256):
        chunk = q[start:start + 256]
        nearest = np.sqrt(((chunk[:, None, :] - profile[None]) ** 2).sum(-1)).min(axis=1)
        cross = edges[None, :, 0] * (chunk[:, None, 1] - closed[None, :, 1]) \
            - edges[None, :, 1] * (chunk[:, None, 0] - closed[None, :, 0])
        inside = (cross >= -1e-12).all(axis=1) | (cross <= 1e-12).all(axis=1)  # collinear samples: ~0 either way
        out[start:start + 256] = np.where(inside, -nearest, nearest)
    return out
