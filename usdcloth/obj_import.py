"""``usdcloth import-obj``: Wavefront OBJ -> a USD stage of meshes, optionally marked
as cloth or colliders.

Reads ``v`` (x y z, extra values ignored), ``vt``, ``vn`` and ``f`` with any of
v, v/vt, v//vn, v/vt/vn, negative (relative) indices and n-gons; ``o`` and ``g``
start a new mesh prim. Normals become faceVarying ``normals``, texture
coordinates an indexed faceVarying ``primvars:st``. Materials, smoothing groups,
lines and points are skipped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import UsdClothError
from .writer import check_output_path, export_layer_atomically

_SKIPPED = {"s", "usemtl", "mtllib", "l", "p", "vp", "cstype", "deg", "curv", "surf", "parm", "end", "maplib",
            "usemap", "shadow_obj", "trace_obj", "bevel", "c_interp", "d_interp", "lod"}


@dataclass
class ObjGroup:
    name: str
    corners: list = field(default_factory=list)  # per face: [(v, vt or -1, vn or -1), ...]


@dataclass
class ObjData:
    positions: np.ndarray  # (n, 3)
    texcoords: np.ndarray  # (t, 2)
    normals: np.ndarray  # (m, 3)
    groups: list[ObjGroup]


def parse_obj(path: str) -> ObjData:
    """Parse an OBJ file; a malformed line raises UsdClothError naming its line number."""
    positions, texcoords, normals = [], [], []
    groups: list[ObjGroup] = []
    current = None
    try:
        text = Path(path).read_text(encoding="utf-8", errors="replace")
    except FileNotFoundError:
        raise UsdClothError("no such file", file=path) from None
    except OSError as exc:
        raise UsdClothError(f"cannot read ({exc.strerror})", file=path) from None

    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        keyword, *fields = line.split()

        def fail(message):
            return UsdClothError(f"line {number}: {message}: {raw.strip()!r}", file=path)

        def numbers(count_min, count_max):
            if not count_min <= len(fields) <= count_max:
                raise fail(f"'{keyword}' needs {count_min} to {count_max} numbers")
            try:
                values = [float(f) for f in fields]
            except ValueError:
                raise fail("not a number") from None
            if not all(math.isfinite(v) for v in values):
                raise fail("NaN or infinite value")
            return values

        if keyword == "v":
            positions.append(numbers(3, 7)[:3])  # x y z [w | r g b [a]]
        elif keyword == "vt":
            texcoords.append((numbers(1, 3) + [0.0])[:2])
        elif keyword == "vn":
            normals.append(numbers(3, 3))
        elif keyword in ("o", "g"):
            name = " ".join(fields) or keyword
            current = ObjGroup(name)
            groups.append(current)
        elif keyword == "f":
            if len(fields) < 3:
                raise fail("a face needs at least 3 vertices")
            corners = []
            for item in fields:
                parts = item.split("/")
                if len(parts) > 3 or parts[0] == "":
                    raise fail(f"bad face vertex {item!r}")
                resolved = []
                for slot, (token, pool) in enumerate(zip(parts + ["", ""], (positions, texcoords, normals))):
                    if slot >= len(parts) or token == "":
                        resolved.append(-1)
                        continue
                    try:
                        index = int(token)
                    except ValueError:
                        raise fail(f"bad index {token!r}") from None
                    index = index - 1 if index > 0 else len(pool) + index
                    if not 0 <= index < len(pool) or token in ("0", "-0"):
                        raise fail(f"index {token} is out of range ({len(pool)} defined so far)")
                    resolved.append(index)
                corners.append(tuple(resolved))
            if current is None:
                current = ObjGroup("mesh")
                groups.append(current)
            current.corners.append(corners)
        elif keyword not in _SKIPPED:
            raise fail(f"unknown keyword {keyword!r}")
    groups = [g for g in groups if g.corners]
    if not groups:
        raise UsdClothError("no faces", file=path)
    return ObjData(np.array(positions, dtype=float).reshape(-1, 3), np.array(texcoords, dtype=float).reshape(-1, 2),
                   np.array(normals, dtype=float).reshape(-1, 3), groups)


def _author_group(stage, path, data: ObjData, group: ObjGroup):
    from pxr import Sdf, UsdGeom, Vt

    corners = np.array([c for face in group.corners for c in face], dtype=np.int64).reshape(-1, 3)
    counts = [len(face) for face in group.corners]
    used, local_index = np.unique(corners[:, 0], return_inverse=True)
    mesh = UsdGeom.Mesh.Define(stage, path)
    points = data.positions[used]
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(points.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(counts)
    mesh.CreateFaceVertexIndicesAttr(local_index.astype(np.int32).tolist())
    mesh.CreateExtentAttr(Vt.Vec3fArray.FromNumpy(np.stack([points.min(0), points.max(0)]).astype(np.float32)))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    if (corners[:, 2] >= 0).all():
        mesh.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(data.normals[corners[:, 2]].astype(np.float32)))
        mesh.SetNormalsInterpolation(UsdGeom.Tokens.faceVarying)
    if (corners[:, 1] >= 0).all():
        used_st, st_index = np.unique(corners[:, 1], return_inverse=True)
        st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                                     UsdGeom.Tokens.faceVarying)
        st.Set(Vt.Vec2fArray.FromNumpy(data.texcoords[used_st].astype(np.float32)))
        st.SetIndices(Vt.IntArray.FromNumpy(st_index.astype(np.int32)))
    return mesh


def import_obj(input_path: str, output_path: str, *, mark: str | None = None, up_axis: str = "Y",
               meters_per_unit: float = 1.0) -> list[str]:
    """Write the OBJ's groups as Mesh prims under /World of a new stage at ``output_path``.

    ``mark`` is None, "cloth" (ClothAPI on every mesh) or "collider" (ClothColliderAPI).
    Returns the prim paths written.
    """
    from pxr import Tf, Usd, UsdGeom

    import usdcloth  # noqa: F401  (the schema, for ApplyAPI)

    out = check_output_path(output_path, input_path)
    if not (meters_per_unit > 0 and math.isfinite(meters_per_unit)):
        raise UsdClothError(f"--meters-per-unit must be > 0, got {meters_per_unit}")
    data = parse_obj(input_path)
    stage = Usd.Stage.CreateInMemory(out.name)
    UsdGeom.SetStageUpAxis(stage, up_axis)
    UsdGeom.SetStageMetersPerUnit(stage, meters_per_unit)
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    paths, taken = [], set()
    for group in data.groups:
        name = Tf.MakeValidIdentifier(group.name)
        unique, suffix = name, 1
        while unique in taken:
            suffix += 1
            unique = f"{name}_{suffix}"
        taken.add(unique)
        mesh = _author_group(stage, f"/World/{unique}", data, group)
        if mark == "cloth":
            mesh.GetPrim().ApplyAPI("ClothAPI")
        elif mark == "collider":
            mesh.GetPrim().ApplyAPI("ClothColliderAPI")
        paths.append(f"/World/{unique}")
    export_layer_atomically(stage.GetRootLayer(), out)
    return paths
