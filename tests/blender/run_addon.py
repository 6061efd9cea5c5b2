"""Runs inside Blender's Python (the bpy package): installs the usdcloth extension zip,
marks a plane as cloth (pinned edge) and a sphere as a collider, runs Simulate Cloth
against the usdcloth executable, and reports what the evaluated meshes and the cache hold;
then runs once more with the sphere moved onto the plane, whose warning Blender prints, and
once with the plane's location keyframed, whose pinned edge follows it, and the sphere
deformed by an animated shape key, which the export bakes into its points; and once with a
Mirror and a Subdivision Surface on the plane (the mirrored plane simulated, then subdivided),
and a Subdivision Surface on the sphere, which collides as drawn; and once with the plane's
Collide With collection empty, so that the sphere becomes its filtered pair, and its pins let
go at frame 2.

    BPY_PYTHON tests/blender/run_addon.py ZIP USDCLOTH_EXECUTABLE OUT.json
"""

import json
import sys

import bpy
import numpy as np

zip_path, executable, report_path = sys.argv[1:4]
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default", enable_on_install=True)
addon = next(name for name in bpy.context.preferences.addons.keys() if name.endswith("usdcloth"))
bpy.context.preferences.addons[addon].preferences.executable = executable

scene = bpy.context.scene
scene.frame_start, scene.frame_end = 1, 24
bpy.ops.mesh.primitive_grid_add(x_subdivisions=15, y_subdivisions=15, size=1.0, location=(0.0, 0.0, 1.0))
plane = bpy.context.active_object
edge = [v.index for v in plane.data.vertices if v.co.y < -0.49]
group = plane.vertex_groups.new(name="pin")
group.add(edge, 1.0, "REPLACE")
plane.usdcloth.role = "CLOTH"
plane.usdcloth.pin_group = "pin"
bpy.ops.mesh.primitive_uv_sphere_add(radius=0.25, location=(0.0, 0.1, 0.55))
sphere = bpy.context.active_object
sphere.usdcloth.role = "COLLIDER"
scene.usdcloth.device = "cpu"

result = bpy.ops.usdcloth.simulate()
scene.usdcloth.max_strain = 0.2  # the second run with a max-strain target
scene.usdcloth.coarse_prolongation = False  # and its coarse levels not carried down
scene.usdcloth.contact_strain_limit = False  # and no stretch-limit pass after the collisions
plane.usdcloth.self_collision = True  # and the cloth kept off itself
sphere.usdcloth.collider_volume = "solid"  # and the sphere read as a solid whatever its edges
again = bpy.ops.usdcloth.simulate()  # re-simulating replaces the cache
caches_after_second_run = [m.name for m in plane.modifiers], len(bpy.data.cache_files)
modifier = plane.modifiers.get("usdcloth")
frames, world = {}, {}
for frame in (1, 12, 24):
    scene.frame_set(frame)
    evaluated = plane.evaluated_get(bpy.context.evaluated_depsgraph_get())
    frames[frame] = [tuple(v.co) for v in evaluated.data.vertices]
    world[frame] = [tuple(plane.matrix_world @ v.co) for v in evaluated.data.vertices]

bpy.utils.expose_bundled_modules()
from pxr import Usd, UsdGeom  # noqa: E402  (Blender's own USD, exposed above)

output = bpy.path.abspath(modifier.cache_file.filepath) if modifier else ""
object_path = modifier.object_path if modifier else None
stage = Usd.Stage.Open(output) if output else None
cached = {}
if stage:
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(object_path))
    cached = {frame: np.asarray(mesh.GetPointsAttr().Get(frame)).tolist() for frame in (1, 12, 24)}
modifier = None  # the modifier goes away with the cache
import os  # noqa: E402

cache_folder = os.path.dirname(output)
files_before_clear = sorted(os.listdir(cache_folder))
inputs = [name for name in files_before_clear if name.endswith("_input.usdc")]
input_stage = Usd.Stage.Open(os.path.join(cache_folder, inputs[0]))
input_max_strain = input_stage.GetPrimAtPath("/usdcloth_settings").GetAttribute("cloth:maxStrain").Get()
input_settings = input_stage.GetPrimAtPath("/usdcloth_settings")
input_prolongation = input_settings.GetAttribute("cloth:coarseProlongation").Get()
input_strain_limit = input_settings.GetAttribute("cloth:contactStrainLimit").Get()
input_cloth = next(prim for prim in input_stage.Traverse() if prim.HasAttribute("cloth:density"))
input_self_collision = input_cloth.GetAttribute("cloth:selfCollision").Get()
input_collider = next(prim for prim in input_stage.Traverse() if prim.HasAttribute("cloth:collider:friction"))
input_collider_volume = input_collider.GetAttribute("cloth:collider:meshVolume").Get()
cleared = bpy.ops.usdcloth.clear_cache()
files_after_clear = sorted(os.listdir(cache_folder))
modifiers_after_clear = [m.name for m in plane.modifiers]
# A third run, its warnings reported: the sphere moved onto the plane, so that cloth starts inside it.
print("usdcloth test: the third run", flush=True)
sphere_centre = list(sphere.location)  # where the first two runs had it
sphere.location = (0.0, 0.0, 1.0)
scene.frame_end = 3
third = bpy.ops.usdcloth.simulate()
# A fourth run with the plane's location keyframed 0.3 m along x from frame 1 to 3 (the sphere
# back where it was): its pin group follows the object's animation.
sphere.location = sphere_centre
plane.location = (0.0, 0.0, 1.0)
plane.keyframe_insert("location", frame=1)
plane.location = (0.3, 0.0, 1.0)
plane.keyframe_insert("location", frame=3)
# and the sphere deformed by an animated shape key, which the export bakes into its points
sphere.shape_key_add(name="Basis")
raised = sphere.shape_key_add(name="Raised")
for vertex in raised.data:
    vertex.co.z += 0.1
raised.value = 0.0
raised.keyframe_insert("value", frame=1)
raised.value = 1.0
raised.keyframe_insert("value", frame=3)
fourth = bpy.ops.usdcloth.simulate()
fourth_input = next(name for name in os.listdir(cache_folder) if name.endswith("_input.usdc"))
fourth_stage = Usd.Stage.Open(os.path.join(cache_folder, fourth_input))
exported_sphere = next(prim for prim in fourth_stage.Traverse() if prim.HasAttribute("cloth:collider:friction"))
sphere_point_samples = len(UsdGeom.Mesh(exported_sphere).GetPointsAttr().GetTimeSamples())
sphere_skel_bound = "SkelBindingAPI" in exported_sphere.GetAppliedSchemas()
moved_world = {}
for frame in (1, 3):
    scene.frame_set(frame)
    evaluated = plane.evaluated_get(bpy.context.evaluated_depsgraph_get())
    moved_world[frame] = [tuple(plane.matrix_world @ v.co) for v in evaluated.data.vertices]
# A fifth run with a Mirror and then a Subdivision Surface on the plane: the mirror makes the mesh
# that is simulated (the plane and its copy across x = 0.5 m, 2 x 16 x 16 points less the 16 merged
# on the mirror line); the Subdivision Surface, last, subdivides the cached mesh, after the cache.
mirror_line = bpy.data.objects.new("MirrorLine", None)  # an empty on the plane's right edge, moving with it
scene.collection.objects.link(mirror_line)
mirror_line.parent = plane
mirror_line.location = (0.5, 0.0, 0.0)  # in the plane's frame
mirror = plane.modifiers.new("Mirror", "MIRROR")
mirror.use_mirror_merge = True
mirror.mirror_object = mirror_line
subdivision = plane.modifiers.new("Subdivision", "SUBSURF")
subdivision.levels = subdivision.render_levels = 1
# and one on the sphere, a collider, which collides as Blender draws it: subdivided
sphere_points = len(sphere.data.vertices)
sphere_subdivision = sphere.modifiers.new("Subdivision", "SUBSURF")
sphere_subdivision.levels = sphere_subdivision.render_levels = 1
# and a material on the sphere, which the export leaves out (the simulation does not read it); and
# the sphere hidden from renders, as a proxy collider is, which is exported all the same
sphere.data.materials.append(bpy.data.materials.new("Painted"))
sphere.hide_render = True
fifth = bpy.ops.usdcloth.simulate()
sphere_still_hidden = sphere.hide_render
fifth_stack = [m.name for m in plane.modifiers]
fifth_input = next(name for name in os.listdir(cache_folder) if name.endswith("_input.usdc"))
fifth_stage = Usd.Stage.Open(os.path.join(cache_folder, fifth_input))
exported_cloth = next(prim for prim in fifth_stage.Traverse() if prim.HasAttribute("cloth:density"))
exported_cloth_points = len(UsdGeom.Mesh(exported_cloth).GetPointsAttr().Get())
exported_pins = len(exported_cloth.GetAttribute("cloth:pinnedPoints").Get())
colliders_exported = [p for p in fifth_stage.Traverse() if p.HasAttribute("cloth:collider:friction")]
exported_collider = UsdGeom.Mesh(colliders_exported[0])
exported_sphere_points = len(exported_collider.GetPointsAttr().Get(1))
exported_sphere_scheme = str(exported_collider.GetSubdivisionSchemeAttr().Get())
exported_materials = sum(1 for prim in fifth_stage.Traverse() if prim.GetTypeName() == "Material")
scene.frame_set(3)
subdivided_points = len(plane.evaluated_get(bpy.context.evaluated_depsgraph_get()).data.vertices)
fifth_filtered = exported_cloth.HasRelationship("physics:filteredPairs")
# A sixth run with the plane's Collide With collection empty (as the Cloth modifier's collision
# collection): the sphere, a collider outside it, becomes the cloth's filtered pair in the export;
# and its pins let go at frame 2 of the 3 the fourth run left (cloth:releaseTime).
plane.usdcloth.collide_with = bpy.data.collections.new("Nothing")
plane.usdcloth.release_frame = 2
plane.usdcloth.weld_seams = True  # and its seams stitched (none to stitch: the Mirror merges its seam)
sixth = bpy.ops.usdcloth.simulate()
sixth_input = next(name for name in os.listdir(cache_folder) if name.endswith("_input.usdc"))
sixth_stage = Usd.Stage.Open(os.path.join(cache_folder, sixth_input))
sixth_cloth = next(prim for prim in sixth_stage.Traverse() if prim.HasAttribute("cloth:density"))
sixth_collider = next(prim for prim in sixth_stage.Traverse() if prim.HasAttribute("cloth:collider:friction"))
sixth_filtered = [str(path) for path in sixth_cloth.GetRelationship("physics:filteredPairs").GetTargets()]
sixth_applied = "PhysicsFilteredPairsAPI" in sixth_cloth.GetAppliedSchemas()
sixth_release = sixth_cloth.GetAttribute("cloth:releaseTime").Get()
fifth_weld, sixth_weld = (cloth.GetAttribute("cloth:weldCoincidentPoints").Get()
                          for cloth in (exported_cloth, sixth_cloth))
# The pinned points in the sixth run's cache, as exported: where they are at frames 1, 2 and 3.
sixth_pins = list(sixth_cloth.GetAttribute("cloth:pinnedPoints").Get())
sixth_cache = Usd.Stage.Open(os.path.join(cache_folder, sixth_input.replace("_input.usdc", "_cloth.usdc")))
sixth_points = UsdGeom.Mesh(sixth_cache.GetPrimAtPath(sixth_cloth.GetPath())).GetPointsAttr()
sixth_pin_places = {frame: np.asarray(sixth_points.Get(frame))[sixth_pins].tolist() for frame in (1, 2, 3)}
# A seventh run in a wind keyframed from still air at frame 1 to 3 m/s up at frame 3, the plane
# with Air drag and Air lift: cloth:wind time-sampled at every frame as Blender evaluates it.
plane.usdcloth.release_frame = 0
plane.usdcloth.air_drag, plane.usdcloth.air_lift = 1.0, 0.25
scene.usdcloth.wind = (0.0, 0.0, 0.0)
scene.keyframe_insert("usdcloth.wind", frame=1)
scene.usdcloth.wind = (0.0, 0.0, 3.0)
scene.keyframe_insert("usdcloth.wind", frame=3)
scene.usdcloth.wind_turbulence, scene.usdcloth.wind_eddy_size, scene.usdcloth.wind_seed = 0.3, 0.5, 4
blender_wind = {}
for frame in (1, 2, 3):
    scene.frame_set(frame)
    blender_wind[frame] = list(scene.usdcloth.wind)
seventh = bpy.ops.usdcloth.simulate()
seventh_input = next(name for name in os.listdir(cache_folder) if name.endswith("_input.usdc"))
seventh_stage = Usd.Stage.Open(os.path.join(cache_folder, seventh_input))
seventh_cloth = next(prim for prim in seventh_stage.Traverse() if prim.HasAttribute("cloth:density"))
seventh_drag = [seventh_cloth.GetAttribute(name).Get() for name in ("cloth:drag", "cloth:lift")]
seventh_wind = seventh_stage.GetPrimAtPath("/usdcloth_settings").GetAttribute("cloth:wind")
exported_wind = {frame: list(seventh_wind.Get(frame)) for frame in seventh_wind.GetTimeSamples()}
exported_eddies = [seventh_stage.GetPrimAtPath("/usdcloth_settings").GetAttribute(name).Get()
                   for name in ("cloth:windTurbulence", "cloth:windEddySize", "cloth:windSeed")]
with open(report_path, "w") as handle:
    json.dump({"result": sorted(result), "again": sorted(again), "third": sorted(third), "fourth": sorted(fourth),
               "moved_world": moved_world, "sphere_point_samples": sphere_point_samples,
               "fifth": sorted(fifth), "fifth_stack": fifth_stack, "fifth_filtered": fifth_filtered,
               "sixth": sorted(sixth), "sixth_filtered": sixth_filtered, "sixth_applied": sixth_applied,
               "sixth_collider": str(sixth_collider.GetPath()), "sixth_release": sixth_release,
               "fifth_weld": fifth_weld, "sixth_weld": sixth_weld,
               "sixth_pin_places": sixth_pin_places, "seventh": sorted(seventh), "seventh_drag": seventh_drag,
               "blender_wind": blender_wind, "exported_wind": exported_wind, "exported_eddies": exported_eddies, "exported_cloth_points": exported_cloth_points,
               "subdivided_points": subdivided_points, "cage_points": len(plane.data.vertices),
               "sphere_points": sphere_points, "exported_sphere_points": exported_sphere_points,
               "exported_pins": exported_pins,
               "exported_sphere_scheme": exported_sphere_scheme, "exported_materials": exported_materials,
               "colliders_exported": len(colliders_exported), "sphere_still_hidden": sphere_still_hidden,
               "sphere_skel_bound": sphere_skel_bound, "modifiers_after_second_run":
               caches_after_second_run[0], "cache_files_after_second_run": caches_after_second_run[1],
               "object_path": object_path, "output": output, "pinned": edge,
               "evaluated": frames, "world": world, "cached": cached, "sphere_centre": sphere_centre,
               "sphere_radius": 0.25, "cleared": sorted(cleared),
               "modifiers_after_clear": modifiers_after_clear,
               "files_before_clear": files_before_clear, "files_after_clear": files_after_clear,
               "input_max_strain": input_max_strain, "input_prolongation": input_prolongation,
               "input_strain_limit": input_strain_limit, "input_self_collision": input_self_collision,
               "input_collider_volume": input_collider_volume}, handle)
