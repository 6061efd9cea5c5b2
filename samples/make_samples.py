"""Regenerate the sample scenes in this folder: ``python samples/make_samples.py``.

Each sample shows one feature and simulates in seconds on the CPU:
- flag.usda: a flag pinned at two corners of its pole side, set swinging by initial
  velocities (a centimetre, Y-up stage).
- tablecloth.usda: a tablecloth dropping onto a table (Cube) and a ball (Sphere),
  over a ground Plane (a metre, Z-up stage); its landing frames run again at more
  substeps (cloth:maxStrain 0.1).
- curtain.usda: a curtain pinned along a rod (Capsule), released at an angle so it
  swings; solver settings on a PhysicsScene with ClothSceneAPI.
- cape.usda: a cape attached to the shoulders of an animated capsule rig that turns
  and hops (animated colliders, attachments).
- rock.usda: a cloth dropped onto a static 11,760-triangle mesh collider, kept in
  assets/rock.usdc and brought in as a payload.
- wave.usda: a cloth dropped onto a floor whose time-sampled points roll a wave under
  it (a deforming mesh collider, kept in assets/wave_floor.usdc and referenced).
- hanging_grid.usda: the accuracy benchmark, a cloth pinned along one edge swinging
  from horizontal, with no colliders (for ``usdcloth report``).
- props.usda: a cloth dropped over two ramps, instanceable references to one asset
  (assets/ramp.usda, whose wedge mesh is the collider), the second mirrored: a set's
  props, read inside their instances and through a negative scale.
- stones.usda: a cloth dropped over stones (Sphere) and blocks (Cube) that a PointInstancer
  scatters on the ground: each instance a collider where it puts its prototype.
- layers.usda: two cloths with cloth:selfCollision dropped one after the other onto a ball:
  the second lands on the first instead of passing through it, and the first's folds keep
  off each other.
- crate.usda: a cloth dropped onto a ball inside a closed, lidded crate (a box mesh read as a
  shell, cloth:collider:meshVolume): it settles inside, where a solid would push it out.
- roof.usda: a cloth dropped across a corrugated roof of 16 panel prims, each a hair short of
  its ridge and valley: the model merges mesh colliders that meet into one surface.

``python samples/make_samples.py NAME ...`` writes only the samples named.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import usdcloth  # noqa: F401  (registers the schema)
from usdcloth.shapes import box_mesh, lumpy_sphere, quad_grid
from pxr import Gf, Sdf, Usd, UsdGeom, UsdPhysics, Vt

HERE = Path(__file__).resolve().parent


def new_stage(name: str, meters_per_unit: float, up_axis: str, frames: tuple[int, int], doc: str):
    stage = Usd.Stage.CreateNew(str(HERE / name))
    UsdGeom.SetStageMetersPerUnit(stage, meters_per_unit)
    UsdGeom.SetStageUpAxis(stage, up_axis)
    stage.SetStartTimeCode(frames[0])
    stage.SetEndTimeCode(frames[1])
    stage.SetTimeCodesPerSecond(24)
    stage.SetFramesPerSecond(24)
    stage.GetRootLayer().documentation = doc
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    return stage


def define_mesh(stage, path: str, points, counts, indices):
    """A polygon Mesh at ``path``: its points, faces, no subdivision and its extent."""
    points = np.asarray(points, dtype=float)
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(points.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr([int(c) for c in counts])
    mesh.CreateFaceVertexIndicesAttr([int(i) for i in indices])
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateExtentAttr([Gf.Vec3f(*points.min(axis=0)), Gf.Vec3f(*points.max(axis=0))])
    return mesh


def add_cloth(stage, path: str, columns: int, rows: int, width: float, height: float, pinned, **attributes):
    points, counts, indices = quad_grid(columns, rows, width, height)
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr([Gf.Vec3f(*p) for p in points])
    mesh.CreateFaceVertexCountsAttr(counts.tolist())
    mesh.CreateFaceVertexIndicesAttr(indices.tolist())
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateDoubleSidedAttr(True)
    lo, hi = points.min(axis=0), points.max(axis=0)
    mesh.CreateExtentAttr([Gf.Vec3f(*lo), Gf.Vec3f(*hi)])
    prim = mesh.GetPrim()
    prim.ApplyAPI("ClothAPI")
    prim.GetAttribute("cloth:pinnedPoints").Set(list(pinned))
    for name, value in attributes.items():
        prim.GetAttribute(f"cloth:{name}").Set(value)
    return mesh


def add_dropped_cloth(stage, columns: int, rows: int, width: float, height: float, position, *,
                      path: str = "/World/Cloth", turn: float = 0.0, **attributes):
    """A free cloth at ``path`` lying horizontal (the grid's XY plane turned onto the Y-up
    stage's XZ, then ``turn`` degrees about the vertical) at ``position``, to drop onto what
    lies below."""
    cloth = add_cloth(stage, path, columns, rows, width, height, pinned=[], **attributes)
    cloth.AddTranslateOp().Set(Gf.Vec3d(*position))
    if turn:
        cloth.AddRotateYOp().Set(turn)
    cloth.AddRotateXOp().Set(-90.0)
    return cloth


def add_ground(stage):
    """An infinite ground plane at y = 0 (Y-up), a collider."""
    ground = UsdGeom.Plane.Define(stage, "/World/Ground")
    ground.CreateAxisAttr("Y")
    ground.GetPrim().ApplyAPI("ClothColliderAPI")
    return ground


def set_substeps(stage, substeps: int, **settings):
    """Solver settings on a ClothSceneAPI prim: vertex-only XPBD with one
    iteration needs small substeps where few points carry a lot of weight. ``settings``: other
    ClothSceneAPI attributes by their names after ``cloth:`` (maxStrain=0.1)."""
    prim = UsdGeom.Scope.Define(stage, "/World/ClothSettings").GetPrim()
    prim.ApplyAPI("ClothSceneAPI")
    prim.GetAttribute("cloth:substeps").Set(substeps)
    for name, value in settings.items():
        prim.GetAttribute(f"cloth:{name}").Set(value)


def make_flag():
    stage = new_stage("flag.usda", 0.01, "Y", (1, 96),
                      "A 150 x 100 cm flag pinned at the two corners of its pole side, thrown sideways by a gust (initial velocities).")
    columns, rows = 30, 20
    flag = add_cloth(stage, "/World/Flag", columns, rows, 150.0, 100.0,
                     pinned=[0, (rows - 1) * columns], density=0.12, bendCompliance=2.0)
    flag.AddTranslateOp().Set(Gf.Vec3d(75.0, 200.0, 0.0))
    # A gust as initial velocities: up to 4 m/s across the flag, growing away from the pole.
    points = np.array(flag.GetPointsAttr().Get())
    reach = (points[:, 0] - points[:, 0].min()) / np.ptp(points[:, 0])
    flag.CreateVelocitiesAttr([Gf.Vec3f(0.0, 0.0, 400.0 * float(r)) for r in reach])
    set_substeps(stage, 40)
    pole = UsdGeom.Cylinder.Define(stage, "/World/Pole")
    pole.CreateAxisAttr("Y")
    pole.CreateRadiusAttr(2.0)
    pole.CreateHeightAttr(260.0)
    pole.AddTranslateOp().Set(Gf.Vec3d(-3.0, 130.0, 0.0))
    stage.GetRootLayer().Save()


def make_tablecloth():
    stage = new_stage("tablecloth.usda", 1.0, "Z", (1, 72),
                      "A 1.6 m tablecloth dropping onto a table (a solid Cube) with a ball (Sphere) on it, over a ground Plane.")
    cloth = add_cloth(stage, "/World/Tablecloth", 48, 48, 1.6, 1.6, pinned=[], density=0.2, friction=0.4)
    cloth.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.0, 1.15))
    # Its landing on the table's rim stretches it most (ACCURACY.md): those frames run again.
    set_substeps(stage, 40, maxStrain=0.1)
    table = UsdGeom.Cube.Define(stage, "/World/Table")
    table.CreateSizeAttr(1.0)
    # A solid block: vertex-only contacts cannot stop an edge wrapping a thin slab.
    table.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.0, 0.375))
    table.AddScaleOp().Set(Gf.Vec3f(1.0, 1.0, 0.75))
    ball = UsdGeom.Sphere.Define(stage, "/World/Ball")
    ball.CreateRadiusAttr(0.15)
    ball.AddTranslateOp().Set(Gf.Vec3d(0.15, -0.1, 0.9))
    ground = UsdGeom.Plane.Define(stage, "/World/Ground")
    ground.CreateAxisAttr("Z")
    ground.CreateWidthAttr(4.0)
    ground.CreateLengthAttr(4.0)
    for prim in (table.GetPrim(), ball.GetPrim(), ground.GetPrim()):
        prim.ApplyAPI("ClothColliderAPI")
    ball.GetPrim().GetAttribute("cloth:collider:friction").Set(0.8)
    stage.GetRootLayer().Save()


def make_curtain():
    stage = new_stage("curtain.usda", 1.0, "Y", (1, 96),
                      "A 1.2 x 0.9 m curtain pinned along its rod, released 40 degrees from hanging so it swings.")
    columns, rows = 40, 30
    curtain = add_cloth(stage, "/World/Curtain", columns, rows, 1.2, 0.9,
                        pinned=range((rows - 1) * columns, rows * columns), density=0.25, bendCompliance=0.5)
    # Rotate about the rod (the top edge, local y = +0.45) by 40 degrees towards +Z.
    curtain.AddTranslateOp().Set(Gf.Vec3d(0.0, 2.0, 0.0))
    curtain.AddRotateXOp().Set(-40.0)
    curtain.AddTranslateOp(opSuffix="pivot").Set(Gf.Vec3d(0.0, -0.45, 0.0))
    rod = UsdGeom.Capsule.Define(stage, "/World/Rod")
    rod.CreateAxisAttr("X")
    rod.CreateRadiusAttr(0.015)
    rod.CreateHeightAttr(1.4)
    rod.AddTranslateOp().Set(Gf.Vec3d(0.0, 2.0, -0.03))
    rod.GetPrim().ApplyAPI("ClothColliderAPI")
    physics = UsdPhysics.Scene.Define(stage, "/World/PhysicsScene")
    physics.CreateGravityDirectionAttr(Gf.Vec3f(0.0, -1.0, 0.0))
    physics.CreateGravityMagnitudeAttr(9.81)
    physics.GetPrim().ApplyAPI("ClothSceneAPI")
    physics.GetPrim().GetAttribute("cloth:substeps").Set(20)
    stage.GetRootLayer().Save()


def make_cape():
    stage = new_stage("cape.usda", 1.0, "Y", (1, 96),
                      "A cape attached to the shoulders of a capsule rig that turns and hops.")
    set_substeps(stage, 20)
    rig = UsdGeom.Xform.Define(stage, "/World/Rig")
    hop, turn = rig.AddTranslateOp(), rig.AddRotateYOp()
    for time, height, angle in ((1, 0.0, 0.0), (12, 0.0, 0.0), (24, 0.25, 45.0), (36, 0.0, 90.0),
                                (60, 0.0, 90.0), (72, 0.25, 45.0), (84, 0.0, 0.0), (96, 0.0, 0.0)):
        hop.Set(Gf.Vec3d(0.0, height, 0.0), time)
        turn.Set(angle, time)

    def capsule(name, axis, radius, height, position):
        shape = UsdGeom.Capsule.Define(stage, f"/World/Rig/{name}")
        shape.CreateAxisAttr(axis)
        shape.CreateRadiusAttr(radius)
        shape.CreateHeightAttr(height)
        shape.AddTranslateOp().Set(Gf.Vec3d(*position))
        shape.GetPrim().ApplyAPI("ClothColliderAPI")
        return shape

    capsule("Body", "Y", 0.18, 0.6, (0.0, 1.0, 0.0))
    capsule("Shoulders", "X", 0.08, 0.34, (0.0, 1.38, 0.0))
    head = UsdGeom.Sphere.Define(stage, "/World/Rig/Head")
    head.CreateRadiusAttr(0.12)
    head.AddTranslateOp().Set(Gf.Vec3d(0.0, 1.6, 0.0))
    head.GetPrim().ApplyAPI("ClothColliderAPI")
    columns, rows = 24, 32
    cape = add_cloth(stage, "/World/Cape", columns, rows, 0.6, 0.8, pinned=[], density=0.2, bendCompliance=2.0)
    cape.AddTranslateOp().Set(Gf.Vec3d(0.0, 1.0, -0.2))
    prim = cape.GetPrim()
    prim.GetAttribute("cloth:attachedPoints").Set(list(range((rows - 1) * columns, rows * columns)))
    prim.GetRelationship("cloth:attachmentTarget").SetTargets([Sdf.Path("/World/Rig/Shoulders")])
    stage.GetRootLayer().Save()


def make_rock():
    asset = Usd.Stage.CreateNew(str(HERE / "assets" / "rock.usdc"))
    UsdGeom.SetStageUpAxis(asset, "Y")
    UsdGeom.SetStageMetersPerUnit(asset, 1.0)
    points, counts, indices = lumpy_sphere(120, 50, 0.5, bumpiness=0.12)
    rock = define_mesh(asset, "/Rock", points, counts, indices)
    asset.SetDefaultPrim(rock.GetPrim())
    asset.GetRootLayer().Save()

    stage = new_stage("rock.usda", 1.0, "Y", (1, 72),
                      "A 1.2 m cloth dropped onto a rock, a static 11,760-triangle mesh collider (a payload).")
    # The landing's stretch on the rock's crown is held by static friction: limit it after contact.
    set_substeps(stage, 20, contactStrainLimit=True)
    # A typeless def: the Mesh type comes with the payload.
    placed = stage.DefinePrim("/World/Rock")
    placed.GetPayloads().AddPayload("./assets/rock.usdc")
    UsdGeom.Xformable(placed).AddTranslateOp().Set(Gf.Vec3d(0.0, 0.55, 0.0))
    placed.ApplyAPI("ClothColliderAPI")
    add_dropped_cloth(stage, 48, 48, 1.2, 1.2, (0.1, 1.35, 0.0), density=0.15, friction=0.6)
    add_ground(stage)
    stage.GetRootLayer().Save()


def make_wave():
    # The floor's animated points live in a binary asset (48 frames of 441 points), referenced.
    asset = Usd.Stage.CreateNew(str(HERE / "assets" / "wave_floor.usdc"))
    UsdGeom.SetStageUpAxis(asset, "Y")
    UsdGeom.SetStageMetersPerUnit(asset, 1.0)
    asset.SetStartTimeCode(1)
    asset.SetEndTimeCode(48)
    asset.SetTimeCodesPerSecond(24)
    points, counts, indices = quad_grid(21, 21, 2.0, 2.0)  # 20 x 20 quads, 800 triangles
    flat = points[:, [0, 2, 1]] * [1.0, 1.0, -1.0]  # the XZ plane, its normal up
    floor = UsdGeom.Mesh.Define(asset, "/Floor")
    floor.CreateFaceVertexCountsAttr(counts.tolist())
    floor.CreateFaceVertexIndicesAttr(indices.tolist())
    floor.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    for frame in range(1, 49):
        seconds = (frame - 1) / 24.0
        # A wave 1 m long travelling along +x at 0.5 m/s, 6 cm high, growing in over the first second.
        height = 0.06 * min(seconds, 1.0) * np.sin(2.0 * np.pi * (flat[:, 0] - 0.5 * seconds))
        shaped = flat + np.stack([0.0 * height, height, 0.0 * height], axis=1)
        floor.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(shaped.astype(np.float32)), frame)
        floor.GetExtentAttr().Set([Gf.Vec3f(*shaped.min(axis=0)), Gf.Vec3f(*shaped.max(axis=0))], frame)
    asset.SetDefaultPrim(floor.GetPrim())
    asset.GetRootLayer().Save()

    stage = new_stage("wave.usda", 1.0, "Y", (1, 48),
                      "A 1 m cloth dropped onto a 2 m floor whose time-sampled points roll a wave under it "
                      "(a deforming mesh collider, as a character baked to points is; a reference).")
    set_substeps(stage, 20)
    placed = stage.DefinePrim("/World/Floor")
    placed.GetReferences().AddReference("./assets/wave_floor.usdc")
    placed.ApplyAPI("ClothColliderAPI")
    placed.GetAttribute("cloth:collider:friction").Set(0.6)
    add_dropped_cloth(stage, 32, 32, 1.0, 1.0, (0.0, 0.25, 0.0), density=0.15)
    stage.GetRootLayer().Save()


def make_hanging_grid():
    stage = new_stage("hanging_grid.usda", 1.0, "Y", (1, 49),
                      "The accuracy benchmark: a 1 m, 32 x 32 cloth pinned along one edge, released horizontal "
                      "to swing for 2 s. No colliders, so `usdcloth report` can compare it with its float64 "
                      "reference.")
    columns = rows = 32
    cloth = add_cloth(stage, "/World/Cloth", columns, rows, 1.0, 1.0, pinned=range(columns), density=0.2)
    cloth.AddTranslateOp().Set(Gf.Vec3d(0.0, 1.5, 0.0))
    cloth.AddRotateXOp().Set(90.0)  # horizontal; row 0 (the pinned edge) at z = -0.5
    stage.GetRootLayer().Save()


def make_props():
    # The prop: a ramp, a closed wedge mesh 0.6 m long and 0.4 m high at its back (x = 0), 0.8 m
    # deep, marked as a collider in the asset itself, as a set's props come.
    asset = Usd.Stage.CreateNew(str(HERE / "assets" / "ramp.usda"))
    UsdGeom.SetStageUpAxis(asset, "Y")
    UsdGeom.SetStageMetersPerUnit(asset, 1.0)
    root = UsdGeom.Xform.Define(asset, "/Ramp")
    profile = [(0.0, 0.0), (0.6, 0.0), (0.0, 0.4)]
    points = [Gf.Vec3f(x, y, z) for z in (0.4, -0.4) for x, y in profile]
    wedge = UsdGeom.Mesh.Define(asset, "/Ramp/Wedge")
    wedge.CreatePointsAttr(points)
    # Outward: the two ends, then the bottom, the back and the slope as quads.
    wedge.CreateFaceVertexCountsAttr([3, 3, 4, 4, 4])
    wedge.CreateFaceVertexIndicesAttr([0, 1, 2, 3, 5, 4, 0, 3, 4, 1, 0, 2, 5, 3, 1, 4, 5, 2])
    wedge.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    wedge.CreateExtentAttr([Gf.Vec3f(0.0, 0.0, -0.4), Gf.Vec3f(0.6, 0.4, 0.4)])
    wedge.GetPrim().ApplyAPI("ClothColliderAPI")
    wedge.GetPrim().GetAttribute("cloth:collider:friction").Set(0.4)
    asset.SetDefaultPrim(root.GetPrim())
    asset.GetRootLayer().Save()

    stage = new_stage("props.usda", 1.0, "Y", (1, 48),
                      "A 1.2 m cloth dropped over two ramps, instanceable references to one asset, the second "
                      "mirrored (a negative scale): together a ridge.")
    set_substeps(stage, 20)
    for name, mirrored in (("RampRight", False), ("RampLeft", True)):
        prop = UsdGeom.Xform.Define(stage, f"/World/Props/{name}")
        if mirrored:
            prop.AddScaleOp().Set(Gf.Vec3f(-1.0, 1.0, 1.0))
        prop.GetPrim().GetReferences().AddReference("./assets/ramp.usda")
        prop.GetPrim().SetInstanceable(True)
    add_dropped_cloth(stage, 36, 24, 1.2, 0.8, (0.0, 0.55, 0.0), density=0.15, friction=0.5)
    add_ground(stage)
    stage.GetRootLayer().Save()


def make_stones():
    stage = new_stage("stones.usda", 1.0, "Y", (1, 48),
                      "A 1 m cloth dropped over stones and blocks that a PointInstancer scatters on the ground: "
                      "each instance a collider where it puts its prototype.")
    # A landing on small, hard shapes: 20 substeps stretch it to 13-16% (drops 0.24-0.27 m), 40 to 6.4-7.2%.
    set_substeps(stage, 40)
    scatter = UsdGeom.PointInstancer.Define(stage, "/World/Scatter")
    # The prototypes sit under the instancer, as a layout tool makes them; each is a collider
    # only where an instance puts it (position, orientation, scale), never where it is defined.
    stone = UsdGeom.Sphere.Define(stage, "/World/Scatter/Prototypes/Stone")
    stone.CreateRadiusAttr(1.0)
    block = UsdGeom.Cube.Define(stage, "/World/Scatter/Prototypes/Block")
    block.CreateSizeAttr(2.0)
    for prototype in (stone, block):
        prototype.GetPrim().ApplyAPI("ClothColliderAPI")
        prototype.GetPrim().GetAttribute("cloth:collider:friction").Set(0.6)
    scatter.CreatePrototypesRel().SetTargets([stone.GetPath(), block.GetPath()])
    # A fixed scatter (the same every time the samples are made): half-buried stones and tilted blocks.
    rng = np.random.default_rng(7)
    count = 14
    angles = np.linspace(0.0, 2.0 * np.pi, count, endpoint=False) + rng.uniform(-0.2, 0.2, count)
    reach = rng.uniform(0.1, 0.42, count)
    sizes = rng.uniform(0.05, 0.11, count)
    kinds = (np.arange(count) % 3 == 2).astype(int)  # every third a block
    heights = np.where(kinds == 0, 0.4 * sizes, 0.5 * sizes)
    positions = np.stack([reach * np.cos(angles), heights, reach * np.sin(angles)], axis=1)
    tilts = rng.uniform(-0.5, 0.5, (count, 3))
    tilts[:, 1] = rng.uniform(0.0, np.pi, count)
    orientations = []
    for x_angle, y_angle, z_angle in tilts:
        rotation = (Gf.Rotation(Gf.Vec3d(0, 1, 0), np.degrees(y_angle)) * Gf.Rotation(Gf.Vec3d(1, 0, 0), np.degrees(
            x_angle)) * Gf.Rotation(Gf.Vec3d(0, 0, 1), np.degrees(z_angle))).GetQuat()
        orientations.append(Gf.Quath(rotation.GetReal(), Gf.Vec3h(*rotation.GetImaginary())))
    scatter.CreateProtoIndicesAttr(kinds.tolist())
    scatter.CreatePositionsAttr([Gf.Vec3f(*p) for p in positions])
    scatter.CreateOrientationsAttr(orientations)
    scatter.CreateScalesAttr([Gf.Vec3f(float(r), float(r), float(r)) for r in sizes])
    add_dropped_cloth(stage, 32, 32, 1.0, 1.0, (0.0, 0.25, 0.0), density=0.15, friction=0.5)
    add_ground(stage)
    stage.GetRootLayer().Save()


def make_layers():
    stage = new_stage("layers.usda", 1.0, "Y", (1, 48),
                      "Two cloths with cloth:selfCollision dropped one after the other onto a ball: the upper one "
                      "lands on the lower one, and the lower one's folds keep off each other.")
    # 20 substeps leave 3-4 of its 4,578 edges through the cloth from the landing on; 40 only the
    # landing's hardest frame (6, for that frame).
    set_substeps(stage, 40)
    ball = UsdGeom.Sphere.Define(stage, "/World/Ball")
    ball.CreateRadiusAttr(0.2)
    ball.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.2, 0.0))
    ball.GetPrim().ApplyAPI("ClothColliderAPI")
    # 2.7 cm edges against a 1 cm contact distance (thickness 5 mm each side): fine enough
    # that no triangle lets a point through between its corners.
    add_dropped_cloth(stage, 32, 32, 0.84, 0.84, (0.0, 0.5, 0.0), path="/World/Lower", density=0.15,
                      friction=0.4, selfCollision=True)
    add_dropped_cloth(stage, 24, 24, 0.6, 0.6, (0.04, 0.65, -0.03), path="/World/Upper", turn=30.0, density=0.15,
                      friction=0.4, selfCollision=True)
    add_ground(stage)
    stage.GetRootLayer().Save()


def make_crate():
    # A lidded crate 1 m across and 0.6 m high: one closed box mesh, so by default a solid, which
    # would push the cloth inside it out in the first frame; read as a shell it is walls, floor and
    # lid, and the cloth stays on the side it starts on: inside.
    stage = new_stage("crate.usda", 1.0, "Y", (1, 48),
                      "A 0.8 m cloth dropped onto a ball inside a closed crate, a box mesh read as a shell.")
    set_substeps(stage, 40)
    points, counts, indices = box_mesh((0.5, 0.3, 0.5))
    crate = define_mesh(stage, "/World/Crate", points, counts, indices)
    crate.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.3, 0.0))
    crate.GetPrim().ApplyAPI("ClothColliderAPI")
    crate.GetPrim().GetAttribute("cloth:collider:meshVolume").Set("shell")
    ball = UsdGeom.Sphere.Define(stage, "/World/Ball")
    ball.CreateRadiusAttr(0.15)
    ball.AddTranslateOp().Set(Gf.Vec3d(0.1, 0.15, 0.05))
    ball.GetPrim().ApplyAPI("ClothColliderAPI")
    add_dropped_cloth(stage, 32, 32, 0.8, 0.8, (0.0, 0.45, 0.0), density=0.15, friction=0.5)
    stage.GetRootLayer().Save()


def corrugated_height(x: float) -> float:
    """The roof's height [m] at x [m]: valleys at y = -0.0625 (x = -1, -0.75, ... 1), ridges at
    +0.0625 halfway between (tests/conftest.py's ``corrugated_roof_height``, which the roof's test
    reads it by; the samples do not import the tests)."""
    return 0.0625 * (1.0 - 2.0 * abs(2.0 * (np.mod(x + 1.0, 0.25) / 0.25) - 1.0))


def make_roof():
    # A corrugated roof 2 m square, ridges 0.25 m apart and 45-degree slopes, built as a TD's set
    # often is: a prim a panel (16 strips of 16 quads), each 0.5 mm short of the ridge and valley it
    # runs to. The model merges panels that meet along seams or gaps inside the contact distance
    # into one surface (mesh_colliders.joined_mesh_colliders), so the cloth cannot slip between them.
    stage = new_stage("roof.usda", 1.0, "Y", (1, 48),
                      "A 1 m cloth dropped across a corrugated roof of 16 panel prims, 0.5 mm apart at each ridge "
                      "and valley: one surface to the cloth.")
    set_substeps(stage, 40)  # the landing across the ridges: 12.8% max strain at 20 substeps, 2.6% at 40
    gap, pitch = 0.0005, 0.125  # a slope's run along x [m]
    UsdGeom.Xform.Define(stage, "/World/Roof")
    for k in range(16):
        # 2 x 17 points: across the slope (x, shortened by the gap) and along the roof (z).
        x = -1.0 + pitch * k + np.array([0.5 * gap, pitch - 0.5 * gap])
        z = np.linspace(-1.0, 1.0, 17)
        points = np.array([[u, corrugated_height(u), w] for w in z for u in x])
        quads = [[2 * r, 2 * r + 2, 2 * r + 3, 2 * r + 1] for r in range(16)]  # facing up
        panel = define_mesh(stage, f"/World/Roof/Panel{k}", points, [4] * 16, np.ravel(quads))
        panel.GetPrim().ApplyAPI("ClothColliderAPI")
        panel.GetPrim().GetAttribute("cloth:collider:friction").Set(0.4)
    add_dropped_cloth(stage, 32, 32, 1.0, 1.0, (0.0, 0.3, 0.0), density=0.15)
    stage.GetRootLayer().Save()


def make_banner():
    # A banner pinned along its top edge under a parade float's Xform, which drives 4 m and turns
    # 60 degrees over 3 s, easing in and out: the pins follow their prim's animated transform (as a
    # DCC's pins do), and the rest of the banner swings back as the float sets off and out as it turns.
    stage = new_stage("banner.usda", 1.0, "Y", (1, 84),
                      "A 1.5 x 0.75 m banner pinned along its top edge to a parade float that drives 4 m and turns "
                      "60 degrees: pinned points follow their prim's animation.")
    columns, rows = 30, 15
    float_xform = UsdGeom.Xform.Define(stage, "/World/Float")
    drive, turn = float_xform.AddTranslateOp(), float_xform.AddRotateYOp()
    for frame in range(1, 85):
        t = min((frame - 1) / 72.0, 1.0)  # 3 s of motion, then 0.5 s standing
        eased = t * t * (3.0 - 2.0 * t)  # smoothstep: no jolt at either end
        drive.Set(Gf.Vec3d(4.0 * eased, 0.0, 0.0), frame)
        turn.Set(60.0 * eased, frame)
    deck = UsdGeom.Cube.Define(stage, "/World/Float/Deck")  # 2 x 0.5 x 2 m, its top 0.5 m up
    deck.CreateSizeAttr(1.0)
    deck.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.25, 0.0))
    deck.AddScaleOp().Set(Gf.Vec3f(2.0, 0.5, 2.0))
    deck.GetPrim().ApplyAPI("ClothColliderAPI")
    banner = add_cloth(stage, "/World/Float/Banner", columns, rows, 1.5, 0.75,
                       pinned=range((rows - 1) * columns, rows * columns), density=0.2)
    banner.AddTranslateOp().Set(Gf.Vec3d(0.0, 1.5, 0.0))  # its top edge 1.875 m up, its hem 0.625 m over the deck
    banner.AddRotateYOp().Set(90.0)  # across the way the float drives, so that it swings back as it sets off
    set_substeps(stage, 20)
    stage.GetRootLayer().Save()


def make_arm():
    # A character's forearm as a UsdSkel-skinned mesh, as a DCC exports one: a box bound rigidly to
    # the forearm joint of a two-joint Skeleton, its points the bind pose, a SkelAnimation lifting
    # the forearm 20 degrees about the elbow from frame 24 to 60, under the friction angle of a towel
    # on skin (atan 0.9, 42 degrees). The reader takes the points UsdSkel draws at each frame, so
    # the towel over it rides up with it.
    from pxr import UsdSkel

    stage = new_stage("arm.usda", 1.0, "Y", (1, 72),
                      "A towel dropped over a UsdSkel-skinned forearm that lifts 20 degrees about the elbow.")
    set_substeps(stage, 20)
    UsdSkel.Root.Define(stage, "/World/Character")
    skeleton = UsdSkel.Skeleton.Define(stage, "/World/Character/Skeleton")
    skeleton.CreateJointsAttr(["shoulder", "shoulder/elbow"])
    elbow = Gf.Matrix4d().SetTranslate(Gf.Vec3d(-0.5, 1.0, 0.0))
    skeleton.CreateBindTransformsAttr([Gf.Matrix4d(1.0), elbow])  # skeleton space
    skeleton.CreateRestTransformsAttr([Gf.Matrix4d(1.0), elbow])  # each joint in its parent's space
    animation = UsdSkel.Animation.Define(stage, "/World/Character/Skeleton/Animation")
    animation.CreateJointsAttr(["shoulder", "shoulder/elbow"])
    animation.CreateTranslationsAttr().Set(Vt.Vec3fArray([Gf.Vec3f(0, 0, 0), Gf.Vec3f(-0.5, 1.0, 0.0)]))
    animation.CreateScalesAttr().Set(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1), Gf.Vec3h(1, 1, 1)]))
    rotations = animation.CreateRotationsAttr()
    for frame in range(24, 61, 4):
        t = (frame - 24) / 36.0
        lift = Gf.Quatf(Gf.Rotation(Gf.Vec3d(0, 0, 1), 20.0 * t * t * (3.0 - 2.0 * t)).GetQuat())
        rotations.Set(Vt.QuatfArray([Gf.Quatf(1, 0, 0, 0), lift]), frame)
    UsdSkel.BindingAPI.Apply(skeleton.GetPrim()).CreateAnimationSourceRel().SetTargets([animation.GetPath()])
    # The forearm: 1 m from the elbow along +x, 0.12 m thick, in its bind pose.
    points, counts, indices = box_mesh((0.5, 0.06, 0.06))
    points = points + [0.0, 1.0, 0.0]
    forearm = define_mesh(stage, "/World/Character/Forearm", points, counts, indices)
    binding = UsdSkel.BindingAPI.Apply(forearm.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skeleton.GetPath()])
    binding.CreateJointIndicesPrimvar(constant=True, elementSize=1).Set([1])
    binding.CreateJointWeightsPrimvar(constant=True, elementSize=1).Set([1.0])
    binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1.0))
    forearm.GetPrim().ApplyAPI("ClothColliderAPI")
    forearm.GetPrim().GetAttribute("cloth:collider:friction").Set(0.9)
    add_dropped_cloth(stage, 24, 24, 0.5, 0.5, (0.1, 1.15, 0.0), density=0.15, friction=0.9)
    add_ground(stage)
    stage.GetRootLayer().Save()


def define_two_radii(stage, schema, path: str, bottom: float, top: float, height: float, position):
    """A Y-up ``schema`` (UsdGeom.Cylinder_1 or Capsule_1) prim of radii ``bottom`` and ``top`` at ``position``."""
    prim = schema.Define(stage, path)
    prim.CreateAxisAttr("Y")
    prim.CreateRadiusBottomAttr(bottom)
    prim.CreateRadiusTopAttr(top)
    prim.CreateHeightAttr(height)
    prim.AddTranslateOp().Set(Gf.Vec3d(*position))
    return prim


def make_cones():
    # A cloth dropped over a traffic cone and a lampshade (Cylinder_1 prims of two radii) and a
    # tapered post (a Capsule_1 of two radii) on the ground: the gprims of two radii that USD
    # 24.03 brought in, each an analytic collider of its own shape (a frustum or a tapered
    # capsule), not a mesh. The traffic cone has a flat top 6 cm across, as a real one does: a
    # Cone's point would go through the cloth between its points (README, ClothColliderAPI).
    stage = new_stage("cones.usda", 1.0, "Y", (1, 60),
                      "A 1.2 m cloth dropped over a traffic cone and a lampshade (Cylinder_1) and a tapered post "
                      "(Capsule_1) on a ground Plane: colliders of two radii.")
    cone = define_two_radii(stage, UsdGeom.Cylinder_1, "/World/TrafficCone", 0.18, 0.03, 0.6, (-0.25, 0.3, 0.0))
    post = define_two_radii(stage, UsdGeom.Capsule_1, "/World/Post", 0.1, 0.05, 0.35, (0.3, 0.275, -0.2))
    shade = define_two_radii(stage, UsdGeom.Cylinder_1, "/World/Lampshade", 0.16, 0.09, 0.2, (0.25, 0.1, 0.3))
    for prim in (cone, post, shade):
        prim.GetPrim().ApplyAPI("ClothColliderAPI")
    add_dropped_cloth(stage, 40, 40, 1.2, 1.2, (0.0, 0.75, 0.0), density=0.15, friction=0.6)
    add_ground(stage)
    # Its landing on the narrow tops stretches it most: those frames run again.
    set_substeps(stage, 40, maxStrain=0.1)
    stage.GetRootLayer().Save()


def make_proxy():
    # A stage made for a rigid-body solver, as a physics export leaves it: a statue's detailed
    # render mesh and its collision proxy (a Sphere) both carry PhysicsCollisionAPI, so both are
    # colliders. The cloth's physics:filteredPairs names the render mesh, so it meets only the
    # proxy: no mesh pass for the 11,760 triangles it would otherwise test every substep.
    from pxr import UsdPhysics

    stage = new_stage("proxy.usda", 1.0, "Y", (1, 48),
                      "A cloth dropped over a statue whose render mesh and proxy Sphere both carry "
                      "PhysicsCollisionAPI; the cloth's physics:filteredPairs names the render mesh, so it meets "
                      "the proxy alone.")
    set_substeps(stage, 20)
    points, counts, indices = lumpy_sphere(120, 50, 0.3, bumpiness=0.05)  # within the proxy's 0.32 m
    statue = define_mesh(stage, "/World/Statue/Render", points, counts, indices)
    proxy = UsdGeom.Sphere.Define(stage, "/World/Statue/Proxy")
    proxy.CreateRadiusAttr(0.32)
    proxy.CreatePurposeAttr(UsdGeom.Tokens.guide)  # drawn only where guides are shown
    for prim in (statue.GetPrim(), proxy.GetPrim()):
        UsdGeom.Xformable(prim).AddTranslateOp().Set(Gf.Vec3d(0.0, 0.35, 0.0))
        UsdPhysics.CollisionAPI.Apply(prim)
    cloth = add_dropped_cloth(stage, 32, 32, 1.0, 1.0, (0.05, 0.9, 0.0), density=0.15, friction=0.6)
    UsdPhysics.FilteredPairsAPI.Apply(cloth.GetPrim()).CreateFilteredPairsRel().SetTargets(
        [statue.GetPrim().GetPath()])
    add_ground(stage)
    stage.GetRootLayer().Save()


def make_drop():
    # A sheet carried broadside by its top edge on a crane's bar, driving along +x at 1.5 m/s, that
    # lets go at frame 18 (cloth:releaseTime), 0.4 m short of a 0.6 m crate: until then its top row
    # follows the bar (the pins follow their prim's animation); from there every point is simulated,
    # flying on with the bar's velocity as it falls onto the crate and folds over it.
    stage = new_stage("drop.usda", 1.0, "Y", (1, 72),
                      "A 1 x 1 m sheet carried by its top edge at 1.5 m/s that lets go at frame 18 "
                      "(cloth:releaseTime) and falls onto a crate: pinned points let go partway.")
    columns = rows = 24
    drive = UsdGeom.Xform.Define(stage, "/World/Crane").AddTranslateOp()
    for frame in (1, 72):  # linear between: 1.5 m/s from the first frame
        drive.Set(Gf.Vec3d(-1.74 + 1.5 * (frame - 1) / 24.0, 0.0, 0.0), frame)
    sheet = add_cloth(stage, "/World/Crane/Sheet", columns, rows, 1.0, 1.0,
                      pinned=range((rows - 1) * columns, rows * columns), density=0.15, friction=0.6,
                      releaseTime=18.0)
    sheet.AddTranslateOp().Set(Gf.Vec3d(0.0, 1.5, 0.0))  # its top edge 2 m up, its hem 1 m
    sheet.AddRotateYOp().Set(90.0)  # broadside to the way it is carried
    crate = UsdGeom.Cube.Define(stage, "/World/Crate")
    crate.CreateSizeAttr(0.6)
    crate.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.3, 0.0))
    crate.GetPrim().ApplyAPI("ClothColliderAPI")
    add_ground(stage)
    set_substeps(stage, 20, maxStrain=0.1)  # the landing on the crate's edge runs again at more substeps
    stage.GetRootLayer().Save()


def make_panels():
    # A curtain sewn from two panels, each a prim of its own with its own fabric (a light voile above,
    # a heavy border below), as a garment tool exports pattern pieces: the upper panel's bottom row and
    # the lower panel's top row lie on one line, and cloth:weldCoincidentPoints on both stitches them
    # there, one stitch a column. It hangs from its pinned top edge, released 40 degrees
    # from hanging so that it swings; unstitched, the border would fall away.
    stage = new_stage("panels.usda", 1.0, "Y", (1, 72),
                      "A curtain of two panel prims (a light voile above a heavy border) stitched along their "
                      "seam by cloth:weldCoincidentPoints, swinging from its pinned top edge.")
    columns = 30
    group = UsdGeom.Xform.Define(stage, "/World/Curtain")
    group.AddTranslateOp().Set(Gf.Vec3d(0.0, 2.0, 0.0))
    group.AddRotateXOp().Set(-40.0)  # about the top edge, towards +Z
    for name, rows, height, top, density in (("Voile", 20, 0.6, 0.0, 0.08), ("Border", 11, 0.3, -0.6, 0.4)):
        panel = add_cloth(stage, f"/World/Curtain/{name}", columns, rows, 0.9, height,
                          pinned=range((rows - 1) * columns, rows * columns) if name == "Voile" else [],
                          density=density, weldCoincidentPoints=True)
        panel.AddTranslateOp().Set(Gf.Vec3d(0.0, top - 0.5 * height, 0.0))  # its top edge at ``top``
    set_substeps(stage, 20)
    stage.GetRootLayer().Save()


def make_laundry():
    # A bedsheet pegged to a washing line at its top corners and three pegs between, in a gusting
    # wind that turns: cloth:wind time-sampled on the ClothSceneAPI prim, cloth:drag and cloth:lift
    # on the sheet. Still air for the first half second, so that it hangs first.
    stage = new_stage("laundry.usda", 1.0, "Y", (1, 120),
                      "A 1.2 x 0.9 m bedsheet pegged to a washing line at five points, billowing in a gusting, "
                      "turning wind (cloth:wind time-sampled, cloth:drag and cloth:lift on the sheet).")
    columns, rows = 25, 19
    top = (rows - 1) * columns
    pegs = [top + column for column in (0, 6, 12, 18, 24)]
    sheet = add_cloth(stage, "/World/Sheet", columns, rows, 1.2, 0.9, pinned=pegs, density=0.12,
                      drag=1.0, lift=0.3)
    sheet.AddTranslateOp().Set(Gf.Vec3d(0.0, 1.35, 0.0))  # its top edge on the line, 1.8 m up
    set_substeps(stage, 40)  # the gusts stretch it by its pegs: 6.0% max strain at 20 substeps, 2.8% at 40
    wind = UsdGeom.Scope(stage.GetPrimAtPath("/World/ClothSettings")).GetPrim().GetAttribute("cloth:wind")
    # (frame, speed [m/s], heading [degrees from +Z, towards +X]): gusts from the front, turning.
    for frame, speed, heading in ((1, 0.0, 0.0), (12, 0.0, 0.0), (30, 4.0, 0.0), (48, 1.5, 15.0),
                                  (66, 6.0, 30.0), (90, 2.0, 20.0), (120, 3.5, -10.0)):
        angle = np.radians(heading)
        wind.Set(Gf.Vec3f(speed * np.sin(angle), 0.0, speed * np.cos(angle)), frame)
    stage.GetRootLayer().Save()


def make_bunting():
    # Four flags sewn along their top edges to a line, in a breeze with eddies: the wind rises to
    # 5 m/s over the first second, and cloth:windTurbulence gives it gusts that the wind carries
    # along, so each flag lifts and falls in its own time instead of all four together.
    stage = new_stage("bunting.usda", 1.0, "Y", (1, 120),
                      "Four 30 x 40 cm flags sewn to a line in a 5 m/s breeze with eddies (cloth:windTurbulence "
                      "0.35, cloth:windEddySize 0.5 m): the gusts run along the line, each flag in its own time.")
    columns, rows = 10, 13  # points, 3.3 cm apart
    top = (rows - 1) * columns
    for k in range(4):
        flag = add_cloth(stage, f"/World/Flag{k + 1}", columns, rows, 0.3, 0.4,
                         pinned=range(top, top + columns), density=0.12, drag=1.0, lift=0.2)
        flag.AddTranslateOp().Set(Gf.Vec3d(-0.6 + 0.4 * k, 1.6, 0.0))  # top edges on the line, 1.8 m up
    # The gusts whip the hems: 10.9% max strain at 40 substeps alone, 4.5% at 80; frames past 5%
    # run again at 2x (4.97% for 1.58x the substeps).
    set_substeps(stage, 40, windTurbulence=0.35, windEddySize=0.5, maxStrain=0.05)
    wind = stage.GetPrimAtPath("/World/ClothSettings").GetAttribute("cloth:wind")
    for frame, speed in ((1, 0.0), (24, 5.0)):  # from the front, rising, then steady
        wind.Set(Gf.Vec3f(0.0, 0.0, speed), frame)
    stage.GetRootLayer().Save()


MAKERS = (make_flag, make_tablecloth, make_curtain, make_cape, make_rock, make_wave, make_hanging_grid, make_props,
          make_stones, make_layers, make_crate, make_roof, make_banner, make_arm, make_cones,
          make_proxy, make_drop, make_panels, make_laundry, make_bunting)

if __name__ == "__main__":
    import sys

    (HERE / "assets").mkdir(exist_ok=True)
    chosen = sys.argv[1:]  # names to write (roof, crate, ...); every sample without any
    for make in MAKERS:
        if not chosen or make.__name__[5:] in chosen:
            make()
            print(f"wrote {make.__name__[5:]}.usda")
