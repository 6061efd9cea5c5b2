"""UsdPhysics filtered pairs: a cloth and a collider that FilteredPairsAPI names do not collide."""

import numpy as np
from conftest import add_grid_cloth, add_mesh, new_stage
from pxr import Gf, Usd, UsdGeom, UsdPhysics

from usdcloth.model import build_model, filtered_pairs
from usdcloth.reader import read_stage
from usdcloth.scene import Collider, ColliderShape
from usdcloth.shapes import quad_grid
from usdcloth.simulate import simulate


def two_cloths_stage(path, *, filter_on: str):
    """Two 10 cm cloths 0.5 m over a ball (a Sphere, r 0.3) and a floor mesh 1 m below it: /A over the
    ball's top, /Group/B beside it over the floor. ``filter_on``: "cloth" (/A's FilteredPairsAPI names
    the ball, /Group/B's names /Floor) or "collider" (the ball's names /A, the floor's names /Group)."""
    stage = new_stage(path, frames=(1, 24))
    ball = UsdGeom.Sphere.Define(stage, "/Ball")
    ball.CreateRadiusAttr(0.3)
    ball.GetPrim().ApplyAPI("ClothColliderAPI")
    floor = add_mesh(stage, "/Floor", *quad_grid(2, 2, 4.0, 4.0), cloth=False)
    floor.AddTranslateOp().Set(Gf.Vec3d(0.0, -1.0, 0.0))
    floor.AddRotateXOp().Set(-90.0)
    floor.GetPrim().ApplyAPI("ClothColliderAPI")
    UsdGeom.Xform.Define(stage, "/Group")
    cloths = {}
    for cloth_path, x in (("/A", 0.0), ("/Group/B", 1.0)):
        cloth = add_grid_cloth(stage, cloth_path, 3, 3, size=0.1)
        cloth.AddTranslateOp().Set(Gf.Vec3d(x, 0.5, 0.0))
        cloth.AddRotateXOp().Set(-90.0)
        cloths[cloth_path] = cloth.GetPrim()
    if filter_on in ("groups", "inverted groups"):
        collision_groups(stage, inverted=filter_on == "inverted groups")
        stage.GetRootLayer().Save()
        return path
    pairs = ({cloths["/A"]: "/Ball", cloths["/Group/B"]: "/Floor"} if filter_on == "cloth"
             else {ball.GetPrim(): "/A", floor.GetPrim(): "/Group"})
    for prim, target in pairs.items():
        UsdPhysics.FilteredPairsAPI.Apply(prim).CreateFilteredPairsRel().SetTargets([target])
    stage.GetRootLayer().Save()
    return path


def collision_groups(stage, *, inverted: bool):
    """The same filters as UsdPhysics collision groups: /A's group filters the ball's, /Group's
    (holding /Group/B) filters the floor's; ``inverted``: each cloth's group names the group it
    does collide with instead (physics:invertFilteredGroups), the floor's for /A, the ball's for B."""
    def group(path, members):
        made = UsdPhysics.CollisionGroup.Define(stage, path)
        made.GetCollidersCollectionAPI().CreateIncludesRel().SetTargets(members)
        return made

    balls, floors = group("/Groups/Balls", ["/Ball"]), group("/Groups/Floors", ["/Floor"])
    for path, members, filtered, kept in (("/Groups/A", ["/A"], balls, floors),
                                          ("/Groups/B", ["/Group"], floors, balls)):
        made = group(path, members)
        made.CreateFilteredGroupsRel().SetTargets([(kept if inverted else filtered).GetPath()])
        if inverted:
            made.CreateInvertFilteredGroupsAttr(True)


def heights(out_path, cloth, time):
    stage = Usd.Stage.Open(str(out_path))  # held while its prims are read
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(cloth))
    local = np.array(mesh.GetPointsAttr().Get(time), dtype=float)
    matrix = np.array(mesh.ComputeLocalToWorldTransform(time)).reshape(4, 4)
    return (local @ matrix[:3, :3] + matrix[3, :3])[:, 1]


def test_filtered_pairs_from_either_side_do_not_collide(tmp_path):
    # /A ignores the ball and /Group/B the floor, named on the cloths or on the colliders (by an
    # ancestor, /Group), or by collision groups (filtering, or inverted: colliding only with): /A falls through the ball and lands on the floor at the contact distance,
    # B falls through the floor; the metrics count no point inside a collider it ignores.
    for side in ("cloth", "collider", "groups", "inverted groups"):
        source = two_cloths_stage(tmp_path / f"{side.replace(' ', '_')}.usda", filter_on=side)
        scene = read_stage(str(source))
        model = build_model(scene)
        row = {c.path: k for k, c in enumerate(model.cloths)}
        column = {c.path: k for k, c in enumerate(model.colliders)}
        ignored = model.collision_ignored[[row["/A"], row["/Group/B"]]][:, [column["/Ball"], column["/Floor"]]]
        assert ignored.tolist() == [[True, False], [False, True]], side  # (A, B) x (ball, floor)
        out = tmp_path / f"{side.replace(' ', '_')}.usdc"
        result = simulate(str(source), str(out), device="cpu")
        a, b = heights(out, "/A", 24), heights(out, "/Group/B", 24)
        np.testing.assert_allclose(a, -1.0 + 0.005, atol=2e-4)  # on the floor, through the ball
        assert b.max() < -2.0  # through the floor: 1 s of free fall from 0.5 m is 4.9 m
        assert all(m.penetration_count == 0 for m in result.metrics), side


def test_without_filters_both_cloths_collide_and_the_model_holds_no_table(tmp_path):
    source = two_cloths_stage(tmp_path / "plain.usda", filter_on="cloth")
    stage = Usd.Stage.Open(str(source))
    for path in ("/A", "/Group/B"):
        stage.GetPrimAtPath(path).RemoveAPI(UsdPhysics.FilteredPairsAPI)
    stage.GetRootLayer().Save()
    scene = read_stage(str(source))
    assert build_model(scene).collision_ignored is None  # no work for a feature no prim asks for
    out = tmp_path / "plain.usdc"
    simulate(str(source), str(out), device="cpu")
    assert heights(out, "/A", 24).min() > 0.29  # on the ball
    np.testing.assert_allclose(heights(out, "/Group/B", 24), -1.0 + 0.005, atol=2e-4)  # on the floor


def test_a_merged_surface_is_filtered_only_where_every_prim_of_it_is():
    # Two floor panels merged into one surface (merged_paths): a cloth that filters one panel, or
    # whose filter names one panel's parent only, still meets the surface; one that names both
    # panels, or a prim above both, does not (by filtered pairs or by collision groups).
    class Cloth:
        def __init__(self, path, filtered=(), groups=()):
            self.path, self.filtered_paths, self.group_filtered_paths = path, tuple(filtered), tuple(groups)

    merged = Collider("/Floors/Panel0", ColliderShape.MESH, np.eye(3), np.zeros(3), np.zeros(3), 0.0, 0.5,
                      merged_paths=("/Floors/Panel0", "/Other/Panel1"))
    ball = Collider("/Ball", ColliderShape.SPHERE, np.eye(3), np.zeros(3), np.array([0.3, 0, 0]), 0.0, 0.5,
                    filtered_paths=("/Cloths",))
    cloths = [Cloth("/Cloths/A", ["/Floors/Panel0"]), Cloth("/Cloths/B", ["/Floors", "/Other"]),
              Cloth("/C", ["/Floors"]), Cloth("/D")]
    assert filtered_pairs(cloths, [merged, ball]).tolist() == [[False, True], [True, True], [False, False],
                                                                [False, False]]
    assert filtered_pairs([Cloth("/D")], [merged]) is None
    # The same through collision groups, which name each collider prim their groups filter.
    grouped = [Cloth("/E", groups=["/Floors/Panel0"]), Cloth("/F", groups=["/Floors/Panel0", "/Other/Panel1"])]
    assert filtered_pairs(grouped, [merged]).tolist() == [[False], [True]]


def test_inspect_names_the_filtered_pairs(tmp_path):
    from usdcloth.inspection import inspect_report

    report, ok = inspect_report(str(two_cloths_stage(tmp_path / "s.usda", filter_on="collider")))
    assert ok
    assert "collider /Ball: sphere at (0, 0, 0) m, radius 0.3 m; thickness 0 m, friction 0.5; no collision with /A " \
           "(physics:filteredPairs)" in report
    assert "no collision with /Group (physics:filteredPairs)" in report


def test_a_collider_that_every_cloth_filters_is_left_out_of_the_model(tmp_path):
    # Both cloths filter the ball: no pass tests it at all (the proxy sample's render mesh), and
    # inspect says so; a cloth attached to it keeps it (its surface or pose is followed).
    from usdcloth.inspection import inspect_report

    source = two_cloths_stage(tmp_path / "s.usda", filter_on="cloth")
    stage = Usd.Stage.Open(str(source))
    UsdPhysics.FilteredPairsAPI(stage.GetPrimAtPath("/Group/B")).GetFilteredPairsRel().SetTargets(["/Ball"])
    stage.GetRootLayer().Save()
    model = build_model(read_stage(str(source)))
    assert [c.path for c in model.colliders] == ["/Floor"] and model.collision_ignored is None
    report, ok = inspect_report(str(source))
    assert ok and "left out, no cloth collides with them (filtered pairs or collision groups): /Ball" in report
    b = stage.GetPrimAtPath("/Group/B")
    b.GetAttribute("cloth:attachedPoints").Set([0])
    b.GetRelationship("cloth:attachmentTarget").SetTargets(["/Ball"])
    stage.GetRootLayer().Save()
    model = build_model(read_stage(str(source)))
    assert sorted(c.path for c in model.colliders) == ["/Ball", "/Floor"] and model.collision_ignored.any()


def test_inspect_names_the_colliders_a_cloths_collision_groups_keep_it_from(tmp_path):
    from usdcloth.inspection import inspect_report

    report, ok = inspect_report(str(two_cloths_stage(tmp_path / "s.usda", filter_on="groups")))
    assert ok
    assert "no collision with /Ball (collision groups)" in report  # /A's line
    assert "no collision with /Floor (collision groups)" in report  # /Group/B's


def test_collision_groups_of_one_merge_group_filter_as_one(tmp_path):
    # /Groups/Balls and a second group holding the floor share physics:mergeGroup "props": /A's
    # group filters "props" through the ball's group alone, and so meets neither the ball nor the floor.
    stage = Usd.Stage.Open(str(two_cloths_stage(tmp_path / "s.usda", filter_on="groups")))
    UsdPhysics.CollisionGroup(stage.GetPrimAtPath("/Groups/Balls")).CreateMergeGroupNameAttr("props")
    extra = UsdPhysics.CollisionGroup.Define(stage, "/Groups/MoreProps")
    extra.CreateMergeGroupNameAttr("props")
    extra.GetCollidersCollectionAPI().CreateIncludesRel().SetTargets(["/Floor"])
    stage.GetRootLayer().Save()
    kept_from = {cloth.path: cloth.group_filtered_paths for cloth in read_stage(str(tmp_path / "s.usda")).cloths}
    assert kept_from == {"/A": ("/Ball", "/Floor"), "/Group/B": ("/Floor",)}
