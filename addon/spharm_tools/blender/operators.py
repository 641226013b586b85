"""Operators of the SPHARM panel. Each reads its options from Scene.spharm, acts on the active
object, leaves the user's objects' geometry unchanged, is undoable and reports errors.

Long steps (parameterize, expand, register) run synchronously from execute() (scripts,
--background), and, when invoked from the UI, in a worker thread under a modal handler that
shows progress in the panel and cancels on Esc.
"""
import threading

import bpy

from ..errors import Cancelled, MeshError, SpharmError
from . import api, storage

USER_ERRORS = (SpharmError,)


def _active_mesh(context):
    obj = context.active_object
    return obj if obj is not None and obj.type == 'MESH' else None


def _settings(context):
    return context.scene.spharm


class _Step:
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        return _active_mesh(context) is not None and not context.window_manager.spharm_job.running

    def fail(self, err):
        self.report({'ERROR'}, str(err))
        return {'CANCELLED'}


class _QuickStep(_Step):
    """A step fast enough to run in execute(): act(context) returns the message to report."""

    def execute(self, context):
        try:
            message = self.act(context)
        except USER_ERRORS as e:
            return self.fail(e)
        self.report({'INFO'}, message)
        return {'FINISHED'}


class _JobOperator(_Step):
    """make_job(context) -> api Job; message(result) -> what to report. Threaded when invoked."""

    def execute(self, context):
        try:
            job = self.make_job(context)
            wm = context.window_manager
            wm.progress_begin(0.0, 1.0)
            try:
                result = job.run(lambda f: wm.progress_update(f) or True)
            finally:
                wm.progress_end()
            return self.done(job.finish(result))
        except (*USER_ERRORS, RuntimeError) as e:
            return self.failed(e)

    def done(self, result):
        self.report({'INFO'}, self.message(result))
        return {'FINISHED'}

    def failed(self, err):
        """Report a job's failure: cancelled, a user error, or the core giving up (RuntimeError,
        e.g. a map it could not certify)."""
        if isinstance(err, Cancelled):
            self.report({'WARNING'}, f"{self.bl_label} cancelled")
            return {'CANCELLED'}
        if isinstance(err, USER_ERRORS):
            return self.fail(err)
        return self.fail(f"{self.bl_label} failed: {err}")

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        try:
            self._job = self.make_job(context)
        except USER_ERRORS as e:
            return self.fail(e)
        self._fraction, self._cancel, self._out = 0.0, False, None
        self._thread = threading.Thread(target=self._work, daemon=True)
        state = context.window_manager.spharm_job
        state.running, state.progress = self.bl_label, 0.0
        self._timer = context.window_manager.event_timer_add(0.2, window=context.window)
        context.window_manager.modal_handler_add(self)
        self._thread.start()
        return {'RUNNING_MODAL'}

    def _work(self):  # worker thread: no bpy here, only the job's arrays
        def progress(f):
            self._fraction = f
            return not self._cancel

        try:
            self._out = ("ok", self._job.run(progress))
        except Exception as e:  # handed to the main thread
            self._out = ("error", e)

    def modal(self, context, event):
        if event.type == 'ESC':
            self._cancel = True  # the worker stops at its next progress report
            return {'RUNNING_MODAL'}
        if event.type != 'TIMER':
            return {'PASS_THROUGH'}
        state = context.window_manager.spharm_job
        state.progress = self._fraction
        for area in context.screen.areas if context.screen else ():
            if area.type == 'VIEW_3D':
                area.tag_redraw()
        if self._thread.is_alive():
            return {'RUNNING_MODAL'}
        context.window_manager.event_timer_remove(self._timer)
        state.running, state.progress = "", 0.0
        kind, value = self._out
        if kind == "error":
            if isinstance(value, (*USER_ERRORS, RuntimeError)):
                return self.failed(value)
            raise value
        return self.done(self._job.finish(value))


class SPHARM_OT_check_mesh(_Step, bpy.types.Operator):
    """Check that the active mesh is a closed genus-0 manifold; select what is wrong"""
    bl_idname = "spharm.check_mesh"
    bl_label = "Check Mesh"

    def execute(self, context):
        obj = _active_mesh(context)
        try:
            api.check(obj)
        except MeshError as e:
            verts = api.defect_elements(obj, e)
            if len(verts):
                api.mesh_io.select_elements(obj, verts)
            self.report({'ERROR'}, f"{obj.name}: {e}")
            return {'FINISHED'}  # the verdict is stored on the mesh and the selection made
        except USER_ERRORS as e:
            return self.fail(e)
        self.report({'INFO'}, f"{obj.name}: closed genus-0 mesh, ready to parameterize")
        return {'FINISHED'}


class SPHARM_OT_parameterize(_JobOperator, bpy.types.Operator):
    """Map the active mesh onto the unit sphere (stored as the spharm_sphere attribute)"""
    bl_idname = "spharm.parameterize"
    bl_label = "Parameterize"

    def make_job(self, context):
        s = _settings(context)
        return api.ParameterizeJob(_active_mesh(context), s.param_method, **api.options_from_text(s.param_options))

    def message(self, result):
        return "sphere map: " + _figures(result[1])


class SPHARM_OT_sphere_from_object(_QuickStep, bpy.types.Operator):
    """Use the chosen Sphere Object's vertices (same count and order) as the active mesh's map"""
    bl_idname = "spharm.sphere_from_object"
    bl_label = "Map From Object"

    def act(self, context):
        api.sphere_from_object(_active_mesh(context), _settings(context).sphere_source)
        return "sphere map: " + _figures(storage.load_dict(_active_mesh(context).data, storage.QUALITY))


class SPHARM_OT_sphere_object(_QuickStep, bpy.types.Operator):
    """Add an object showing the active mesh's sphere map"""
    bl_idname = "spharm.sphere_object"
    bl_label = "Show Map as Sphere"

    def act(self, context):
        return f"added {api.sphere_object(_active_mesh(context), _settings(context).use_registered).name}"


class SPHARM_OT_expand(_JobOperator, bpy.types.Operator):
    """Fit SPHARM coefficients to the active mesh on its sphere map (Esc cancels)"""
    bl_idname = "spharm.expand"
    bl_label = "Expand"

    def make_job(self, context):
        s = _settings(context)
        return api.ExpandJob(_active_mesh(context), s.degree, s.expand_method, s.use_registered)

    def message(self, C):
        return f"{len(C)} coefficients per coordinate (degree {int(len(C) ** 0.5) - 1})"


class SPHARM_OT_reconstruct(_QuickStep, bpy.types.Operator):
    """Rebuild the active mesh from its coefficients as a new object on a sampling mesh"""
    bl_idname = "spharm.reconstruct"
    bl_label = "Reconstruct"

    def act(self, context):
        s = _settings(context)
        out = api.reconstruct(_active_mesh(context), None if s.recon_degree < 0 else s.recon_degree,
                              s.sampling, s.ico_level, s.n_theta, s.n_phi, s.use_registered,
                              prefix=s.landmark_prefix)
        _make_active(context, out)
        return f"added {out.name} ({len(out.data.vertices)} vertices)"


class SPHARM_OT_register(_JobOperator, bpy.types.Operator):
    """Register the active mesh (individual) to the template by their landmark vertex groups"""
    bl_idname = "spharm.register"
    bl_label = "Register"

    def make_job(self, context):
        s = _settings(context)
        return api.RegisterJob(_active_mesh(context), s.template, s.reg_method, s.landmark_prefix)

    def message(self, info):
        return "registered: " + _figures(info)


class SPHARM_OT_morph(_QuickStep, bpy.types.Operator):
    """New object morphing the template into the active mesh with animated shape keys"""
    bl_idname = "spharm.morph"
    bl_label = "Create Morph"

    def act(self, context):
        s = _settings(context)
        out = api.morph(s.template, _active_mesh(context), None, s.sampling, s.ico_level, s.n_theta,
                        s.n_phi, s.frame_start, s.frame_end, api.int_list(s.morph_degrees, "Stages"),
                        prefix=s.landmark_prefix)
        _make_active(context, out)
        return f"added {out.name}: shape keys {', '.join(k.name for k in out.data.shape_keys.key_blocks[1:])}"


def _make_active(context, obj):
    for o in context.view_layer.objects:
        o.select_set(False)
    if context.view_layer.objects.get(obj.name) is not None:
        obj.select_set(True)
        context.view_layer.objects.active = obj


def _figures(d):
    """The headline numbers of a quality or registration dict, as one line."""
    keys = ("adc_avg", "adc_worst", "ldc_avg", "ldc_worst", "flipped", "landmark_error_deg",
            "object_landmark_rms")
    keys += tuple(k for k in d if k.startswith("cost_"))
    return ", ".join(f"{k} {d[k]:.4g}" for k in keys if isinstance(d.get(k), (int, float))) or "done"


classes = (SPHARM_OT_check_mesh, SPHARM_OT_parameterize, SPHARM_OT_sphere_from_object,
           SPHARM_OT_sphere_object, SPHARM_OT_expand, SPHARM_OT_reconstruct, SPHARM_OT_register,
           SPHARM_OT_morph)
