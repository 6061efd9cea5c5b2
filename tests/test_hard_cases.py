"""The cases that break cloth solvers, each with a numeric pass criterion (CPU, small sizes)."""

import numpy as np
import pytest
from conftest import add_grid_cloth, add_mesh, new_stage
from pxr import Gf, Sdf, Usd, UsdGeom

from usdcloth.errors import UsdClothError
from usdcloth.metrics import MetricsProbe
from usdcloth.model import build_model
from usdcloth.reader import read_stage
from usdcloth.scene import ClothMesh, Collider, ColliderShape, Scene, SolverSettings, StageInfo
from usdcloth.shapes import box_mesh, quad_grid
from usdcloth.polygons import triangulate
from usdcloth.simulate import simulate
from usdcloth.solver import Solver


def grid_cloth(columns=12, rows=12, size=1.0, pinned=(), density=0.2, stretch=0.0, damping=0.1, bend=1.0,
               points=None, triangles=None):
    """A horizontal cloth in the XZ plane at y = 0; point 0 and columns - 1 are the corners of row 0."""
    if points is None:
        grid, counts, indices = quad_grid(columns, rows, size, size)
        points = grid[:, [0, 2, 1]]
        triangles = triangulate(counts, indices)
    return ClothMesh("/Cloth", np.asarray(points, float), np.zeros((len(points), 3)), triangles,
                     np.array(pinned, dtype=np.int32), density, stretch, bend, damping, 0.005, 0.5)


def run(cloth, frames, colliders=(), substeps=10, iterations=1, frame_dt=1 / 24, measure_every=1):
    scene = Scene(StageInfo("mem.usda", 1.0, "Y", 1 / frame_dt, (1, frames + 1)),
                  SolverSettings(substeps=substeps, iterations=iterations), [cloth], list(colliders))
    model = build_model(scene)
    solver = Solver(model, frame_dt=frame_dt, substeps=substeps, iterations=iterations, device="cpu")
    probe = MetricsProbe(solver)
    history = [probe.measure(0)]
    for frame in range(1, frames + 1):
        solver.step_frame()
        if frame % measure_every == 0 or frame == frames:
            history.append(probe.measure(frame))
    positions = solver.positions()
    assert np.isfinite(positions).all()
    return positions, history, model


def test_stiff_cloth_at_one_substep_of_a_24th_of_a_second_stays_bounded():
    # Compliance 0, dt = 1/24 s, 1 substep: the classic XPBD worst case. Pinned along one edge.
    cloth = grid_cloth(pinned=range(12), stretch=0.0)
    positions, history, _ = run(cloth, 48, substeps=1)
    assert max(m.strain_max for m in history) < 0.5  # tethers keep it from running away
    assert np.abs(positions).max() < 2.0  # metres: nothing flew off


def test_a_1_to_1000_mass_ratio_between_neighbouring_regions_stays_stable():
    cloth = grid_cloth(pinned=range(12))
    scene = Scene(StageInfo("m", 1, "Y", 24, (1, 49)), SolverSettings(), [cloth], [])
    model = build_model(scene)
    heavy = model.particle_position[:, 2] > 0.0  # the half away from the pins weighs 1000x
    model.particle_mass[heavy] *= 1000.0
    model.particle_inv_mass[heavy] /= 1000.0
    solver = Solver(model, frame_dt=1 / 24, substeps=10, device="cpu")
    probe = MetricsProbe(solver)
    worst = 0.0
    for frame in range(48):
        solver.step_frame()
        worst = max(worst, probe.measure(frame).strain_max)
    assert np.isfinite(solver.positions()).all()
    assert worst < 0.6  # stretched by the heavy half, but bounded


def test_pins_pulled_to_twice_their_rest_distance_stretch_the_cloth_and_stay_finite(tmp_path):
    # The left column follows /Left 1 m further left; the right column is pinned: the
    # 1 m cloth is pulled to 2 m, twice its rest width.
    stage = new_stage(tmp_path / "in.usda", frames=(1, 36))
    handle = UsdGeom.Xform.Define(stage, "/Left")
    move = handle.AddTranslateOp()
    move.Set(Gf.Vec3d(0, 0, 0), 1)
    move.Set(Gf.Vec3d(-1.0, 0, 0), 12)
    cloth = add_grid_cloth(stage, "/Cloth", 8, 8, size=1.0, damping=2.0, stretchCompliance=0.02,
                           pinnedPoints=[8 * r + 7 for r in range(8)])
    cloth.GetPrim().GetAttribute("cloth:attachedPoints").Set([8 * r for r in range(8)])
    cloth.GetPrim().GetRelationship("cloth:attachmentTarget").SetTargets([Sdf.Path("/Left")])
    stage.GetRootLayer().Save()
    result = simulate(str(tmp_path / "in.usda"), str(tmp_path / "out.usdc"), device="cpu")
    final = result.metrics[-1]
    # The imposed 100% is shared: no row of edges tears (the boundary rows neck in,
    # so they stretch more than the middle), and the cloth comes to rest.
    assert 1.0 <= final.strain_max < 2.5
    # Stretched past 50%: the run says so, naming the file, the prim and the setting to raise.
    tearing = [w for w in result.warnings if "the solver is losing the cloth" in w]
    first = next(m for m in result.metrics if m.strain_max > 0.5)
    assert len(tearing) == 1 and tearing[0].startswith(f"{tmp_path / 'in.usda'}: /Cloth: edges stretched by ")
    assert f"at frame {first.frame} " in tearing[0] and tearing[0].endswith("raise cloth:substeps (now 10)")
    assert 0.3 < final.strain_mean < 0.7
    assert final.kinetic_energy < 1e-3  # J: it settled instead of ringing or blowing up
    out = Usd.Stage.Open(str(tmp_path / "out.usdc"))
    points = np.array(UsdGeom.Mesh(out.GetPrimAtPath("/Cloth")).GetPointsAttr().Get(36))
    middle = points[32:40]  # row 4, from the attached column to the pinned one
    span = np.linalg.norm(np.diff(middle, axis=0), axis=1)
    # One iteration per substep leaves the share uneven (measured: 71% to 134% along the row), not torn.
    assert span.sum() == pytest.approx(2.0, rel=0.05) and span.max() / span.min() < 1.5


def test_cloth_starting_through_a_sphere_leaves_it_in_one_frame_without_exploding():
    ball = Collider("/Ball", ColliderShape.SPHERE, np.eye(3), np.array([0.0, 0.0, 0.0]), np.array([0.3, 0, 0]),
                    0.0, 0.5)
    cloth = grid_cloth(16, 16, size=1.0)  # at y = 0, through the ball's centre
    positions, history, _ = run(cloth, 6, colliders=[ball])
    assert all(m.penetration_count == 0 for m in history[1:])
    assert max(m.kinetic_energy for m in history) < 0.2 * 9.81 * 1.0  # J: no more than a 1 m fall's worth


def test_cloth_pinned_through_a_closed_mesh_is_told_what_tore_it(tmp_path):
    # A 16 x 16 cloth of 1 m, pinned along its top row, through a closed 0.4 m box mesh: the
    # first frame pushes its 6 x 6 points inside the box (x and y = k / 15 - 0.5 within 0.2 of
    # the centre) out through the box's sides, and the pinned cloth tears. The run says both:
    # what started inside, and that the start, not the substeps, is what to mend first.
    stage = new_stage(tmp_path / "in.usda", frames=(1, 3))
    add_grid_cloth(stage, "/Cloth", 16, 16, size=1.0, pinnedPoints=list(range(240, 256)))
    box = add_mesh(stage, "/Box", *box_mesh((0.2, 0.2, 0.2)), cloth=False)
    box.GetPrim().ApplyAPI("ClothColliderAPI")
    stage.GetRootLayer().Save()
    result = simulate(str(tmp_path / "in.usda"), str(tmp_path / "out.usdc"), device="cpu")
    inside, tearing = result.warnings
    assert inside.startswith("36 cloth points start inside /Box, a closed mesh read as a solid")
    assert "the solver is losing the cloth: it started inside /Box (above): move it out, or read the mesh as a " \
           "shell, before you raise cloth:substeps (now 10)" in tearing


def test_zero_area_needle_triangles_and_duplicate_points_stay_finite():
    points = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 1], [0, 0, 1],
                       [0.5, 0, 0], [0.5, 0, 0],          # a duplicated point
                       [0.5, 0, 1e-7]], dtype=float)       # a needle tip
    triangles = np.array([[0, 4, 3], [4, 1, 2], [4, 2, 3], [0, 5, 4],  # [0, 5, 4] has zero area
                          [4, 6, 1]], dtype=np.int32)                   # a needle
    cloth = grid_cloth(points=points, triangles=triangles, pinned=[0, 3])
    positions, history, model = run(cloth, 24)
    assert np.isfinite(positions).all() and np.isfinite(model.particle_inv_mass).all()
    assert np.linalg.norm(positions[1] - points[1]) > 0.3  # the free corner swung down about the pins
    # The needle tip would weigh 1e-9 of the rest; it is clamped to a usable ratio.
    assert model.particle_mass.max() / model.particle_mass.min() < 300
    assert max(m.strain_max for m in history) < 0.25


def test_a_point_with_24_neighbours_is_coloured_and_solved():
    # A fan of 24 triangles around the centre point.
    angles = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    rim = np.stack([np.cos(angles), np.zeros(24), np.sin(angles)], axis=1)
    points = np.vstack([[0, 0, 0], rim])
    triangles = np.array([[0, 1 + (i + 1) % 24, 1 + i] for i in range(24)], dtype=np.int32)
    # Pinned at a rim point, so the centre moves: its 24 edges need 24 colours (a pinned
    # centre would need none of its own; nothing moves it).
    cloth = grid_cloth(points=points, triangles=triangles, pinned=[1])
    positions, history, model = run(cloth, 24, substeps=20)
    assert model.colour_count >= 24
    moving = model.particle_inv_mass > 0
    for start, end in zip(model.colour_offsets[:-1], model.colour_offsets[1:]):
        members = model.constraint_points[start:end].ravel()
        members = members[moving[members]]
        assert len(np.unique(members)) == len(members)
    assert history[-1].strain_max < 0.05


@pytest.mark.parametrize("shape", ["cube", "mesh"])
def test_a_1_mm_thin_collider_stops_a_falling_cloth(shape):
    if shape == "cube":
        slab = Collider("/Slab", ColliderShape.BOX, np.eye(3), np.array([0.0, -0.3, 0.0]),
                        np.array([1.0, 0.0005, 1.0]), 0.0, 0.5)
    else:
        points, counts, indices = box_mesh((1.0, 0.0005, 1.0))
        slab = Collider("/Slab", ColliderShape.MESH, np.eye(3), np.array([0.0, -0.3, 0.0]), np.zeros(3), 0.0, 0.5,
                        mesh_points=points, mesh_triangles=triangulate(np.array(counts), indices))
    cloth = grid_cloth(10, 10, size=0.8)
    positions, history, _ = run(cloth, 24, colliders=[slab])
    assert positions[:, 1].min() > -0.3 + 0.0005 + 0.005 - 1e-4  # resting on top, at the contact distance
    assert all(m.penetration_count == 0 for m in history)


def test_a_thousand_undamped_frames_gain_less_than_one_percent_energy():
    # Energy is measured against the swing's own scale, the potential energy it trades
    # (the cloth starts level with the pins, so its start energy is about zero).
    cloth = grid_cloth(8, 8, size=0.5, pinned=[0, 7], damping=0.0)
    _, history, _ = run(cloth, 1000, measure_every=10)
    start = history[0].total_energy
    scale = max(m.potential_energy for m in history) - min(m.potential_energy for m in history)
    assert scale > 0.05  # J: it really swings (0.05 kg falling about 0.3 m)
    assert max(m.total_energy for m in history) - start < 0.01 * scale


def test_nan_in_the_input_is_a_clear_error(tmp_path):
    stage = new_stage(tmp_path / "in.usda")
    add_mesh(stage, "/Cloth", [(0, 0, 0), (1, 0, 0), (0, 0, float("nan"))], [3], [0, 1, 2])
    stage.GetRootLayer().Save()
    with pytest.raises(UsdClothError, match=r"</Cloth>\.points: point 2 is NaN or infinite"):
        read_stage(tmp_path / "in.usda")
