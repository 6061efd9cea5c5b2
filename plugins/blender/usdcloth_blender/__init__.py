"""usdcloth for Blender: mark meshes as cloth or colliders, simulate with the usdcloth
command line through USD, and play the result back with a Mesh Sequence Cache.

Simulate Cloth exports the scene with Blender's own USD exporter; an export hook
(Blender's bundled pxr) writes the marks as usdcloth's schema (ClothAPI,
ClothColliderAPI, ClothSceneAPI). The configured usdcloth executable (and only
it) then runs in a subprocess; each cloth object gets a Mesh Sequence Cache
modifier reading the result.
"""

import os
import subprocess
import threading

import bpy
from bpy.props import (BoolProperty, EnumProperty, FloatProperty, FloatVectorProperty, IntProperty, PointerProperty,
                       StringProperty)

MODIFIER_NAME = "usdcloth"
EXPORTED_PATHS = {}  # object name -> its mesh prim's path in the last export
WIND_SAMPLES = {}  # frame -> the scene's usdcloth wind there, where the scene animates (the last export's)
ROLES = [("NONE", "None", "Not simulated by usdcloth"), ("CLOTH", "Cloth", "Simulated as cloth"),
         ("COLLIDER", "Collider", "Cloth collides with it")]


def stretch_compliance(stiffness: float) -> float:
    """Artist stiffness 0..1 -> XPBD compliance [m/N]: 1 is inextensible, 0.5 is 1e-3 m/N."""
    return 0.0 if stiffness >= 1.0 else 1e-3 * (1.0 - stiffness) / max(stiffness, 1e-6)


def bend_compliance(stiffness: float) -> float:
    """Artist stiffness 0..1 -> XPBD compliance [m/N] of usdcloth's bending constraints."""
    return 10.0 * (1.0 - stiffness) / max(stiffness, 1e-6)


class UsdClothPreferences(bpy.types.AddonPreferences):
    bl_idname = __package__
    executable: StringProperty(name="usdcloth executable", subtype="FILE_PATH", default="usdcloth",
                               description="The usdcloth command line to run (nothing else is ever run)")

    def draw(self, context):
        self.layout.prop(self, "executable")


class UsdClothObjectSettings(bpy.types.PropertyGroup):
    role: EnumProperty(name="usdcloth", items=ROLES, default="NONE")
    density: FloatProperty(name="Density", default=0.15, min=1e-4, description="Areal density, kg/m^2")
    stretch_stiffness: FloatProperty(name="Stretch stiffness", default=1.0, min=0.0, max=1.0)
    bend_stiffness: FloatProperty(name="Bend stiffness", default=0.9, min=0.0, max=1.0)
    damping: FloatProperty(name="Damping", default=0.1, min=0.0, description="1/s")
    thickness: FloatProperty(name="Thickness", default=0.005, min=0.0, unit="LENGTH",
                             description="Distance the cloth keeps from colliders")
    collider_thickness: FloatProperty(name="Thickness", default=0.0, min=0.0, unit="LENGTH",
                                      description="Extra distance kept from this collider")
    friction: FloatProperty(name="Friction", default=0.5, min=0.0)
    collider_volume: EnumProperty(
        name="Volume", default="auto", description="Whether the collider has an inside (cloth:collider:meshVolume)",
        items=[("auto", "Auto", "Closed: a solid that cloth found inside leaves; open: a surface"),
               ("solid", "Solid", "A solid even with holes (a body with open eyes or neck): cloth that starts "
                                  "inside it goes out"),
               ("shell", "Shell", "A surface with no inside even when closed (a room, a closed box with cloth in "
                                  "it): the cloth stays on the side it started on")])
    self_collision: BoolProperty(name="Self collision", default=False,
                                 description="Keep the cloth off itself and off other cloths with it on (slower)")
    pin_group: StringProperty(name="Pin group", description="Vertex group (weights over 0.5) of points held where "
                              "the object and its animation put them")
    weld_seams: BoolProperty(name="Stitch seams", default=False,
                             description="Hold together points at one position whose faces do not connect (a "
                                         "split seam), and this cloth's panels to other cloths with it on "
                                         "(cloth:weldCoincidentPoints)")
    air_drag: FloatProperty(name="Air drag", default=0.0, min=0.0,
                            description="Drag of the faces in the air (and the scene's Wind): about 1 for a sheet; "
                                        "0: the air leaves the cloth alone (cloth:drag)")
    air_lift: FloatProperty(name="Air lift", default=0.0, min=0.0,
                            description="Lift of the faces across the flow, largest at 45 degrees to it: a few "
                                        "tenths at most (cloth:lift)")
    release_frame: IntProperty(name="Let go at frame", default=0, min=0,
                               description="From this frame on the pinned points are simulated, flying on with "
                                           "the motion their animation gave them (cloth:releaseTime); 0: never")
    collide_with: PointerProperty(
        name="Collide with", type=bpy.types.Collection,
        description="Only the colliders in this collection (as the Cloth modifier's collision collection); "
                    "empty: every collider (exported as physics:filteredPairs naming the others)")


class UsdClothSceneSettings(bpy.types.PropertyGroup):
    substeps: IntProperty(name="Substeps", default=10, min=1)
    wind: FloatVectorProperty(name="Wind", size=3, default=(0.0, 0.0, 0.0), subtype="VELOCITY", unit="VELOCITY",
                              description="Velocity of the air in world axes, the same everywhere; keyframe it for "
                                          "gusts. It moves cloth with Air drag or Air lift (cloth:wind)")
    wind_turbulence: FloatProperty(name="Turbulence", default=0.0, min=0.0, soft_max=1.0, precision=2,
                                   description="Eddies in the Wind: each axis's RMS gust as a fraction of its "
                                               "speed (0.1 open country, 0.2-0.4 among buildings), carried along "
                                               "by it; 0 is none (cloth:windTurbulence)")
    wind_eddy_size: FloatProperty(name="Eddy size", default=1.0, min=0.001, subtype="DISTANCE", unit="LENGTH",
                                  description="Size of the Wind's largest eddies (cloth:windEddySize)")
    wind_seed: IntProperty(name="Seed", default=0, min=0,
                           description="Another seed, another gust pattern of the same strength (cloth:windSeed)")
    max_strain: FloatProperty(name="Max strain", default=0.0, min=0.0, precision=3,
                              description="Frames whose largest edge stretch passes this (0.05 is 5%) run again at "
                                          "2x, 4x, then 8x the substeps; 0 is off (cloth:maxStrain)")
    coarse_prolongation: BoolProperty(name="Carry coarse levels down", default=True,
                                      description="For cloth that nothing pins: the coarse stretch limits move "
                                                  "every point, not their representatives alone; less stretch, a "
                                                  "little more wrinkling (cloth:coarseProlongation)")
    contact_strain_limit: BoolProperty(name="Let friction-held stretch go", default=True,
                                       description="After each substep's collisions, shorten stretched edges and "
                                                   "collide again without friction: less stretch where the cloth "
                                                   "rests on colliders, 1.15-2.1x the time a frame on a GPU "
                                                   "(cloth:contactStrainLimit)")
    # Each run writes new files: USD keeps a loaded layer open, so a path is never rewritten.
    run: IntProperty(name="Run", default=0, options={"HIDDEN"})
    device: EnumProperty(name="Device", items=[("AUTO", "Auto", "CUDA when present"), ("cpu", "CPU", ""),
                                              ("cuda", "CUDA", "")], default="AUTO")


def cache_folder(scene) -> str:
    base = bpy.path.abspath("//") if bpy.data.filepath else bpy.app.tempdir
    folder = os.path.join(base, "usdcloth_cache")
    os.makedirs(folder, exist_ok=True)
    return folder


class UsdClothExportHook(bpy.types.USDHook):
    """Writes the usdcloth marks into the exported stage as the usdcloth schema."""

    bl_idname = "usdcloth_export_hook"
    bl_label = "usdcloth"
    active = False  # only while Simulate Cloth exports

    @staticmethod
    def on_export(export_context):
        if not UsdClothExportHook.active:
            return True
        from pxr import Gf, Sdf, UsdGeom

        stage = export_context.get_stage()
        scene = bpy.context.scene
        stage.SetStartTimeCode(scene.frame_start)
        stage.SetEndTimeCode(scene.frame_end)
        stage.SetTimeCodesPerSecond(scene.render.fps / scene.render.fps_base)
        by_name = {}
        for prim in stage.Traverse():
            name = prim.GetAttribute("userProperties:blender:object_name")
            if name and name.Get():
                by_name[name.Get()] = prim
        uniform = Sdf.VariabilityUniform
        for obj in scene.objects:
            settings = obj.usdcloth
            xform = by_name.get(obj.name)
            if settings.role == "NONE" or xform is None:
                continue
            meshes = [c for c in xform.GetChildren() if c.IsA(UsdGeom.Mesh)]
            if not meshes:
                continue
            prim = meshes[0]
            EXPORTED_PATHS[obj.name] = str(prim.GetPath())

            def author(name, type_name, value):
                prim.CreateAttribute(name, type_name, False, uniform).Set(value)

            if settings.role == "CLOTH":
                prim.AddAppliedSchema("ClothAPI")
                author("cloth:density", Sdf.ValueTypeNames.Float, settings.density)
                author("cloth:stretchCompliance", Sdf.ValueTypeNames.Float,
                       stretch_compliance(settings.stretch_stiffness))
                author("cloth:bendCompliance", Sdf.ValueTypeNames.Float, bend_compliance(settings.bend_stiffness))
                author("cloth:damping", Sdf.ValueTypeNames.Float, settings.damping)
                author("cloth:thickness", Sdf.ValueTypeNames.Float, settings.thickness)
                author("cloth:friction", Sdf.ValueTypeNames.Float, settings.friction)
                author("cloth:selfCollision", Sdf.ValueTypeNames.Bool, settings.self_collision)
                author("cloth:weldCoincidentPoints", Sdf.ValueTypeNames.Bool, settings.weld_seams)
                author("cloth:drag", Sdf.ValueTypeNames.Float, settings.air_drag)
                author("cloth:lift", Sdf.ValueTypeNames.Float, settings.air_lift)
                group = obj.vertex_groups.get(settings.pin_group) if settings.pin_group else None
                if group is not None:
                    # The points as exported: the mesh the modifiers before the simulation make (a
                    # Mirror's copies carry the group), evaluated as the export evaluates it.
                    mesh = obj.evaluated_get(export_context.get_depsgraph()).data
                    pinned = [v.index for v in mesh.vertices
                              if any(g.group == group.index and g.weight > 0.5 for g in v.groups)]
                    author("cloth:pinnedPoints", Sdf.ValueTypeNames.IntArray, pinned)
                if settings.release_frame > 0:
                    author("cloth:releaseTime", Sdf.ValueTypeNames.Double, float(settings.release_frame))
            else:
                prim.AddAppliedSchema("ClothColliderAPI")
                author("cloth:collider:thickness", Sdf.ValueTypeNames.Float, settings.collider_thickness)
                author("cloth:collider:friction", Sdf.ValueTypeNames.Float, settings.friction)
                author("cloth:collider:meshVolume", Sdf.ValueTypeNames.Token, settings.collider_volume)
        # A cloth's collision collection: the exported colliders outside it become its filtered pairs.
        colliders = [obj for obj in scene.objects if obj.usdcloth.role == "COLLIDER" and obj.name in EXPORTED_PATHS]
        for obj in scene.objects:
            collection = obj.usdcloth.collide_with if obj.usdcloth.role == "CLOTH" else None
            if collection is None or obj.name not in EXPORTED_PATHS:
                continue
            inside = set(o.name for o in collection.all_objects)
            ignored = [Sdf.Path(EXPORTED_PATHS[c.name]) for c in colliders if c.name not in inside]
            if ignored:
                prim = stage.GetPrimAtPath(EXPORTED_PATHS[obj.name])
                prim.AddAppliedSchema("PhysicsFilteredPairsAPI")
                prim.CreateRelationship("physics:filteredPairs", False).SetTargets(ignored)
        settings_prim = stage.DefinePrim("/usdcloth_settings", "Scope")
        settings_prim.AddAppliedSchema("ClothSceneAPI")
        names = Sdf.ValueTypeNames
        for attribute, type_name, setting in (
                ("cloth:substeps", names.Int, "substeps"), ("cloth:maxStrain", names.Float, "max_strain"),
                ("cloth:coarseProlongation", names.Bool, "coarse_prolongation"),
                ("cloth:contactStrainLimit", names.Bool, "contact_strain_limit"),
                ("cloth:windTurbulence", names.Float, "wind_turbulence"),
                ("cloth:windEddySize", names.Float, "wind_eddy_size"), ("cloth:windSeed", names.Int, "wind_seed")):
            settings_prim.CreateAttribute(attribute, type_name, False, uniform).Set(getattr(scene.usdcloth, setting))
        wind = settings_prim.CreateAttribute("cloth:wind", names.Vector3f, False)  # may animate
        if len(set(WIND_SAMPLES.values())) > 1:
            for frame, value in WIND_SAMPLES.items():
                wind.Set(Gf.Vec3f(*value), frame)
        else:
            wind.Set(Gf.Vec3f(*scene.usdcloth.wind))
        return True


def run_files(scene, run: int) -> tuple[str, str]:
    """(exported input, simulated cache) of run number ``run``."""
    stem = os.path.join(cache_folder(scene), f"{bpy.path.clean_name(scene.name)}_{run:04d}")
    return f"{stem}_input.usdc", f"{stem}_cloth.usdc"


def remove_files(paths):
    for path in paths:
        try:
            os.remove(path)
        except OSError:
            pass


def cloth_objects(scene):
    return [o for o in scene.objects if o.type == "MESH" and o.usdcloth.role == "CLOTH"]


def clear_cache(obj):
    """Remove the object's usdcloth modifier and, once nothing else uses it, its cache file."""
    modifier = obj.modifiers.get(MODIFIER_NAME)
    if modifier is not None:
        cache = modifier.cache_file
        obj.modifiers.remove(modifier)
        still_used = any(m.type == "MESH_SEQUENCE_CACHE" and m.cache_file == cache
                         for o in bpy.data.objects for m in o.modifiers)
        if cache is not None and not still_used:
            bpy.data.batch_remove(ids=[cache])  # CacheFile collections have no remove()


# Modifiers that finish a simulated mesh, as they sit below Blender's own Cloth modifier: a cloth
# object's trailing run of them applies to the simulated mesh (the cache goes in before it); what
# comes before (an Armature, a Mirror, Geometry Nodes) makes the mesh that is simulated.
FINISHING = {"CORRECTIVE_SMOOTH", "EDGE_SPLIT", "LAPLACIANSMOOTH", "MULTIRES", "NORMAL_EDIT", "SMOOTH", "SOLIDIFY",
             "SUBSURF", "WEIGHTED_NORMAL"}


def after_the_simulation(obj) -> list:
    """A cloth object's trailing modifiers of the FINISHING kinds, usdcloth's own cache aside:
    they apply to the simulated mesh."""
    stack = [m for m in obj.modifiers if m.name != MODIFIER_NAME]
    first = len(stack)
    while first > 0 and stack[first - 1].type in FINISHING:
        first -= 1
    return stack[first:]


def attach_cache(scene, output: str):
    """A Mesh Sequence Cache modifier on each cloth object, reading its prim from ``output``
    (an earlier cache is removed first: re-simulating replaces it)."""
    for obj in cloth_objects(scene):
        clear_cache(obj)
    before = set(bpy.data.cache_files)
    bpy.ops.cachefile.open(filepath=output)
    cache = next(iter(set(bpy.data.cache_files) - before))
    cache.is_sequence = False
    for obj in cloth_objects(scene):
        after = after_the_simulation(obj)
        modifier = obj.modifiers.new(MODIFIER_NAME, "MESH_SEQUENCE_CACHE")
        modifier.cache_file = cache
        modifier.object_path = EXPORTED_PATHS[obj.name]
        if after:  # before the first modifier that applies to the simulated mesh
            obj.modifiers.move(len(obj.modifiers) - 1, list(obj.modifiers).index(after[0]))


def export_scene(scene, path: str):
    """Export the scene as it is without the usdcloth caches (the cloth's rest shape), each
    cloth object without the modifiers that apply to the simulated mesh (``after_the_simulation``)."""
    UsdClothExportHook.active = True
    EXPORTED_PATHS.clear()
    WIND_SAMPLES.clear()
    if scene.animation_data is not None:  # the wind at every frame, for its keyframes or drivers
        current = scene.frame_current
        for frame in range(scene.frame_start, scene.frame_end + 1):
            scene.frame_set(frame)
            WIND_SAMPLES[frame] = tuple(scene.usdcloth.wind)
        scene.frame_set(current)
    # Left out of the export: the caches of earlier runs, and what applies to the simulated mesh.
    hidden = [m for m in (o.modifiers.get(MODIFIER_NAME) for o in cloth_objects(scene)) if m is not None]
    hidden += [m for o in cloth_objects(scene) for m in after_the_simulation(o)]
    shown = [(m.show_viewport, m.show_render) for m in hidden]
    # Marked objects hidden from renders (a proxy collider, most often) are exported all the same:
    # the export takes what renders, and would leave them out.
    unhidden = [o for o in scene.objects if o.usdcloth.role != "NONE" and o.hide_render]
    try:
        for obj in unhidden:
            obj.hide_render = False
        for modifier in hidden:
            modifier.show_viewport = modifier.show_render = False
        # Armatures, shape keys and a collider's last Subdivision Surface baked into each frame's
        # points (not UsdSkel skeletons and blend shapes, nor a cage marked catmullClark, which would
        # collide as its cage): the mesh as Blender draws it is what collides and what pins follow.
        # And nothing the simulation does not read: no materials (whose textures each run would copy
        # beside the cache), lights, cameras, volumes, curves or point clouds.
        bpy.ops.wm.usd_export(filepath=path, export_animation=True, export_custom_properties=True,
                              selected_objects_only=False, export_armatures=False, export_shapekeys=False,
                              export_subdivision="TESSELLATE", export_materials=False, export_lights=False,
                              export_cameras=False, export_volumes=False, export_curves=False,
                              export_points=False)
    finally:
        UsdClothExportHook.active = False
        for modifier, (viewport, render) in zip(hidden, shown):
            modifier.show_viewport, modifier.show_render = viewport, render
        for obj in unhidden:
            obj.hide_render = True


# How ``usdcloth simulate`` starts a warning line on stderr.
WARNING_PREFIX = "usdcloth: warning: "


def command(context, source: str, output: str) -> list:
    executable = context.preferences.addons[__package__].preferences.executable
    arguments = [bpy.path.abspath(executable), "simulate", source, "-o", output, "--progress-lines"]
    if context.scene.usdcloth.device != "AUTO":
        arguments += ["--device", context.scene.usdcloth.device]
    return arguments


class USDCLOTH_OT_simulate(bpy.types.Operator):
    """Export to USD, simulate with usdcloth, and attach the cache to the cloth objects"""

    bl_idname = "usdcloth.simulate"
    bl_label = "Simulate Cloth"

    _process = None
    _timer = None

    def _start(self, context):
        scene = context.scene
        if not cloth_objects(scene):
            self.report({"ERROR"}, "usdcloth: no object is marked as cloth")
            return False
        folder = cache_folder(scene)
        self.previous = run_files(scene, scene.usdcloth.run) if scene.usdcloth.run else ()
        scene.usdcloth.run += 1
        self.source, self.output = run_files(scene, scene.usdcloth.run)
        export_scene(scene, self.source)
        self.lines = []
        try:
            self._process = subprocess.Popen(command(context, self.source, self.output), stdout=subprocess.PIPE,
                                             stderr=subprocess.PIPE, text=True)
        except OSError as error:
            self.report({"ERROR"}, f"usdcloth: cannot run the executable ({error.strerror}); set it in the "
                                   "add-on preferences")
            return False
        self._reader = threading.Thread(target=self._read_progress, daemon=True)
        self._reader.start()
        return True

    def _read_progress(self):
        for line in self._process.stderr:
            self.lines.append(line.rstrip())

    def _progress(self):
        for line in reversed(self.lines):
            if line.startswith("progress "):
                done, total = line.split()[1].split("/")
                return int(done), int(total)
        return 0, 1

    def _finish(self, context):
        self._reader.join(timeout=5)
        errors = [line for line in self.lines if not line.startswith("progress ")]
        if self._process.returncode != 0:
            self.report({"ERROR"}, errors[-1] if errors else f"usdcloth exited with {self._process.returncode}")
            return {"CANCELLED"}
        missing = [o.name for o in cloth_objects(context.scene) if o.name not in EXPORTED_PATHS]
        if missing:
            self.report({"ERROR"}, f"usdcloth: {', '.join(missing)} did not export as a mesh")
            return {"CANCELLED"}
        attach_cache(context.scene, self.output)
        remove_files(self.previous)  # the replaced cache
        self.report({"INFO"}, self._process.stdout.read().strip() or "usdcloth: done")
        # What the run warned of (cloth that started inside a solid, cloth that tore), after the
        # summary, so that the status bar shows the last of them.
        for line in errors:
            if line.startswith(WARNING_PREFIX):
                self.report({"WARNING"}, line)
        return {"FINISHED"}

    def execute(self, context):
        # Headless (tests, render farms): run to the end here.
        if not self._start(context):
            return {"CANCELLED"}
        self._process.wait()
        return self._finish(context)

    def invoke(self, context, event):
        if bpy.app.background:
            return self.execute(context)
        if not self._start(context):
            return {"CANCELLED"}
        self._timer = context.window_manager.event_timer_add(0.2, window=context.window)
        context.window_manager.progress_begin(0, 100)
        context.window_manager.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type == "ESC":
            self._process.terminate()
            self._process.wait()
            self._end(context)
            self.report({"WARNING"}, "usdcloth: cancelled; the previous cache is kept")
            return {"CANCELLED"}
        if event.type == "TIMER":
            done, total = self._progress()
            context.window_manager.progress_update(int(100 * done / max(total, 1)))
            context.workspace.status_text_set(f"usdcloth: frame {done}/{total} (Esc cancels)")
            if self._process.poll() is not None:
                self._end(context)
                return self._finish(context)
        return {"PASS_THROUGH"}

    def _end(self, context):
        context.window_manager.event_timer_remove(self._timer)
        context.window_manager.progress_end()
        context.workspace.status_text_set(None)


class USDCLOTH_OT_clear_cache(bpy.types.Operator):
    """Remove the usdcloth cache from the cloth objects"""

    bl_idname = "usdcloth.clear_cache"
    bl_label = "Clear Cache"

    def execute(self, context):
        scene = context.scene
        for obj in cloth_objects(scene):
            clear_cache(obj)
        if scene.usdcloth.run:
            remove_files(run_files(scene, scene.usdcloth.run))
        return {"FINISHED"}


class USDCLOTH_PT_physics(bpy.types.Panel):
    bl_label = "usdcloth"
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "physics"

    @classmethod
    def poll(cls, context):
        return context.object is not None and context.object.type == "MESH"

    def draw(self, context):
        layout, settings = self.layout, context.object.usdcloth
        layout.prop(settings, "role")
        if settings.role == "CLOTH":
            for name in ("density", "stretch_stiffness", "bend_stiffness", "damping", "thickness", "friction",
                         "self_collision", "weld_seams", "air_drag", "air_lift"):
                layout.prop(settings, name)
            layout.prop_search(settings, "pin_group", context.object, "vertex_groups")
            layout.prop(settings, "release_frame")
            layout.prop(settings, "collide_with")
        elif settings.role == "COLLIDER":
            layout.prop(settings, "collider_thickness")
            layout.prop(settings, "friction")
            layout.prop(settings, "collider_volume")
        scene = context.scene.usdcloth
        box = layout.box()
        frames = box.row(align=True)
        frames.prop(context.scene, "frame_start", text="Start")
        frames.prop(context.scene, "frame_end", text="End")
        box.prop(scene, "substeps")
        box.prop(scene, "wind")
        eddies = box.row(align=True)
        eddies.prop(scene, "wind_turbulence")
        eddies.prop(scene, "wind_eddy_size")
        eddies.prop(scene, "wind_seed")
        box.prop(scene, "max_strain")
        box.prop(scene, "coarse_prolongation")
        box.prop(scene, "contact_strain_limit")
        box.prop(scene, "device")
        row = box.row()
        row.operator(USDCLOTH_OT_simulate.bl_idname)
        row.operator(USDCLOTH_OT_clear_cache.bl_idname)


CLASSES = (UsdClothPreferences, UsdClothObjectSettings, UsdClothSceneSettings, UsdClothExportHook,
           USDCLOTH_OT_simulate, USDCLOTH_OT_clear_cache, USDCLOTH_PT_physics)


def register():
    bpy.utils.expose_bundled_modules() if hasattr(bpy.utils, "expose_bundled_modules") else None
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Object.usdcloth = PointerProperty(type=UsdClothObjectSettings)
    bpy.types.Scene.usdcloth = PointerProperty(type=UsdClothSceneSettings)


def unregister():
    del bpy.types.Scene.usdcloth
    del bpy.types.Object.usdcloth
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
