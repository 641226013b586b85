"""The SPHARM tab of the 3D View sidebar: one sub-panel per step of the pipeline, each showing
what the active object already carries (see `storage`)."""
import bpy

from .. import proxy
from . import properties, storage


class _Panel:
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "SPHARM"


class _StepPanel(_Panel):
    """A sub-panel of one pipeline step, shown while a mesh is active."""
    bl_parent_id = "SPHARM_PT_main"

    @classmethod
    def poll(cls, context):
        return context.active_object is not None and context.active_object.type == 'MESH'


class SPHARM_PT_main(_Panel, bpy.types.Panel):
    bl_label = "SPHARM"

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        job = context.window_manager.spharm_job
        if job.running:
            if hasattr(layout, "progress"):  # Blender 4.0+
                layout.progress(factor=job.progress, text=f"{job.running}: Esc cancels")
            else:  # a slider's text shares its row with the value: the step gets a row of its own
                layout.label(text=job.running, icon='SORTTIME')
                layout.prop(job, "progress", text="Esc cancels", slider=True)
        if obj is None or obj.type != 'MESH':
            layout.label(text="Select a closed genus-0 mesh", icon='INFO')
            return
        me = obj.data
        col = layout.column(align=True)
        col.label(text=obj.name, icon='MESH_DATA')  # a long name beside the count is cut
        col.label(text=f"{len(me.vertices)} vertices")
        verdict = me.get(storage.CHECK)
        if verdict is None:
            col.label(text="Not checked yet")
        elif verdict == "ok":
            col.label(text="Closed genus-0 mesh", icon='CHECKMARK')
        else:
            for line in _wrap(verdict, 38):
                col.label(text=line, icon='ERROR')
        layout.operator("spharm.check_mesh", icon='VIEWZOOM')
        if verdict not in (None, "ok") or len(me.vertices) > proxy.DEFAULTS["large"]:
            layout.operator("spharm.proxy", icon='MOD_REMESH')
        report = storage.load_dict(me, storage.PROXY)
        if report:
            _proxy_report(layout.box().column(align=True), report)


def _proxy_report(col, r):
    col.label(text=f"Genus-0 proxy: {r.get('vertices', 0)} vertices", icon='MOD_REMESH')
    for key, label in (("holes_closed", "Holes closed"), ("parts_joined", "Parts joined"),
                       ("bridges", "Bridges between parts"), ("handles_cut", "Handles cut"),
                       ("parts_dropped", "Parts left out")):
        col.label(text=f"{label}: {int(r.get(key, 0))}")
        if r.get(key + "_at"):
            for line in _wrap("at " + r[key + "_at"], 38):
                col.label(text=line)
    col.label(text=f"Distance mean {r.get('distance_mean', 0):.3g}, p95 {r.get('distance_p95', 0):.3g}")
    col.label(text=f"Distance max {r.get('distance_max', 0):.3g}")
    if "reason" in r:
        for line in _wrap("Mapped through it: " + str(r["reason"]), 38):
            col.label(text=line, icon='INFO')


def _split(layout):
    """A column with labels left of their fields (Blender's property split): every label
    keeps its width at the default sidebar width."""
    col = layout.column()
    col.use_property_split = True
    col.use_property_decorate = False
    return col


class SPHARM_PT_map(_StepPanel, bpy.types.Panel):
    bl_label = "1. Sphere Map"

    def draw(self, context):
        layout, s, me = self.layout, context.scene.spharm, context.active_object.data
        col = _split(layout)
        col.prop(s, "param_method")
        col.prop(s, "proxy")
        col.prop(s, "proxy_resolution")
        layout.operator("spharm.parameterize", icon='SPHERE')
        col = _split(layout)
        col.prop(s, "sphere_source", text="Sphere")  # "Sphere Object" is cut at the default width
        layout.operator("spharm.sphere_from_object", text="Use Object as Map")
        if storage.SPHERE in me.attributes:
            _costs(layout.box().column(align=True), storage.load_dict(me, storage.QUALITY),
                   "Map stored", "")
            layout.operator("spharm.sphere_object", icon='MESH_UVSPHERE')


class SPHARM_PT_map_options(_Panel, bpy.types.Panel):
    bl_label = "Map Options"
    bl_parent_id = "SPHARM_PT_map"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        s = context.scene.spharm
        col = _split(self.layout)
        col.prop(s, "param_custom_length")
        sub = col.column()
        sub.active = s.param_custom_length
        sub.prop(s, "param_length_weight")
        col.prop(s, "param_length_term")
        for k in properties.PARAM_OPTION_HELP:
            col.prop(s, "param_" + k)


class SPHARM_PT_expand(_StepPanel, bpy.types.Panel):
    bl_label = "2. Expansion"

    def draw(self, context):
        layout, s, me = self.layout, context.scene.spharm, context.active_object.data
        col = _split(layout)
        col.prop(s, "degree")
        col.prop(s, "expand_method")
        for k in properties.EXPAND_OPTION_HELP.get(s.expand_method, {}):
            col.prop(s, "expand_" + k)
        layout.prop(s, "use_registered")  # a checkbox's label gets the whole row
        layout.operator("spharm.expand", icon='FORCE_HARMONIC')
        for key, label in ((storage.COEFFS, "Coefficients"), (storage.COEFFS_REGISTERED, "Registered")):
            g = me.get(key)
            if g is not None:
                layout.label(text=f"{label}: L = {g['degree']}, {g.get('method', '')}", icon='CHECKMARK')


class SPHARM_PT_reconstruct(_StepPanel, bpy.types.Panel):
    bl_label = "3. Reconstruction"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        layout, s = self.layout, context.scene.spharm
        col = _split(layout)
        col.prop(s, "recon_degree")
        col.prop(s, "sampling")
        if s.sampling == "icosphere":
            col.prop(s, "ico_level")
        else:
            col.prop(s, "n_theta")
            col.prop(s, "n_phi")
        layout.operator("spharm.reconstruct", icon='MOD_REMESH')


class SPHARM_PT_register(_StepPanel, bpy.types.Panel):
    bl_label = "4. Landmarks & Registration"

    def draw(self, context):
        layout, s, obj = self.layout, context.scene.spharm, context.active_object
        col = _split(layout)
        col.prop(s, "landmark_prefix")
        col = layout.column(align=True)  # the whole row for the object's name: split cuts it
        col.label(text="Template")
        col.prop(s, "template", text="")
        row = layout.row()
        row.template_list("SPHARM_UL_landmarks", "", obj, "vertex_groups", obj.vertex_groups,
                          "active_index", rows=4)
        side = row.column(align=True)
        side.operator("spharm.landmark_add", icon='ADD', text="")
        side.operator("spharm.landmark_remove", icon='REMOVE', text="")
        side.separator()
        side.operator("spharm.landmark_jump", icon='VIEWZOOM', text="")
        row = layout.row(align=True)
        row.operator("spharm.landmark_match", icon='LINKED', text="Match")
        row.prop(s, "show_landmarks", icon='HIDE_OFF' if s.show_landmarks else 'HIDE_ON', text="Show")
        if s.landmark_mismatch:
            for line in _wrap(s.landmark_mismatch, 38):
                layout.label(text=line, icon='ERROR')
        col = _split(layout)
        col.prop(s, "reg_method")
        layout.operator("spharm.register", icon='SNAP_ON')
        info = storage.load_dict(obj.data, storage.REGISTRATION)
        if info:
            box = layout.box().column(align=True)
            title = f"To {info.get('template', '?')} ({info.get('method', '')})"
            if "cost_flipped" in info:  # not for object-space alignment alone
                _costs(box, info, title, "cost_")
            else:
                box.label(text=title, icon='CHECKMARK')
            box.label(text=f"Object-space RMS {info.get('object_landmark_rms', 0):.3g}")
            if "landmark_error_deg" in info:
                box.label(text=f"Sphere error {info['landmark_error_deg']:.2g} deg")


class SPHARM_PT_morph(_StepPanel, bpy.types.Panel):
    bl_label = "5. Morph"

    def draw(self, context):
        layout, s = self.layout, context.scene.spharm
        col = _split(layout)
        col.prop(s, "frame_start")
        col.prop(s, "frame_end")
        col.prop(s, "morph_degrees")
        layout.operator("spharm.morph", icon='SHAPEKEY_DATA')
        layout.operator("spharm.morph_selected", icon='PLAY')


def _costs(col, d, title, prefix):
    """Distortion costs (paper eqs. 7-10) of a quality / registration dict, compactly."""
    col.label(text=title, icon='CHECKMARK')
    g = lambda k: d.get(prefix + k, float("nan"))  # noqa: E731
    col.label(text=f"Flipped faces: {g('flipped'):.0f}")
    col.label(text=f"ADC avg {g('adc_avg'):.3f}, worst {g('adc_worst'):.3g}")
    col.label(text=f"LDC avg {g('ldc_avg'):.3f}, worst {g('ldc_worst'):.3g}")


def _wrap(text, width):
    lines, line = [], ""
    for word in text.split():
        if line and len(line) + len(word) + 1 > width:
            lines.append(line)
            line = word
        else:
            line = f"{line} {word}".strip()
    return lines + ([line] if line else [])


classes = (SPHARM_PT_main, SPHARM_PT_map, SPHARM_PT_map_options, SPHARM_PT_expand,
           SPHARM_PT_reconstruct, SPHARM_PT_register, SPHARM_PT_morph)
