"""``usdcloth import-obj``: OBJ features kept, malformed lines reported by number."""

import numpy as np
import pytest
from pxr import Usd, UsdGeom

from usdcloth.reader import read_stage

OBJ = """# two objects
mtllib scene.mtl
o Flag
v 0 0 0
v 1 0 0
v 1 1 0 0.5 0.5 0.5
v 0 1 0
v 0.5 1.5 0
vt 0 0
vt 1 0
vt 1 1
vt 0 1
vt 0.5 1
vn 0 0 1
usemtl red
s off
f 1/1/1 2/2/1 3/3/1 5/5/1 4/4/1
g Tri angle
v 2 0 0
v 3 0 0
v 2 1 0
f -3//1 -2//1 -1//1
"""


def write(tmp_path, text, name="in.obj"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_groups_ngons_slashes_negative_indices_normals_and_uvs(tmp_path, run_cli):
    code, out, err = run_cli("import-obj", write(tmp_path, OBJ), "-o", tmp_path / "out.usda", "--cloth",
                             "--up-axis", "Z", "--meters-per-unit", "0.01")
    assert code == 0, err
    assert out.strip() == f"wrote 2 meshes (/World/Flag, /World/Tri_angle) -> {tmp_path / 'out.usda'}"
    stage = Usd.Stage.Open(str(tmp_path / "out.usda"))
    assert UsdGeom.GetStageUpAxis(stage) == "Z" and UsdGeom.GetStageMetersPerUnit(stage) == 0.01
    flag = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Flag"))
    assert list(flag.GetFaceVertexCountsAttr().Get()) == [5]
    assert list(flag.GetFaceVertexIndicesAttr().Get()) == [0, 1, 2, 4, 3]
    assert np.array(flag.GetPointsAttr().Get())[2].tolist() == [1, 1, 0]  # vertex colours dropped
    assert flag.GetNormalsInterpolation() == "faceVarying" and len(flag.GetNormalsAttr().Get()) == 5
    st = UsdGeom.PrimvarsAPI(flag).GetPrimvar("st")
    assert st.GetInterpolation() == "faceVarying"
    np.testing.assert_allclose(np.array(st.ComputeFlattened()), [[0, 0], [1, 0], [1, 1], [0.5, 1], [0, 1]])
    tri = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Tri_angle"))
    np.testing.assert_allclose(np.array(tri.GetPointsAttr().Get()), [[2, 0, 0], [3, 0, 0], [2, 1, 0]])
    assert not UsdGeom.PrimvarsAPI(tri).GetPrimvar("st").IsDefined()
    assert flag.GetPrim().HasAPI("ClothAPI") and tri.GetPrim().HasAPI("ClothAPI")
    scene = read_stage(tmp_path / "out.usda")  # and it is ready to simulate
    assert [c.path for c in scene.cloths] == ["/World/Flag", "/World/Tri_angle"]
    assert len(scene.cloths[0].triangles) == 3


def test_collider_mark_and_no_mark(tmp_path, run_cli):
    source = write(tmp_path, OBJ)
    assert run_cli("import-obj", source, "-o", tmp_path / "c.usdc", "--collider")[0] == 0
    assert run_cli("import-obj", source, "-o", tmp_path / "plain.usda")[0] == 0
    marked_stage, plain_stage = Usd.Stage.Open(str(tmp_path / "c.usdc")), Usd.Stage.Open(str(tmp_path / "plain.usda"))
    marked, plain = marked_stage.GetPrimAtPath("/World/Flag"), plain_stage.GetPrimAtPath("/World/Flag")
    assert marked.HasAPI("ClothColliderAPI") and not plain.GetAppliedSchemas()


def test_faces_before_any_group_go_to_one_mesh(tmp_path, run_cli):
    code, out, _ = run_cli("import-obj", write(tmp_path, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"), "-o",
                           tmp_path / "o.usda")
    assert code == 0 and "(/World/mesh)" in out


@pytest.mark.parametrize("text, expected", [
    ("v 0 0\n", "line 1: 'v' needs 3 to 7 numbers: 'v 0 0'"),
    ("v 0 0 zero\n", "line 1: not a number: 'v 0 0 zero'"),
    ("v 0 0 0\nv 1 0 0\nf 1 2\n", "line 3: a face needs at least 3 vertices: 'f 1 2'"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", "line 4: index 4 is out of range (3 defined so far): 'f 1 2 4'"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 0\n", "line 4: index 0 is out of range"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/1 2/1 3/1\n", "line 4: index 1 is out of range (0 defined so far)"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/2/3/4 2 3\n", "line 4: bad face vertex '1/2/3/4'"),
    ("v 0 0 0\nbogus 1\n", "line 2: unknown keyword 'bogus'"),
    ("v nan 0 0\n", "line 1: NaN or infinite value"),
    ("# nothing\nv 0 0 0\n", "no faces"),
])
def test_malformed_lines_are_reported_with_their_number(tmp_path, run_cli, text, expected):
    code, out, err = run_cli("import-obj", write(tmp_path, text), "-o", tmp_path / "o.usda")
    assert code == 2 and out == ""
    line, = err.strip().splitlines()
    assert line.startswith("usdcloth: error: ") and "in.obj: " in line and expected in line
    assert not (tmp_path / "o.usda").exists()


def test_missing_obj_and_bad_units(tmp_path, run_cli):
    code, _, err = run_cli("import-obj", tmp_path / "none.obj", "-o", tmp_path / "o.usda")
    assert code == 2 and "none.obj: no such file" in err
    code, _, err = run_cli("import-obj", write(tmp_path, OBJ), "-o", tmp_path / "o.usda", "--meters-per-unit",
                           "-1")
    assert code == 2 and "--meters-per-unit must be > 0" in err
