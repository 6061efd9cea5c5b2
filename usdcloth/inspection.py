"""``usdcloth inspect``: what a stage will simulate, and what is wrong with it."""

from __future__ import annotations

import numpy as np

from .air import AIR_LAUNCHES
from .errors import UsdClothError
from .mesh_topology import oriented_across_seams
from .mesh_colliders import mesh_join_gap
from .model import ANCHORED, BEND, LONG_RANGE, STITCH, STRETCH, TETHER, build_model
from .reader import ReadOptions, read_stage
from .scene import Collider, ColliderShape, Scene, contact_strain_limit_runs, started_inside_warning
from .launch_plan import describe_cuda_launches

_DIMENSION_NAMES = {
    ColliderShape.PLANE: (),
    ColliderShape.SPHERE: ("radius",),
    ColliderShape.BOX: ("half x", "half y", "half z"),
    ColliderShape.CAPSULE: ("radius", "half spine"),
    ColliderShape.CYLINDER: ("radius", "half height"),
    ColliderShape.MESH: (),
    ColliderShape.FRUSTUM: ("bottom radius", "top radius", "half height"),
    ColliderShape.TAPERED_CAPSULE: ("bottom radius", "top radius", "half spine"),
}


def _mesh_form(points: np.ndarray, triangles: np.ndarray, gap: float, volume: str = "auto") -> str:
    """Closed or open, and in how many pieces: each piece of an open mesh has a front of its own
    (``mesh_topology.oriented_across_seams``, pieces less than ``gap`` [m] apart joined), which the pass
    keeps points on from where they started; and what cloth:collider:meshVolume (``volume``)
    makes of it where it is not ``auto``."""
    seamed = oriented_across_seams(points, triangles, gap)
    pieces = len(np.unique(seamed.pieces))
    if seamed.closed:
        form = "closed" + (f", {pieces} shells" if pieces > 1 else "")
        return form + (", a shell with no inside (cloth:collider:meshVolume)" if volume == "shell" else "")
    if volume == "solid":
        return "open, a solid with its holes taken as closed (cloth:collider:meshVolume)"
    form = "open" + (f", {pieces} pieces, each with a front of its own" if pieces > 1 else "")
    panels = len(np.unique(seamed.welded_pieces))
    if panels > pieces:  # what the gaps' joins made of it, so that a TD sees why a seam holds
        form += f" ({panels} panels joined across gaps under {1000 * gap:.3g} mm)"
    return form


def _describe_collider(collider: Collider, cloth_thickness: float) -> str:
    """One line on ``collider``; a mesh's pieces joined across gaps as the model joins them
    (``mesh_colliders.mesh_join_gap`` of ``cloth_thickness`` [m], the thickest cloth's)."""
    names = _DIMENSION_NAMES[collider.shape]
    dims = ", ".join(f"{name} {value:.4g} m" for name, value in zip(names, collider.dimensions))
    centre = ", ".join(f"{v:.4g}" for v in collider.translation)
    if collider.shape == ColliderShape.MESH:
        form = _mesh_form(collider.mesh_points, collider.mesh_triangles, mesh_join_gap(collider, cloth_thickness),
                          collider.mesh_volume)
        dims = f"{len(collider.mesh_triangles)} triangles{_face_notes(collider.face_notes)}, {form}"
    how = ["deforming"] if collider.deforming else ["animated"] if collider.animated else []
    if collider.skinned_by:
        how.append(f"skinned by UsdSkel's {collider.skinned_by}")
    motion = f" ({', '.join(how)})" if how else ""
    return (f"  collider {collider.path}: {collider.shape.name.lower().replace('_', ' ')}{motion} at ({centre}) m"
            f"{', ' + dims if dims else ''}; thickness {collider.thickness:.4g} m, friction {collider.friction:g}"
            f"{_no_collision_with(collider.filtered_paths)}")


def _face_notes(notes: tuple) -> str:
    """What the reader did to a mesh's faces (``face_notes``), each in parentheses ('' for none)."""
    return "".join(f" ({note})" for note in notes)


def _no_collision_with(paths: tuple, why: str = "physics:filteredPairs") -> str:
    """A cloth's or collider's filtered pairs (``filtered_paths``), or the colliders a cloth's
    collision groups keep it from (``why`` "collision groups"), for its line ('' for none)."""
    return f"; no collision with {', '.join(paths)} ({why})" if paths else ""


def _points_inside(collider: Collider, points: np.ndarray) -> int:
    """How many of ``points`` (N, 3) [m, world, at the start] lie inside ``collider`` where the model
    reads it as a closed mesh (``kernels/mesh_inside.py``); 0 for any other collider."""
    if collider.shape != ColliderShape.MESH or not collider.mesh_closed or len(points) == 0:
        return 0
    from .kernels import mesh_inside
    from .warp_runtime import init_warp

    wp = init_warp()
    local = (np.asarray(points, dtype=np.float64) - collider.translations[0]) @ collider.rotations[0]
    mesh = wp.Mesh(points=wp.array(collider.mesh_points.astype(np.float32), dtype=wp.vec3, device="cpu"),
                   indices=wp.array(collider.mesh_triangles.astype(np.int32).reshape(-1), dtype=wp.int32,
                                    device="cpu"),
                   support_winding_number=collider.mesh_holes)
    inside = wp.zeros(len(local), dtype=int, device="cpu")
    wp.launch(mesh_inside.inside_mesh, dim=len(local), device="cpu",
              inputs=[mesh.id, collider.mesh_inside_code,
                      wp.array(local.astype(np.float32), dtype=wp.vec3, device="cpu")],
              outputs=[inside])
    return int(inside.numpy().sum())


def _start_motion(cloth) -> str:
    """How fast a cloth starts, and why, for its line ('' at rest)."""
    speed = float(np.linalg.norm(cloth.velocities, axis=1).max()) if len(cloth.velocities) else 0.0
    if speed == 0.0:
        return ""
    why = {"authored": "its velocities", "animation": "moving with its animation",
           "attachment": f"riding with {cloth.attachment_target}"}[cloth.velocities_source]
    return f"; starts at up to {speed:.3g} m/s ({why})"


def _letting_go(cloth, start_frame: int) -> str:
    """When and how many of a cloth's pinned and attached points let go, for its line ('' for never)."""
    if cloth.release_frame is None:
        return ""
    count = len(cloth.released_points)
    return f"; {count} of them let{'s' if count == 1 else ''} go at frame {start_frame + cloth.release_frame}"


def _in_the_air(cloth) -> str:
    """A cloth's drag and lift in the air (cloth:drag, cloth:lift), for its line ('' for none)."""
    if cloth.drag == 0 and cloth.lift == 0:
        return ""
    return f"; in the air: drag {cloth.drag:g}, lift {cloth.lift:g}"


def _wind(wind: np.ndarray, turbulence) -> str:
    """The scene's wind (cloth:wind, (K, 3) [m/s]) and its eddies (a ``scene.Turbulence``) for the
    stage's settings line ('' for still air)."""
    if not np.any(wind != 0):
        return ""
    if len(wind) == 1:
        text = f"; wind ({', '.join(f'{v:.4g}' for v in wind[0])}) m/s"
    else:
        speeds = np.linalg.norm(wind, axis=1)
        text = f"; wind time-sampled, {speeds.min():.4g} to {speeds.max():.4g} m/s"
    if turbulence.intensity > 0:
        text += (f", turbulence {turbulence.intensity:g} (eddies {turbulence.eddy_size:.4g} m, "
                 f"seed {turbulence.seed})")
    return text


def _seams_between(model) -> list[str]:
    """A line for each pair of cloths that seam stitches join (cloth:weldCoincidentPoints), with how
    many points, and for each cloth stitched to itself (an unwelded seam in one mesh)."""
    stitches = model.constraint_points[model.constraint_kind == STITCH]
    if not len(stitches):
        return []
    cloth_of = model.point_cloths()[stitches]
    pairs, counts = np.unique(np.sort(cloth_of, axis=1), axis=0, return_counts=True)
    return [f"  seam: {model.cloths[a].path} stitched to "
            f"{'itself' if a == b else model.cloths[b].path} at {count} point{'s' if count != 1 else ''}"
            for (a, b), count in zip(pairs.tolist(), counts.tolist())]


def inspect_report(path: str, options: ReadOptions | None = None) -> tuple[str, bool]:
    """Return (report text, ok). ``ok`` is False when the stage has problems."""
    options = options or ReadOptions()
    options.strict = False
    scene: Scene = read_stage(path, options)
    info, settings = scene.stage, scene.settings
    gravity = ", ".join(f"{g:.4g}" for g in settings.gravity)
    unlimited = bool(scene.colliders) and not contact_strain_limit_runs(settings.contact_strain_limit,
                                                                        settings.method, True)
    lines = [
        f"stage {info.path}: metersPerUnit {info.meters_per_unit:g}, upAxis {info.up_axis}",
        f"  frames {info.frames[0]}:{info.frames[1]} at {info.time_codes_per_second:g} fps; "
        f"{settings.substeps} substeps x {settings.iterations} iterations ({settings.method}"
        f"{', no contact strain limit' if unlimited else ''}"
        f"{', coarse levels not carried down' if not settings.coarse_prolongation else ''}"
        f"{f', max strain {100 * settings.max_strain:g}%: frames past it run again at 2x, 4x, 8x the substeps' if settings.max_strain > 0 else ''}"
        f"); gravity ({gravity}) m/s^2{_wind(scene.wind, scene.turbulence)}",
    ]
    for cloth in scene.cloths:
        pins_follow = " (following the prim's animation)" if cloth.pin_animation is not None else ""
        lines.append(
            f"  cloth {cloth.path}: {len(cloth.points)} points, {len(cloth.triangles)} triangles"
            f"{_face_notes(cloth.face_notes)}, "
            f"{len(cloth.pinned_points)} pinned{pins_follow}; density {cloth.density:g} kg/m^2, "
            f"stretch compliance {cloth.stretch_compliance:g} m/N, bend compliance {cloth.bend_compliance:g} m/N, "
            f"damping {cloth.damping:g} 1/s, thickness {cloth.thickness:.4g} m, friction {cloth.friction:g}"
            + (f"; {len(cloth.attached_points)} attached to {cloth.attachment_target}" if cloth.attachment_target
               else "")
            + ("; self-collision" if cloth.self_collision else "")
            + _in_the_air(cloth)
            + _start_motion(cloth)
            + _letting_go(cloth, info.frames[0])
            + _no_collision_with(cloth.filtered_paths)
            + _no_collision_with(cloth.group_filtered_paths, "collision groups"))
    lines.extend(_describe_collider(c, scene.thickest_cloth) for c in scene.colliders)
    problems = list(scene.problems)
    if scene.cloths and not problems:
        try:
            model = build_model(scene)
            sizes = np.diff(model.colour_offsets)
            kinds = np.bincount(model.constraint_kind, minlength=STITCH + 1)
            stitched = f", {kinds[STITCH]} seam stitches" if kinds[STITCH] else ""
            lines.append(f"  model: {model.particle_count} points, {model.constraint_count} constraints "
                         f"({kinds[STRETCH]} stretch, {kinds[BEND]} bending, {kinds[ANCHORED]} long-range up to anchors, "
                         f"{kinds[TETHER]} tethers, {kinds[LONG_RANGE]} coarse-level{stitched}) in "
                         f"{model.colour_count} colours ({sizes.min()}..{sizes.max()} each), "
                         f"mass {model.particle_mass.sum():.4g} kg"
                         + (f"; edges and hinges coloured one grid direction at a time: "
                            f"{', '.join(model.cloths_by_direction)}" if model.cloths_by_direction else ""))
            lines.extend(_seams_between(model))
            if model.constraint_count:
                air = (f"; the air's {len(AIR_LAUNCHES)} launches a substep before the prediction "
                       f"({', '.join(AIR_LAUNCHES)})" if model.has_air else "")
                lines.append(f"  on CUDA: {describe_cuda_launches(model, settings.method, settings.iterations)}{air}")
            kept = {path for c in model.colliders for path in (c.merged_paths or (c.path,))}
            unmet = [c.path for c in scene.colliders if c.path not in kept]
            if unmet:  # every cloth's filtered pairs keep it from them: no collision pass for them
                lines.append(f"  left out, no cloth collides with them (filtered pairs or collision groups): {', '.join(unmet)}")
            for j, collider in enumerate(model.colliders):
                if collider.merged_paths:  # prims whose meshes meet: one surface to the cloth
                    lines.append(f"  one surface, meshes that meet along seams or gaps: "
                                 f"{', '.join(collider.merged_paths)}")
                points = model.particle_position
                if model.collision_ignored is not None:  # the points of the cloths that collide with it
                    points = points[~model.collision_ignored[model.point_cloths(), j]]
                inside = _points_inside(collider, points)
                if inside:
                    scene.warnings.append(started_inside_warning(inside, collider.label))
        except UsdClothError as exc:
            problems.append(str(exc))
    lines.extend(f"  warning: {w}" for w in scene.warnings)
    lines.extend(f"  problem: {p}" for p in problems)
    lines.append(f"  {len(problems)} problem{'s' if len(problems) != 1 else ''}")
    return "\n".join(lines), not problems
