"""Operators of the SPHARM panel. Each reads its options from Scene.spharm, acts on the active
object, leaves the user's objects' geometry unchanged, is undoable and reports errors.

Long steps (parameterize, expand, register, the one-click morph) run synchronously from
execute() (scripts, --background), and, when invoked from the UI, in a worker thread under a
modal handler that shows progress in the panel and the status bar and cancels on Esc.
Operators whose options a user tunes after the fact carry them as their own properties
(Adjust Last Operation, F9), filled from the panel's settings when invoked.
"""
import os
import threading

import bpy

from .. import _native
from ..errors import Cancelled, MeshError, SpharmError
from . import api, properties, storage

USER_ERRORS = (SpharmError,)
# The core refusing input through a plain ValueError (its std::invalid_argument) or giving up
# (RuntimeError, e.g. a map it could not certify): reported, never a traceback.
CORE_ERRORS = (ValueError, RuntimeError)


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


def _with_threads(run, n):
    """run(progress), on n OpenMP threads of the calling (worker) thread when n > 0."""
    def go(progress):
        if n > 0 and hasattr(_native, "set_num_threads"):
            _native.set_num_threads(n)
        return run(progress)
    return go


def _yield_cpu_to_the_ui():
    """Lower the calling worker thread's CPU priority (Linux: per thread; the OpenMP threads
    it starts inherit it), so a job that fills every core leaves Blender's main thread its
    share and the UI keeps drawing (bench/results/ui_progress.md). Elsewhere: nothing."""
    try:
        tid = threading.get_native_id()
        os.setpriority(os.PRIO_PROCESS, tid, min(19, os.getpriority(os.PRIO_PROCESS, tid) + 10))
    except (AttributeError, OSError):
        pass


def _status(context, text):
    """The running step and its progress in the status bar (None gives the bar back)."""
    if context.workspace is not None:
        context.workspace.status_text_set(text)


def _object_mode(context):
    """Leave Edit Mode (where Check Mesh leaves the user to see the defects): a job writes
    attributes that Edit Mode's mesh does not take."""
    obj = context.active_object
    if obj is not None and obj.mode == 'EDIT':
        bpy.ops.object.mode_set(mode='OBJECT')


class _JobOperator(_Step):
    """stages(context) -> [(label, make_job)]: each make_job() returns an api Job, made only
    once the stage before it has finished (it may read what that one stored); message(result)
    -> what to report (the last stage's result). Threaded when invoked, one stage after the
    other; synchronous from execute(). Undone as one step."""

    def stages(self, context):
        return [(self.bl_label, lambda: self.make_job(context))]

    def execute(self, context):
        _object_mode(context)
        self.take_settings(context)
        wm = context.window_manager
        try:
            stages = self.stages(context)
            wm.progress_begin(0.0, 1.0)
            try:
                for k, (_, make) in enumerate(stages):
                    job = make()
                    run = _with_threads(job.run, properties.threads(context))
                    result = job.finish(run(lambda f, k=k: wm.progress_update((k + f) / len(stages)) or True))
            finally:
                wm.progress_end()
            return self.done(result)
        except (*USER_ERRORS, *CORE_ERRORS) as e:
            self.rollback()
            return self.failed(e)

    def take_settings(self, context):
        """Copy the panel's settings into the operator's own properties not set explicitly."""
        for name in getattr(self, "from_settings", ()):
            if not self.properties.is_property_set(name):
                setattr(self, name, getattr(_settings(context), name))

    def rollback(self):
        """Undo what finished stages stored, after a later one failed (see storage.snapshot)."""
        for mesh, snap in getattr(self, "_snapshots", ()):
            storage.restore(mesh, snap)

    def done(self, result):
        self.report({'INFO'}, self.message(result))
        return {'FINISHED'}

    def failed(self, err):
        """Report a job's failure: cancelled, a user error, or the core giving up."""
        if isinstance(err, Cancelled):
            self.report({'WARNING'}, f"{self.bl_label} cancelled")
            return {'CANCELLED'}
        if isinstance(err, USER_ERRORS):
            return self.fail(err)
        return self.fail(f"{self.bl_label} failed: {err}")

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        _object_mode(context)
        self.take_settings(context)
        try:
            self._stages = list(self.stages(context))
        except USER_ERRORS as e:
            return self.fail(e)
        self._stage, self._fraction, self._cancel = -1, 0.0, False
        state = context.window_manager.spharm_job
        state.running, state.progress = self.bl_label, 0.0
        context.window_manager.progress_begin(0.0, 1.0)
        if not self._next_stage(context):
            return self._end(context, self._failure)
        self._timer = context.window_manager.event_timer_add(0.2, window=context.window)
        context.window_manager.modal_handler_add(self)
        return {'RUNNING_MODAL'}

    def _next_stage(self, context):
        """Start the worker of the next stage; False (with self._failure) if it cannot start."""
        self._stage += 1
        label, make = self._stages[self._stage]
        try:
            self._job = make()
        except (*USER_ERRORS, *CORE_ERRORS) as e:
            self._failure = self.failed(e)
            return False
        context.window_manager.spharm_job.running = label
        self._out = None
        self._thread = threading.Thread(target=self._work, args=(properties.threads(context),), daemon=True)
        self._thread.start()
        return True

    def _work(self, threads):  # worker thread: no bpy here, only the job's arrays
        _yield_cpu_to_the_ui()

        def progress(f):
            self._fraction = f
            return not self._cancel

        try:
            self._out = ("ok", _with_threads(self._job.run, threads)(progress))
        except Exception as e:  # handed to the main thread
            self._out = ("error", e)

    def _end(self, context, outcome):
        wm = context.window_manager
        if getattr(self, "_timer", None) is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()
        _status(context, None)
        wm.spharm_job.running, wm.spharm_job.progress = "", 0.0
        if outcome != {'FINISHED'}:
            self.rollback()
        return outcome

    def modal(self, context, event):
        if event.type == 'ESC':
            self._cancel = True  # the worker stops at its next progress report
            return {'RUNNING_MODAL'}
        if event.type != 'TIMER':
            return {'PASS_THROUGH'}
        n = len(self._stages)
        fraction = (self._stage + self._fraction) / n
        context.window_manager.spharm_job.progress = fraction
        context.window_manager.progress_update(fraction)
        _status(context, f"{context.window_manager.spharm_job.running}: {fraction:.0%} done (Esc cancels)")
        for area in context.screen.areas if context.screen else ():
            if area.type == 'VIEW_3D':
                area.tag_redraw()
        if self._thread.is_alive():
            return {'RUNNING_MODAL'}
        kind, value = self._out
        if kind == "error":
            if isinstance(value, (*USER_ERRORS, *CORE_ERRORS)):
                return self._end(context, self.failed(value))
            self._end(context, {'CANCELLED'})
            raise value
        try:
            result = self._job.finish(value)
        except (*USER_ERRORS, *CORE_ERRORS) as e:
            return self._end(context, self.failed(e))
        if self._stage + 1 < n:
            if not self._next_stage(context):
                return self._end(context, self._failure)
            return {'RUNNING_MODAL'}
        return self._end(context, self.done(result))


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
            self.report({'ERROR'}, f"{obj.name}: {e} (Use a Genus-0 Proxy maps it anyway)")
            return {'FINISHED'}  # the verdict is stored on the mesh and the selection made
        except USER_ERRORS as e:
            return self.fail(e)
        self.report({'INFO'}, f"{obj.name}: closed genus-0 mesh, ready to parameterize")
        return {'FINISHED'}


def _prop_like(name):
    """An operator property made like Scene.spharm's `name` (same type, label, tooltip,
    default and limits), read from the settings' own definition."""
    deferred = properties.SPHARM_Settings.__annotations__[name]
    kw = {k: v for k, v in deferred.keywords.items() if k not in ("update", "poll")}
    return deferred.function(**kw)


class SPHARM_OT_proxy(_JobOperator, bpy.types.Operator):
    """Build a closed genus-0 proxy of the active mesh (any mesh: open, in parts, non-manifold,
    with handles) and show it as a wire overlay with its report; maps made with Proxy Auto or
    Always go through such a proxy and are carried back to the mesh's own vertices"""
    bl_idname = "spharm.proxy"
    bl_label = "Use a Genus-0 Proxy"
    from_settings = ("proxy_resolution",)
    proxy_resolution: _prop_like("proxy_resolution")

    def make_job(self, context):
        return api.ProxyJob(_active_mesh(context), self.proxy_resolution or None)

    def message(self, out):
        r = storage.load_dict(out.data, storage.PROXY)
        return (f"added {out.name}: {r['vertices']} vertices, {r['holes_closed']} holes closed, "
                f"{r['parts_joined']} parts joined, {r['handles_cut']} handles cut, distance "
                f"mean {r['distance_mean']:.3g} / max {r['distance_max']:.3g}")


class SPHARM_OT_parameterize(_JobOperator, bpy.types.Operator):
    """Map the active mesh onto the unit sphere (stored as the spharm_sphere attribute)"""
    bl_idname = "spharm.parameterize"
    bl_label = "Parameterize"
    from_settings = ("param_method", "proxy")
    param_method: _prop_like("param_method")
    proxy: _prop_like("proxy")

    def make_job(self, context):
        s = _settings(context)
        return api.ParameterizeJob(_active_mesh(context), self.param_method, self.proxy,
                                   s.proxy_resolution, **properties.param_options(s))

    def message(self, result):
        if result[1].get("proxy"):
            return (f"sphere map through a genus-0 proxy (its map: {_figures(result[1])}; "
                    f"{result[1].get('transfer_folded', 0)} faces folded on the mesh)")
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
    from_settings = ("degree", "expand_method", "use_registered")
    degree: _prop_like("degree")
    expand_method: _prop_like("expand_method")
    use_registered: _prop_like("use_registered")

    def make_job(self, context):
        return api.ExpandJob(_active_mesh(context), self.degree, self.expand_method, self.use_registered,
                             **properties.expand_options(_settings(context), self.expand_method))

    def message(self, C):
        return f"{len(C)} coefficients per coordinate (degree {int(len(C) ** 0.5) - 1})"


class _SettingsStep(_QuickStep):
    def execute(self, context):
        _JobOperator.take_settings(self, context)
        return super().execute(context)


class SPHARM_OT_reconstruct(_SettingsStep, bpy.types.Operator):
    """Rebuild the active mesh from its coefficients as a new object on a sampling mesh"""
    bl_idname = "spharm.reconstruct"
    bl_label = "Reconstruct"
    from_settings = ("recon_degree", "sampling", "ico_level", "n_theta", "n_phi", "use_registered")
    recon_degree: _prop_like("recon_degree")
    sampling: _prop_like("sampling")
    ico_level: _prop_like("ico_level")
    n_theta: _prop_like("n_theta")
    n_phi: _prop_like("n_phi")
    use_registered: _prop_like("use_registered")

    def act(self, context):
        out = api.reconstruct(_active_mesh(context), None if self.recon_degree < 0 else self.recon_degree,
                              self.sampling, self.ico_level, self.n_theta, self.n_phi, self.use_registered,
                              prefix=_settings(context).landmark_prefix)
        _make_active(context, out)
        return f"added {out.name} ({len(out.data.vertices)} vertices)"


class SPHARM_OT_register(_JobOperator, bpy.types.Operator):
    """Register the active mesh (individual) to the template by their landmark vertex groups"""
    bl_idname = "spharm.register"
    bl_label = "Register"
    from_settings = ("reg_method",)
    reg_method: _prop_like("reg_method")

    def make_job(self, context):
        s = _settings(context)
        return api.RegisterJob(_active_mesh(context), s.template, self.reg_method, s.landmark_prefix)

    def message(self, info):
        return "registered: " + _figures(info)


_MORPH_SETTINGS = ("sampling", "ico_level", "n_theta", "n_phi", "frame_start", "frame_end", "morph_degrees")


def _morph_object(context, op, tpl, ind, on_template=False):
    s = _settings(context)
    out = api.morph(tpl, ind, None, op.sampling, op.ico_level, op.n_theta, op.n_phi, op.frame_start,
                    op.frame_end, api.int_list(op.morph_degrees, "Stages"), prefix=s.landmark_prefix,
                    on_template=on_template)
    _make_active(context, out)
    return out


def _keys_text(out):
    return f"added {out.name}: shape keys {', '.join(k.name for k in out.data.shape_keys.key_blocks[1:])}"


class _MorphOptions:
    """The morph's own settings as operator properties (Blender collects a mixin's annotations)."""
    sampling: _prop_like("sampling")
    ico_level: _prop_like("ico_level")
    n_theta: _prop_like("n_theta")
    n_phi: _prop_like("n_phi")
    frame_start: _prop_like("frame_start")
    frame_end: _prop_like("frame_end")
    morph_degrees: _prop_like("morph_degrees")


class SPHARM_OT_morph(_MorphOptions, _SettingsStep, bpy.types.Operator):
    """New object morphing the template into the active mesh with animated shape keys"""
    bl_idname = "spharm.morph"
    bl_label = "Create Morph"
    from_settings = _MORPH_SETTINGS

    def act(self, context):
        return _keys_text(_morph_object(context, self, _settings(context).template, _active_mesh(context)))


class _MorphJob:
    """The last stage of the one-click morph: the morph object (made on the main thread)."""

    def __init__(self, op, context, tpl, ind):
        self.op, self.context, self.tpl, self.ind = op, context, tpl, ind

    def run(self, progress=None):
        return None

    def finish(self, _):
        return _morph_object(self.context, self.op, self.tpl, self.ind, on_template=True)


class SPHARM_OT_morph_selected(_MorphOptions, _JobOperator, bpy.types.Operator):
    """Morph the active mesh (template) into the other selected mesh (individual) in one go:
    map both (unless they carry a map; any mesh, through a genus-0 proxy where needed), expand
    both, register the individual (by landmarks when both have them, else landmark-free),
    and write the morph as shape keys on a copy of the template's own mesh, with the panel's
    settings. Esc cancels; undone as one step"""
    bl_idname = "spharm.morph_selected"
    bl_label = "Morph Selected"
    from_settings = ("degree", "expand_method", "reg_method", "proxy") + _MORPH_SETTINGS
    degree: _prop_like("degree")
    expand_method: _prop_like("expand_method")
    reg_method: _prop_like("reg_method")
    proxy: _prop_like("proxy")
    remap: bpy.props.BoolProperty(name="Map Again", default=False,
                                  description="Parameterize both meshes even if they carry a sphere map")

    @classmethod
    def poll(cls, context):
        return super().poll(context) and len(_other_selected(context)) == 1

    def stages(self, context):
        s, tpl = _settings(context), _active_mesh(context)
        ind = _other_selected(context)[0] if _other_selected(context) else None
        if ind is None:
            raise SpharmError("select the individual, then the template last (active)")
        self._snapshots = [(o.data, storage.snapshot(o.data)) for o in (tpl, ind)]
        out = []
        for obj in (tpl, ind):
            if self.proxy == "never":
                api.check(obj)  # quick: a mesh that cannot be used stops it before any work
            if self.remap or storage.load_sphere(obj.data) is None:
                out.append((f"Map {obj.name}", lambda obj=obj: api.ParameterizeJob(
                    obj, s.param_method, self.proxy, s.proxy_resolution, **properties.param_options(s))))
        out.append((f"Expand {tpl.name}", lambda: api.ExpandJob(
            tpl, self.degree, self.expand_method, **properties.expand_options(s, self.expand_method))))
        if api.landmarks(tpl, s.landmark_prefix) and api.landmarks(ind, s.landmark_prefix):
            out.append((f"Register {ind.name}", lambda: api.RegisterJob(
                ind, tpl, self.reg_method, s.landmark_prefix, self.degree, self.expand_method)))
        else:  # as the cohort pipeline does without landmarks
            out.append((f"Align {ind.name}", lambda: api.LandmarkFreeJob(
                ind, tpl, self.degree, self.expand_method)))
        out.append(("Morph", lambda: _MorphJob(self, context, tpl, ind)))
        return out

    def message(self, out):
        return _keys_text(out)


def _other_selected(context):
    active = context.active_object
    return [o for o in context.view_layer.objects.selected if o != active and o.type == 'MESH']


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


classes = (SPHARM_OT_check_mesh, SPHARM_OT_proxy, SPHARM_OT_parameterize, SPHARM_OT_sphere_from_object,
           SPHARM_OT_sphere_object, SPHARM_OT_expand, SPHARM_OT_reconstruct, SPHARM_OT_register,
           SPHARM_OT_morph, SPHARM_OT_morph_selected)
