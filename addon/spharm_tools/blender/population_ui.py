"""The Population panel of the SPHARM sidebar tab: its settings (Scene.spharm_population),
operators (spharm.load_study, spharm.population_test, spharm.population_analysis) and the
panel itself. The work is in `population`; loading, the test and the analyses run in the
background when invoked from the UI."""
import os

import bpy
from bpy.props import BoolProperty, EnumProperty, IntProperty, PointerProperty, StringProperty

from ..errors import SpharmError
from ..population import view
from ..population.classify import METHODS
from ..population.inference import N_PERM, STATISTICS
from . import operators, population, properties

_STATISTIC_TEXT = {"hotelling": ("Hotelling T\u00b2", "Per point, on the 3-D displacement"),
                   "normal_t": ("Normal t", "Per point, on the displacement along the mean's normal")}

SHOW_ITEMS = [("none", "None", "No statistic: the mesh's own material"),
              ("p_fwe", "p (FWE)", "-log10 of the family-wise (max statistic) p-value"),
              ("p_fdr", "p (FDR)", "-log10 of the Benjamini-Hochberg p-value"),
              ("statistic", "Statistic", "Hotelling T\u00b2 (or t along the normal)"),
              ("effect", "Effect", "Length of the mean difference a - b")]


ANALYSIS_ITEMS = [
    ("regress", "Trajectory", "Fitted shapes along a numeric column, as a slider object"),
    ("glm", "GLM", "Per-point test of a numeric column (or a column of two values)"),
    ("mixed", "Repeated", "Mixed model per point, a random intercept per subject"),
    ("classify", "Classify", "Cross-validated classification of groups A and B")]


def _show_update(self, context):
    obj = context.active_object
    if obj is not None and population.TEST_KEY in obj:
        population.show_statistic(obj, self.show)


class SPHARM_PopulationSettings(bpy.types.PropertyGroup):
    study_path: StringProperty(name="Study", subtype='DIR_PATH', default="",
                               description="Folder of a study made by `spharm-tools cohort`")
    modes: IntProperty(name="Modes", default=3, min=1, max=50,
                       description="Principal modes kept as shape keys (at most subjects - 1)")
    subjects: EnumProperty(name="Subjects", default="keys", items=[
        ("keys", "As Shape Keys", "One object with a key per subject, keyframed one after another"),
        ("objects", "As Objects", "One object per subject (and the template) in a collection"),
        ("both", "Both", "Shape keys and objects"),
        ("none", "None", "The mean shape and its modes only")])
    column: StringProperty(name="Column", default="group",
                           description="Manifest column that holds the groups")
    group_a: StringProperty(name="A", default="", description="Value of the column for group A")
    group_b: StringProperty(name="B", default="", description="Value of the column for group B")
    statistic: EnumProperty(name="Statistic", items=[(k, *_STATISTIC_TEXT.get(k, (k, k))) for k in STATISTICS])
    n_perm: IntProperty(name="Permutations", default=N_PERM, min=1, max=1000000)
    covariates: StringProperty(name="Covariates", default="",
                               description="Manifest columns regressed out first, comma-separated")
    show: EnumProperty(name="Show", items=SHOW_ITEMS, default="p_fwe", update=properties.detached(_show_update),
                       description="Statistic shown on the mean shape")
    analysis: EnumProperty(name="Analysis", default="regress", items=ANALYSIS_ITEMS)
    variable: StringProperty(name="Variable", default="age",
                             description="Numeric manifest column: the regressor (or, for Classify, "
                             "Column, A and B above are used)")
    label: StringProperty(name="Label", default="",
                          description="Name of the trajectory's slider, e.g. 'age (years)' "
                          "(default: the variable's name)")
    subject: StringProperty(name="Subject", default="subject",
                            description="Manifest column naming each scan's subject (repeated measures)")
    tfce: BoolProperty(name="TFCE", default=False,
                       description="Family-wise p by threshold-free cluster enhancement on the surface")
    method: EnumProperty(name="Method", items=[(m, m.upper().replace("_", " "), m) for m in METHODS])
    features: StringProperty(name="Features", default="points",
                             description="points, coefficients or pca:k")
    cv: StringProperty(name="CV", default="loo",
                       description="Cross-validation: loo, or a number of stratified folds")


def _settings(context):
    return context.scene.spharm_population


def _is_mean(context):
    obj = context.active_object
    return obj is not None and population.STUDY_KEY in obj


class SPHARM_OT_load_study(operators._JobOperator, bpy.types.Operator):
    """Load a study: its mean shape with a shape key per mode, and its subjects"""
    bl_idname = "spharm.load_study"
    bl_label = "Load Study"

    @classmethod
    def poll(cls, context):
        return not context.window_manager.spharm_job.running

    def make_job(self, context):
        s = _settings(context)
        population._open.pop(population._key(s.study_path), None)  # read it afresh
        return population.LoadStudyJob(bpy.path.abspath(s.study_path), s.modes, s.subjects)

    def done(self, obj):
        operators._make_active(bpy.context, obj)
        info = obj[population.STUDY_KEY]
        return super().done(f"{obj.name}: {info['subjects']} subjects, {info['modes']} modes")

    def message(self, text):
        return text


class _OnMean(operators._JobOperator):
    """A job on the active study mean, one at a time."""

    @classmethod
    def poll(cls, context):
        return _is_mean(context) and not context.window_manager.spharm_job.running


def _covariates(s):
    return tuple(c.strip() for c in s.covariates.split(",") if c.strip())


class SPHARM_OT_population_test(_OnMean, bpy.types.Operator):
    """Test group A against group B per point of the mean shape (permutations) and show it"""
    bl_idname = "spharm.population_test"
    bl_label = "Run Test"

    def make_job(self, context):
        s = _settings(context)
        return population.GroupTestJob(context.active_object, s.column, s.group_a, s.group_b,
                                       show=s.show if s.show != "none" else None,
                                       statistic=s.statistic, n_perm=s.n_perm, covariates=_covariates(s))

    def message(self, test):
        info = bpy.context.active_object[population.TEST_KEY]
        return (f"{info['significant_fwe']} points at p_fwe < {info['alpha']:g} "
                f"(min p_fwe {info['min_p_fwe']:.3g})")


def analysis_job(obj, s):
    """The job of the panel's chosen analysis for the mean object obj and settings s."""
    covariates = _covariates(s)
    if s.analysis == "regress":
        return population.RegressJob(obj, s.variable, covariates, s.label or None)
    if s.analysis == "classify":
        cv = int(s.cv) if s.cv.strip().isdigit() else s.cv.strip()
        return population.ClassifyJob(obj, s.column, s.group_a, s.group_b, method=s.method,
                                      features=s.features, cv=cv, n_perm=min(s.n_perm, 1000))
    options = dict(covariates=covariates, statistic=s.statistic, n_perm=s.n_perm)
    if s.analysis == "glm":
        options["tfce"] = s.tfce
    else:
        options["subject"] = s.subject
    return population.LinearModelJob(obj, s.variable, s.analysis,
                                     show=s.show if s.show != "none" else None, **options)


class SPHARM_OT_population_analysis(_OnMean, bpy.types.Operator):
    """Run the chosen analysis of the study and build its shape keys and colour maps"""
    bl_idname = "spharm.population_analysis"
    bl_label = "Run Analysis"

    def make_job(self, context):
        return analysis_job(context.active_object, _settings(context))

    def message(self, result):
        obj = bpy.context.active_object
        done = list(population.analyses(obj).items())
        return f"{done[-1][0]}: done" if done else "done"


def analysis_line(name, info):
    """One line of the panel's list of analyses."""
    if info.get("kind") == "classify":
        return (f"{name}: {info['method']} {100 * info['accuracy']:.0f}% "
                f"(p {info['p_value']:.3g})")
    if info.get("kind") == "regress":
        v = info["values"]
        return f"{name}: {v[0]:.4g}..{v[-1]:.4g} ({info['object']})"
    return f"{name}: {info.get('significant_fwe', 0)} points p_fwe < {info.get('alpha', view.ALPHA):g}"


class SPHARM_PT_population(bpy.types.Panel):
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "SPHARM"
    bl_label = "Population"

    def draw(self, context):
        layout, s, obj = self.layout, _settings(context), context.active_object
        layout.prop(s, "study_path")
        layout.prop(s, "modes")
        layout.prop(s, "subjects", text="")  # beside Modes its items are cut at the default width
        layout.operator("spharm.load_study", icon='COMMUNITY')
        if not _is_mean(context):
            layout.label(text="Select a study's mean", icon='INFO')
            return
        info = obj[population.STUDY_KEY]
        box = layout.box().column(align=True)
        box.label(text=f"{info['subjects']} subjects, {info['modes']} modes", icon='OUTLINER_OB_MESH')
        for k, explained in enumerate(info["explained"], start=1):
            prop = view.mode_property(k)
            if prop in obj:
                box.prop(obj, f'["{prop}"]', slider=True, text=f"Mode {k} ({100 * explained:.0f}%)")
        col = layout.column(align=True)
        col.prop(s, "column")
        row = col.row(align=True)
        row.prop(s, "group_a")
        row.prop(s, "group_b")
        row = col.row(align=True)
        row.prop(s, "statistic", text="")
        row.prop(s, "n_perm", text="Perm.")
        col.prop(s, "covariates")
        layout.operator("spharm.population_test", icon='SEQ_HISTOGRAM')
        test = obj.get(population.TEST_KEY)
        if test is not None:
            box = layout.box().column(align=True)
            box.label(text=f"{test.get('column', '')}: {test.get('a', '')} ({test.get('n_a', '?')}) vs "
                           f"{test.get('b', '')} ({test.get('n_b', '?')})", icon='CHECKMARK')
            box.label(text=f"FWE < {test['alpha']:g}: {test['significant_fwe']} points")
            box.label(text=f"FDR < {test['alpha']:g}: {test['significant_fdr']} points")
            box.label(text=f"min p (FWE) {test['min_p_fwe']:.2g}")
            layout.prop(s, "show")
        box = layout.box().column(align=True)
        box.prop(s, "analysis", text="")
        if s.analysis == "classify":
            row = box.row(align=True)
            row.prop(s, "method", text="")
            row.prop(s, "cv")
            box.prop(s, "features")
        else:
            box.prop(s, "variable")
            if s.analysis == "regress":
                box.prop(s, "label")
            elif s.analysis == "glm":
                box.prop(s, "tfce")
            else:
                box.prop(s, "subject")
        box.operator("spharm.population_analysis", icon='GRAPH')
        for name, info in population.analyses(obj).items():
            box.label(text=analysis_line(name, info), icon='DOT')


classes = (SPHARM_PopulationSettings, SPHARM_OT_load_study, SPHARM_OT_population_test,
           SPHARM_OT_population_analysis, SPHARM_PT_population)


@bpy.app.handlers.persistent
def _legends_after_render(scene, *args):
    """After Blender writes a render (F12 with write_still, an animation frame, -b -f), the
    legend of the statistic shown beside it (see population.render_legends)."""
    frame = bpy.path.abspath(scene.render.frame_path(frame=scene.frame_current))
    still = bpy.path.abspath(scene.render.filepath)
    written = [p for p in (frame, still) if os.path.isfile(p)]
    if not written:
        return
    try:
        population.render_legends(scene, max(written, key=os.path.getmtime))
    except SpharmError as e:  # a render handler must not stop the render
        print(f"spharm-tools: no legend: {e}")


_register_classes, _unregister_classes = bpy.utils.register_classes_factory(classes)


def register():
    _register_classes()
    bpy.types.Scene.spharm_population = PointerProperty(type=SPHARM_PopulationSettings)
    bpy.app.handlers.render_write.append(_legends_after_render)


def unregister():
    if _legends_after_render in bpy.app.handlers.render_write:
        bpy.app.handlers.render_write.remove(_legends_after_render)
    del bpy.types.Scene.spharm_population
    _unregister_classes()
