"""Every shipped sample simulates on the CPU and stays within its documented bounds
(samples/README.md): max edge stretch over the run, pins in place (or where their
prim's animation puts them), attached points
on their targets, no point inside a collider beyond the contact thickness at the
frame ends checked."""

import numpy as np
import pytest
from conftest import SAMPLES, corrugated_roof_height
from pxr import Sdf, Usd, UsdGeom

from usdcloth.model import build_model
from usdcloth.reader import read_stage
from usdcloth.simulate import simulate

# Documented in samples/README.md; measured at the sample's own settings.
MAX_STRAIN_BOUND = {"flag": 0.085, "tablecloth": 0.085, "curtain": 0.006, "cape": 0.07, "rock": 0.12,
                    "wave": 0.01, "hanging_grid": 0.04, "props": 0.025, "stones": 0.085, "layers": 0.10,
                    "crate": 0.085, "roof": 0.035, "banner": 0.006, "arm": 0.085, "cones": 0.12,
                    "proxy": 0.12, "drop": 0.12,
                    "panels": 0.008, "laundry": 0.045, "bunting": 0.06}


def mesh_signed_distance(collider, local, frame=0):
    """Distance [m] of canonical-frame points to a mesh collider at frame ``frame`` of the run
    (a deforming mesh's points then), through Warp's BVH: signed (inside negative) for a
    closed mesh."""
    import warp as wp

    from usdcloth.warp_runtime import init_warp

    init_warp()
    points = collider.mesh_points if collider.mesh_point_frames is None else collider.mesh_point_frames[frame]
    mesh = wp.Mesh(points=wp.array(points.astype(np.float32), dtype=wp.vec3, device="cpu"),
                   indices=wp.array(collider.mesh_triangles.reshape(-1).astype(np.int32), dtype=wp.int32,
                                    device="cpu"))
    queries = wp.array(local.astype(np.float32), dtype=wp.vec3, device="cpu")
    out = wp.zeros(len(local), dtype=float, device="cpu")
    wp.launch(_signed_distance_kernel(), dim=len(local), inputs=[mesh.id, queries], outputs=[out], device="cpu")
    return out.numpy() if collider.mesh_closed else np.abs(out.numpy())


def _signed_distance_kernel():
    import warp as wp

    @wp.kernel
    def signed_distance(mesh: wp.uint64, queries: wp.array(dtype=wp.vec3), out: wp.array(dtype=float)):
        tid = wp.tid()
        q = wp.mesh_query_point(mesh, queries[tid], 1.0e6)
        out[tid] = q.sign * wp.length(queries[tid] - wp.mesh_eval_position(mesh, q.face, q.u, q.v))

    return signed_distance


def collider_distance(collider, points, pose=0, frame=0):
    """Signed distance [m] of world points to a collider at pose index ``pose`` (frame ``frame``
    of the run, for a deforming mesh's points)."""
    pose = min(pose, len(collider.rotations) - 1)
    local = (points - collider.translations[pose]) @ collider.rotations[pose]
    if collider.shape.name == "MESH":
        return mesh_signed_distance(collider, local, frame)
    if collider.shape.name == "SPHERE":
        return np.linalg.norm(local, axis=1) - collider.dimensions[0]
    if collider.shape.name == "PLANE":
        return local[:, 2]
    if collider.shape.name == "BOX":
        q = np.abs(local) - collider.dimensions
        return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)
    if collider.shape.name == "CAPSULE":
        z = np.clip(local[:, 2], -collider.dimensions[1], collider.dimensions[1])
        return np.linalg.norm(local - np.stack([0 * z, 0 * z, z], axis=1), axis=1) - collider.dimensions[0]
    return analytic_signed_distance(collider, local)


def analytic_signed_distance(collider, local):
    """The collision kernels' own signed distance of canonical-frame points (a cylinder, frustum or
    tapered capsule; tests/test_solver.py checks the latter two against their sampled outlines)."""
    import warp as wp

    from usdcloth.kernels import collide

    @wp.kernel
    def distance(shape: int, dims: wp.vec3, p: wp.array(dtype=wp.vec3), d: wp.array(dtype=float)):
        tid = wp.tid()
        value, _normal = collide.collider_signed_distance(shape, p[tid], dims)
        d[tid] = value

    out = wp.zeros(len(local), dtype=float, device="cpu")
    wp.launch(distance, dim=len(local), inputs=[int(collider.shape), wp.vec3(*collider.dimensions),
                                                wp.array(local.astype(np.float32), dtype=wp.vec3, device="cpu")],
              outputs=[out], device="cpu")
    return out.numpy().astype(float)


@pytest.mark.parametrize("name", sorted(MAX_STRAIN_BOUND))
def test_sample_runs_within_its_bounds(name, tmp_path):
    source = SAMPLES / f"{name}.usda"
    out = tmp_path / f"{name}.usdc"
    result = simulate(str(source), str(out), device="cpu")
    assert result.max_strain <= MAX_STRAIN_BOUND[name]
    scene = read_stage(str(source))
    # As the model reads them: a closed mesh (not read as a shell) has an inside, signed below.
    colliders = build_model(scene).colliders
    stage = Usd.Stage.Open(str(out))
    first, last = scene.stage.frames
    for index, start_cloth in enumerate(scene.cloths):
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath(start_cloth.path))
        assert len(mesh.GetPointsAttr().GetTimeSamples()) == last - first + 1
        moved = 0.0
        for time in list(range(first, last + 1, 8)) + [last]:
            # Held as in the frame that ended at ``time``: points let go partway are free after it.
            cloth = scene.released_at(max(time - first - 1, 0)).cloths[index]
            local = np.array(mesh.GetPointsAttr().Get(time), dtype=float)
            matrix = np.array(mesh.ComputeLocalToWorldTransform(time)).reshape(4, 4)
            world = (local @ matrix[:3, :3] + matrix[3, :3]) * scene.stage.meters_per_unit
            pose = (time - first) * scene.settings.pose_substeps
            pins = (cloth.points[cloth.pinned_points] if cloth.pin_animation is None
                    else cloth.pin_animation.positions([pose])[0])
            np.testing.assert_allclose(world[cloth.pinned_points], pins, atol=1e-5)  # still, or where animated
            if cloth.attachment_target:
                pose = min((time - first) * scene.settings.substeps, len(cloth.attachment_rotations) - 1)
                start = (cloth.points[cloth.attached_points] - cloth.attachment_translations[0]) \
                    @ cloth.attachment_rotations[0]
                follow = start @ cloth.attachment_rotations[pose].T + cloth.attachment_translations[pose]
                np.testing.assert_allclose(world[cloth.attached_points], follow, atol=1e-4)
            free = np.setdiff1d(np.arange(len(world)), np.union1d(cloth.pinned_points, cloth.attached_points))
            for collider in colliders:
                margin = cloth.thickness + collider.thickness
                distance = collider_distance(collider, world[free], (time - first) * scene.settings.substeps,
                                             time - first)
                assert distance.min() >= margin - 1e-4, (collider.path, time)
            moved = max(moved, np.linalg.norm(world - cloth.points, axis=1).max())
        assert moved > 0.1  # metres: the sample shows motion
    assert validation_errors(stage) == []


def validation_errors(stage):
    """Every USD validator (what usdchecker runs) on the composed output: the errors found."""
    from pxr import UsdValidation

    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    found = UsdValidation.ValidationContext(validators).Validate(stage)
    return [f"{e.GetName()}: {e.GetMessage()}" for e in found
            if e.GetType() == UsdValidation.ValidationErrorType.Error]


def simulated_sample(name: str, prim: str, tmp_path):
    """Simulate sample ``name`` on the CPU and return world(time): the cloth ``prim``'s
    points at ``time`` in world space (stage units), read from the output."""
    out = tmp_path / f"{name}.usdc"
    simulate(str(SAMPLES / f"{name}.usda"), str(out), device="cpu")
    stage = Usd.Stage.Open(str(out))

    def world(time, of: str = prim):  # ``of``: another cloth prim of the sample
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath(of))
        local = np.array(mesh.GetPointsAttr().Get(time), dtype=float)
        matrix = np.array(mesh.ComputeLocalToWorldTransform(time)).reshape(4, 4)
        return local @ matrix[:3, :3] + matrix[3, :3]

    world.stage = stage  # held: its prims go with it
    return world


def test_the_crate_sample_keeps_its_cloth_inside_the_crate_on_its_floor(tmp_path):
    # The crate is one closed box mesh read as a shell: the cloth dropped inside it stays inside
    # (as a solid, the default for a closed mesh, it was pushed out through the lid in frame 2).
    points = simulated_sample("crate", "/World/Cloth", tmp_path)
    for time in (1, 24, 48):
        world = points(time)
        inside = (np.abs(world[:, [0, 2]]) < 0.5 - 0.005 + 1e-4).all() and (world[:, 1] > 0.005 - 1e-4).all()
        assert inside and world[:, 1].max() < 0.6 - 0.005, time
    assert world[:, 1].min() < 0.006  # on the crate's floor


def test_the_roof_sample_keeps_its_cloth_above_its_16_panel_prims(tmp_path):
    # The roof is 16 panel prims, each 0.5 mm short of the ridge and valley it runs to: merged into
    # one surface, no point goes between two panels. Over the roof, every point stays above it by
    # the contact distance (5 mm), less the gap where it rests over one (mesh_colliders.joined_mesh_colliders;
    # as 16 separate colliders the cloth went 2.42 cm through where they meet, 16.5% max strain).
    assert len(build_model(read_stage(str(SAMPLES / "roof.usda"))).mesh_colliders) == 1
    points = simulated_sample("roof", "/World/Cloth", tmp_path)
    lowest = []
    for time in range(1, 49):
        world = points(time)
        over = (np.abs(world[:, 0]) < 1.0) & (np.abs(world[:, 2]) < 1.0)
        lowest.append((world[over, 1] - corrugated_roof_height(world[over, 0])).min())
    assert min(lowest) > 0.005 - 0.0005 - 1e-4 and lowest[-1] < 0.02  # above it, and landed on it


def test_the_arm_samples_towel_rides_up_with_the_skinned_forearm(tmp_path):
    # The forearm is a UsdSkel-skinned box, its authored points the bind pose; its SkelAnimation lifts
    # it 20 degrees about the elbow over frames 24 to 60. Read as the points UsdSkel draws, it carries
    # the towel up: about 0.6 m sin 20 = 0.21 m at the towel's middle (0.6 m from the elbow), less
    # the 6 cm it slides towards the elbow. Read as its bind pose, the towel would stay at its 0.99 m.
    points = simulated_sample("arm", "/World/Cloth", tmp_path)
    before, after = points(24)[:, 1], points(72)[:, 1]
    assert after.mean() - before.mean() > 0.15  # carried up
    assert after.min() > 0.9  # still over the arm, nothing fallen to the ground


def test_the_drop_samples_sheet_flies_on_onto_the_crate_when_let_go(tmp_path):
    # The crane carries the sheet at 1.5 m/s and lets go at frame 18 with the sheet 0.38-0.40 m
    # short of the crate's near side (x = -0.3 m): dropped at rest from there it would fall beside
    # the crate; flying on with the crane's velocity (1.5 m/s x 0.29 s of fall to the crate's top,
    # 0.43 m) it lands on the crate and stays there.
    world = simulated_sample("drop", "/World/Crane/Sheet", tmp_path)
    let_go = world(18)
    assert -0.72 < let_go[:, 0].min() and let_go[:, 0].max() < -0.67  # short of the crate, carried
    end = world(72)
    on_top = (np.abs(end[:, 0]) < 0.3) & (np.abs(end[:, 2]) < 0.3) & (end[:, 1] > 0.6)
    assert on_top.mean() > 0.5, on_top.mean()


def test_the_panels_samples_seam_stays_closed(tmp_path):
    # The voile's bottom row and the border's top row, stitched (cloth:weldCoincidentPoints), stay
    # on each other through the swing: the stitches are solved last in each pass.
    world = simulated_sample("panels", "/World/Curtain/Voile", tmp_path)
    for time in range(1, 73, 7):
        border_top = world(time, of="/World/Curtain/Border")[300:330]
        assert np.linalg.norm(world(time)[:30] - border_top, axis=1).max() < 1e-5, time


def test_the_buntings_flags_rise_and_fall_each_in_its_own_time(tmp_path):
    # The eddies (cloth:windTurbulence 0.35, 0.5 m) reach the four flags at different times: the
    # spread of their hems' mean heights over the steady breeze's frames is several cm; in the
    # same wind without eddies the four flags, alike, move nearly together.
    def hem_spread(world) -> float:
        """Mean over frames 48-120 of the standard deviation of the four flags' hem heights [m]."""
        return float(np.mean([np.std([world(time, of=f"/World/Flag{k}")[:10, 1].mean() for k in range(1, 5)])
                              for time in range(48, 121)]))

    gusty = simulated_sample("bunting", "/World/Flag1", tmp_path)
    still = tmp_path / "bunting_without_eddies.usda"
    layer = Sdf.Layer.CreateNew(str(still))
    layer.subLayerPaths.append(str(SAMPLES / "bunting.usda"))
    layer.Save()
    stage = Usd.Stage.Open(str(still))
    stage.GetPrimAtPath("/World/ClothSettings").GetAttribute("cloth:windTurbulence").Set(0.0)
    stage.GetRootLayer().Save()
    out = tmp_path / "still.usdc"
    simulate(str(still), str(out), device="cpu")
    result = Usd.Stage.Open(str(out))

    def steady(time, of):
        return np.array(UsdGeom.Mesh(result.GetPrimAtPath(of)).GetPointsAttr().Get(time), dtype=float)

    assert hem_spread(gusty) > 0.04 and hem_spread(steady) < 0.02
