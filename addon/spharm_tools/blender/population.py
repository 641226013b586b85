"""A population study in Blender: the mean shape, its modes as driven shape keys, the
subjects (as shape keys of the mean or as objects) and group statistics as colours.

    import spharm_tools.blender.population as pop
    mean = pop.load_study("study", k=3, subjects="keys")   # or a Study object
    pop.set_mode(mean, 1, 2.0)                             # mode 1 at +2 sigma
    pop.group_test(mean, "group", "a", "b", n_perm=1000)   # colour attributes + material
    pop.show_statistic(mean, "p_fwe")                      # which one the material shows

What the objects carry (saved in the .blend):
- the mean `<study>_mean`: vertices pca.mean on the study's sampling mesh, its sphere in the
  `spharm_sphere` attribute; shape key "Mode k" = mean + 3 sigma_k mode_k, slider -1..+1,
  driven by the object's custom property "Mode k (sigma)" in -3..+3 (key value = sigma / 3,
  so a negative value bends the other way); mode 1's property is keyframed as a sweep
  0, +3, -3, 0; obj["spharm_study"]: path, subjects, variance, explained, sweep frames.
- after a group test, on the mean's mesh: FLOAT point attributes `spharm_p_fwe`,
  `spharm_p_fdr` (both -log10 p), `spharm_statistic` (T^2, or t along the normal),
  `spharm_effect` (|mean difference|), each with a colour attribute `<name>_color`
  (the same ramp), the FLOAT_VECTOR attribute `spharm_effect_vector`, and
  obj["spharm_group_test"] with the test's settings, summary figures and each field's
  range and ramp; the material "<object> statistics" maps the shown attribute through a
  ColorRamp node (viewport Material Preview and Cycles), the active colour attribute shows
  it in Solid mode (Attribute colour).
- the population morph `<study>_population`: Basis = the mean, one key per done subject
  (named by its id), keyframed one after another; subject objects `<id>` in the collection
  `<study> subjects`, with the template `<study>_template` when the study has one.
- analyses (obj["spharm_analyses"] on the mean, {name: summary}): a regression's trajectory
  object `<study>_<label>` (Basis = the fitted shape at the column's 10th percentile, a key
  per further percentile, all driven by its property `label`, e.g. "age (years)", keyframed
  as a sweep; add_trajectory); a classification's "<METHOD> direction" key on the mean,
  driven by "<METHOD> direction (SD)", with the per-subject scores in the summary
  (add_classification); a GLM's or mixed model's maps as a group test's (add_statistics),
  and a mixed model's "<column> rate of change" key (add_rate_key).
Point coordinates are the study's: correspondence points in the template's frame.
"""
from pathlib import Path

import bpy
import numpy as np

from ..errors import SpharmError
from ..population import view
from ..population.glm import numeric_column
from ..population.store import Study
from . import mesh_io, morph, storage

STUDY_KEY = "spharm_study"
TEST_KEY = "spharm_group_test"
ANALYSES_KEY = "spharm_analyses"    # on the mean: {name: summary} of every analysis run
TRAJECTORY_KEY = "spharm_trajectory"
MORPH_KEY = "spharm_population"
SUBJECT_MODES = ("keys", "objects", "both", "none")
ATTR = "spharm_"                    # prefix of the statistic attributes
EFFECT_VECTOR = "spharm_effect_vector"
SWEEP_FRAMES = (1, 97)
FRAMES_PER_SUBJECT = 12

_open = {}  # studies loaded in this session by folder, so a test reuses the reader


def open_study(study):
    """A study reader: `study` itself if it is one (anything with points(), sampling, table(),
    pca(), group_test()), else spharm_tools.population Study(path); kept for later calls."""
    if not isinstance(study, (str, Path)):
        _open[_key(study.path)] = study
        return study
    key = _key(study)
    if key not in _open:
        if not (Path(study) / "zarr.json").is_file():
            raise SpharmError(f"{study} is not a study folder (no zarr.json): run "
                              "`spharm-tools cohort MANIFEST --out STUDY` first, or pick its folder")
        _open[key] = Study(study)
    return _open[key]


def _key(path):
    return str(Path(path).resolve())


# ----------------------------------------------------------------------------- loading
class LoadStudyJob:
    """Read a study and its PCA in run() (no bpy: safe in a worker thread); build the
    objects in finish(). k: modes wanted (at most n - 1); subjects: one of SUBJECT_MODES;
    pca_options: passed on to study.pca (e.g. procrustes=)."""

    def __init__(self, study, k=3, subjects="keys", frames_per_subject=FRAMES_PER_SUBJECT,
                 sweep_frames=SWEEP_FRAMES, collection=None, **pca_options):
        if subjects not in SUBJECT_MODES:
            raise SpharmError(f"subjects must be one of {', '.join(SUBJECT_MODES)}, got {subjects!r}")
        if int(k) < 1:
            raise SpharmError(f"the number of modes must be at least 1, got {k}")
        self.study, self.k, self.subjects = study, int(k), subjects
        self.frames_per_subject, self.sweep_frames = int(frames_per_subject), tuple(sweep_frames)
        view.sweep_keyframes(*self.sweep_frames)  # refuse a too-short sweep before the work
        self.collection, self.pca_options = collection, pca_options

    def run(self, progress=None):
        study = open_study(self.study)
        X = np.asarray(study.points(), dtype=np.float64)
        if len(X) < 2:
            raise SpharmError(f"the study {study.path} has {len(X)} done subjects: "
                              "a population view needs at least 2")
        ids = [str(i) for i in study.table()["id"]]
        pca = study.pca(min(self.k, len(X) - 1), **self.pca_options)
        Vs, Fs = study.sampling
        template = study.template_points() if hasattr(study, "template_points") else None
        return study, X, ids, pca, np.asarray(Vs), np.asarray(Fs), template

    def finish(self, result):
        study, X, ids, pca, Vs, Fs, template = result
        name = Path(study.path).name
        col = self.collection or bpy.context.collection
        mean = _mean_object(f"{name}_mean", pca, Vs, Fs, col, self.sweep_frames)
        mean[STUDY_KEY] = {"path": _key(study.path), "subjects": len(X), "modes": len(pca.variance),
                           "variance": [float(v) for v in pca.variance],
                           "explained": [float(v) for v in pca.explained],
                           "sweep_frames": list(self.sweep_frames)}
        step = 1.3 * _extent(X)
        end = self.sweep_frames[1]
        if self.subjects in ("keys", "both"):
            pm = population_morph(mean, X, ids, Fs, self.frames_per_subject, col)
            pm.location.x = step
            end = max(end, pm[MORPH_KEY]["frames"][-1])
        if self.subjects in ("objects", "both"):
            subject_objects(name, X, ids, Vs, Fs, template, step, col)
        scene = bpy.context.scene
        scene.frame_start, scene.frame_end = self.sweep_frames[0], end
        return mean


def load_study(study, k=3, subjects="keys", progress=None, **options):
    """The mean shape object of `study` (a folder or a Study), with k mode keys and the
    subjects as chosen (see LoadStudyJob). Returns the mean object."""
    job = LoadStudyJob(study, k, subjects, **options)
    return job.finish(job.run(progress))


def _extent(X):
    """Largest bounding-box diagonal of the shapes X (n, P, 3): the spacing of a layout."""
    return float(np.linalg.norm(X.max(axis=1) - X.min(axis=1), axis=1).max())


def _mean_object(name, pca, Vs, Fs, collection, sweep_frames):
    obj = mesh_io.new_mesh_object(name, pca.mean, Fs, collection)
    storage.save_sphere(obj.data, Vs)
    obj.shape_key_add(name="Basis", from_mix=False)
    for i in range(len(pca.variance)):
        _sigma_key(obj, view.mode_name(i + 1), view.mode_shape(pca, i, view.SIGMA_KEY),
                   view.mode_property(i + 1), f"Mode {i + 1} of the population in standard "
                   f"deviations ({100 * pca.explained[i]:.1f}% of the variance)")
    prop = view.mode_property(1)
    for frame, value in view.sweep_keyframes(*sweep_frames):
        obj[prop] = value
        obj.keyframe_insert(f'["{prop}"]', frame=frame)
    obj[prop] = 0.0
    obj.data.update()
    return obj


def _sigma_key(obj, name, co, prop, description, sigma=view.SIGMA_KEY, span=view.SIGMA_RANGE):
    """A shape key `name` holding co (P, 3) (the shape at +sigma), slider -1..+1, driven by
    obj[prop] in -span..+span (key value = prop / sigma). Returns the key block."""
    kb = obj.shape_key_add(name=name, from_mix=False)
    kb.data.foreach_set("co", np.asarray(co, dtype=np.float32).ravel())
    kb.slider_min, kb.slider_max = -1.0, 1.0
    obj[prop] = 0.0
    obj.id_properties_ui(prop).update(min=-span, max=span, soft_min=-span, soft_max=span,
                                      description=description)
    _drive(kb, obj, prop, f"sigma / {sigma:g}")
    return kb


def _drive(key_block, obj, prop, expression=f"sigma / {view.SIGMA_KEY:g}", var_name="sigma"):
    """key_block.value = expression of obj[prop] (named var_name) through a driver (a
    simple expression, which Blender evaluates without running Python, so it works with
    scripts disabled)."""
    fc = key_block.driver_add("value")
    for m in list(fc.modifiers):  # 3.x adds an identity generator
        fc.modifiers.remove(m)
    d = fc.driver
    d.type = 'SCRIPTED'
    var = d.variables.new()
    var.name, var.type = var_name, 'SINGLE_PROP'
    var.targets[0].id_type = 'OBJECT'
    var.targets[0].id = obj
    var.targets[0].data_path = f'["{prop}"]'
    d.expression = expression


def set_mode(obj, k, sigma):
    """Set mode k (1-based) of a mean object to `sigma` standard deviations."""
    prop = view.mode_property(k)
    if prop not in obj:
        raise SpharmError(f"{obj.name} has no {prop!r}: load a study with at least {k} modes")
    obj[prop] = float(sigma)
    obj.update_tag()


def mode_fcurves(obj):
    """The F-curves animating obj's mode properties (the sweep), Blender 3.x to 5.x."""
    return [fc for fc in morph.fcurves(obj) if fc.data_path.startswith('["Mode ')]


def population_morph(mean, X, ids, Fs, frames_per_subject=FRAMES_PER_SUBJECT, collection=None):
    """A new object with the mean as its Basis and one shape key per subject (its
    correspondence points X[i], named ids[i]), keyframed subject after subject."""
    start = int(mean[STUDY_KEY]["sweep_frames"][0]) if STUDY_KEY in mean else 1
    end = start + frames_per_subject * len(ids)
    base = np.empty(3 * len(mean.data.vertices), dtype=np.float32)
    mean.data.shape_keys.key_blocks[0].data.foreach_get("co", base)
    name = mean.name[:-len("_mean")] if mean.name.endswith("_mean") else mean.name
    obj = morph.build(f"{name}_population", base.reshape(-1, 3), Fs, list(zip(ids, X)), start,
                      end, collection)
    storage.save_sphere(obj.data, storage.load_sphere(mean.data))
    obj[MORPH_KEY] = {"subjects": list(ids), "frames": morph.stage_frames(start, end, len(ids))}
    return obj


def subject_objects(name, X, ids, Vs, Fs, template=None, step=1.0, collection=None):
    """One object per subject (and the template, first, when given) on the sampling mesh, in
    a new collection `<name> subjects` linked under `collection`, laid out on a grid behind
    the mean (y = step, 2 step, ...). Returns the objects."""
    col = bpy.data.collections.new(f"{name} subjects")
    (collection or bpy.context.scene.collection).children.link(col)
    shapes = ([(f"{name}_template", template)] if template is not None else []) + list(zip(ids, X))
    cols = int(np.ceil(np.sqrt(len(shapes))))
    out = []
    for j, (sid, P) in enumerate(shapes):
        obj = mesh_io.new_mesh_object(sid, P, Fs, col)
        storage.save_sphere(obj.data, Vs)
        obj.location = ((j % cols - (cols - 1) / 2) * step, (j // cols + 1) * step, 0.0)
        out.append(obj)
    return out


# ----------------------------------------------------------------------------- statistics
def _study_of(obj):
    if obj is None or STUDY_KEY not in obj:
        raise SpharmError(f"{getattr(obj, 'name', obj)!r} is not a study's mean shape: "
                          "load a study first (Population > Load Study)")
    return open_study(obj[STUDY_KEY]["path"])


class GroupTestJob:
    """The study's group test for the mean object `obj` (run() without bpy), written onto it
    by finish(). Options as study.group_test: statistic, n_perm, covariates, seed, ...;
    options left out take the study's defaults."""

    def __init__(self, obj, column, a, b, alpha=view.ALPHA, show="p_fwe", **options):
        self.study = _study_of(obj)
        if not column or a in (None, "") or b in (None, ""):
            raise SpharmError("a group test needs a Column and two of its values, Group A and Group B")
        self.obj, self.column, self.a, self.b = obj, column, a, b
        self.alpha, self.show, self.options = alpha, show, options

    def run(self, progress=None):
        return self.study.group_test(self.column, self.a, self.b, **self.options)

    def finish(self, test):
        add_statistics(self.obj, test, self.alpha, settings={
            "column": self.column, "a": str(self.a), "b": str(self.b),
            **{k: (list(v) if isinstance(v, (tuple, list)) else v) for k, v in self.options.items()}})
        if self.show:
            show_statistic(self.obj, self.show)
        return test


def group_test(obj, column, a, b, progress=None, **options):
    """Run the study's group test of `column` a against b for the mean object obj and show
    it (see GroupTestJob). Returns the test result."""
    job = GroupTestJob(obj, column, a, b, **options)
    return job.finish(job.run(progress))


def add_statistics(obj, test, alpha=view.ALPHA, settings=None):
    """Write a group test result (per point of obj's mesh) as attributes, colour attributes
    and obj["spharm_group_test"] (see the module docstring). Returns the fields."""
    me = obj.data
    fields = view.statistic_fields(test, alpha)
    for f in fields.values():
        if len(f.values) != len(me.vertices):
            raise SpharmError(f"the test has {len(f.values)} points, {obj.name} has "
                              f"{len(me.vertices)} vertices: run it on the study's mean shape")
        _point_attribute(me, ATTR + f.name, 'FLOAT', f.values)
        _point_attribute(me, ATTR + f.name + "_color", 'FLOAT_COLOR', f.rgba())
    mesh_io.set_point_attribute(me, EFFECT_VECTOR, test.effect)
    fwe = np.asarray(test.p_fwe)
    summary = {"alpha": alpha, "min_p_fwe": float(fwe.min()), "min_p_fdr": float(np.min(test.p_fdr)),
               "significant_fwe": int(np.sum(fwe < alpha)),
               "significant_fdr": int(np.sum(np.asarray(test.p_fdr) < alpha)),
               "max_statistic": float(np.max(test.statistic)), "test": str(getattr(test, "test", "hotelling"))}
    for k in ("n_a", "n_b", "n_perm", "exact"):
        if hasattr(test, k):
            summary[k] = int(getattr(test, k))
    obj[TEST_KEY] = {**(settings or {}), **summary, "fields": {
        f.name: {"label": f.label, "vmin": f.vmin, "vmax": f.vmax,
                 "threshold": -1.0 if f.threshold is None else f.threshold,
                 "stops": [x for pos, rgb in f.stops for x in (pos, *rgb)]} for f in fields.values()}}
    me.update()
    return fields


def _point_attribute(me, name, data_type, values):
    """Create or overwrite the point attribute `name` of type FLOAT (values (P,)) or
    FLOAT_COLOR (values (P, 4), then also one of the mesh's colour attributes)."""
    attr = me.attributes.get(name)
    if attr is not None and (attr.domain != 'POINT' or attr.data_type != data_type):
        me.attributes.remove(attr)
        attr = None
    if attr is None:
        attr = me.attributes.new(name, data_type, 'POINT')
    key = "color" if data_type == 'FLOAT_COLOR' else "value"
    attr.data.foreach_set(key, np.asarray(values, dtype=np.float32).ravel())


def field(obj, name):
    """The view.Field `name` stored on a mean object by add_statistics (values from its
    attribute)."""
    fields = obj.get(TEST_KEY, {}).get("fields", {})
    if name not in fields:
        raise SpharmError(f"{obj.name} has no statistic {name!r}: run a group test first"
                          + (f" (it has {', '.join(fields.keys())})" if fields else ""))
    meta = fields[name]
    s = list(meta["stops"])
    stops = tuple((s[i], tuple(s[i + 1:i + 4])) for i in range(0, len(s), 4))
    me = obj.data
    values = np.empty(len(me.vertices), dtype=np.float32)
    me.attributes[ATTR + name].data.foreach_get("value", values)
    threshold = None if meta["threshold"] < 0 else float(meta["threshold"])
    return view.Field(name, meta["label"], values.astype(np.float64), float(meta["vmin"]),
                      float(meta["vmax"]), stops, threshold)


def show_statistic(obj, name):
    """Show statistic `name` (p_fwe, p_fdr, statistic, effect) on the mean object: its
    material (slot 0) maps the attribute through a ColorRamp of the field's ramp, and its
    colour attribute becomes the active one (Solid mode, Attribute colour). name None or
    "none" takes the statistics material off. Returns the material (or None)."""
    me = obj.data
    mat_name = f"{obj.name} statistics"
    if name in (None, "", "none", "NONE"):
        if me.materials and me.materials[0] is not None and me.materials[0].name == mat_name:
            me.materials[0] = None
        return None
    f = field(obj, name)
    mat = bpy.data.materials.get(mat_name) or _statistics_material(mat_name)
    nodes = mat.node_tree.nodes
    nodes["SPHARM attribute"].attribute_name = ATTR + name
    rng = nodes["SPHARM range"]
    rng.inputs[1].default_value, rng.inputs[2].default_value = f.vmin, f.vmax
    _set_ramp(nodes["SPHARM ramp"].color_ramp, f.stops)
    mat.diffuse_color = (*view.ramp_rgba([0.5], f.stops)[0, :3], 1.0)
    if me.materials:
        me.materials[0] = mat
    else:
        me.materials.append(mat)
    me.color_attributes.active_color = me.color_attributes[ATTR + name + "_color"]
    obj[TEST_KEY]["shown"] = name
    return mat


def _statistics_material(name):
    """Attribute (Fac) -> Map Range (vmin..vmax -> 0..1) -> ColorRamp -> Principled BSDF."""
    mat = bpy.data.materials.new(name)
    if mat.node_tree is None:  # Blender 5 materials always have nodes
        mat.use_nodes = True
    nt = mat.node_tree
    bsdf = next(n for n in nt.nodes if n.bl_idname == "ShaderNodeBsdfPrincipled")
    attr = nt.nodes.new("ShaderNodeAttribute")
    attr.name, attr.attribute_type, attr.location = "SPHARM attribute", 'GEOMETRY', (-900, 300)
    rng = nt.nodes.new("ShaderNodeMapRange")
    rng.name, rng.clamp, rng.location = "SPHARM range", True, (-650, 300)
    ramp = nt.nodes.new("ShaderNodeValToRGB")
    ramp.name, ramp.location = "SPHARM ramp", (-420, 300)
    nt.links.new(attr.outputs[2], rng.inputs[0])  # Fac ("Factor" in 4.x+)
    nt.links.new(rng.outputs[0], ramp.inputs[0])
    nt.links.new(ramp.outputs[0], bsdf.inputs["Base Color"])
    return mat


def _set_ramp(ramp, stops):
    """Replace a ColorRamp's elements by the stops (sRGB, stored scene-linear)."""
    els = ramp.elements
    while len(els) > 1:
        els.remove(els[-1])
    linear = view.srgb_to_linear([rgb for _, rgb in stops])
    els[0].position = stops[0][0]
    els[0].color = (*linear[0], 1.0)
    for (pos, _), c in zip(stops[1:], linear[1:]):
        els.new(pos).color = (*c, 1.0)
    ramp.interpolation = 'LINEAR'


def write_legend(obj, name, path):
    """The colour bar of statistic `name` of a mean object as a PNG at path."""
    f = field(obj, name)
    info = obj[TEST_KEY]
    title = f"{f.label}: {info.get('column', '')} {info.get('a', '')} vs {info.get('b', '')}"
    return view.write_legend(f, path, title)


def shown_statistic(obj):
    """The statistic a mean object shows through its material (slot 0), or None."""
    me = getattr(obj, "data", None)
    test = obj.get(TEST_KEY) if TEST_KEY in obj else None
    if test is None or not getattr(me, "materials", None) or me.materials[0] is None:
        return None
    return test.get("shown") if me.materials[0].name == f"{obj.name} statistics" else None


def render_legends(scene, image_path):
    """Beside a rendered image, the legend of each object in the render that shows a
    statistic: <stem>_legend.png (one such object) or <stem>_<object>_legend.png. Returns
    the paths written."""
    shown = [(o, shown_statistic(o)) for o in scene.objects if not o.hide_render]
    shown = [(o, name) for o, name in shown if name]
    image_path = Path(image_path)
    out = []
    for o, name in shown:
        tag = "" if len(shown) == 1 else "_" + bpy.path.clean_name(o.name)
        out.append(write_legend(o, name, image_path.with_name(f"{image_path.stem}{tag}_legend.png")))
    return out


# ----------------------------------------------------------------------------- analyses
def _record(obj, name, summary):
    """Adds (or replaces) an analysis' summary in obj["spharm_analyses"]."""
    analyses = dict(obj.get(ANALYSES_KEY, {}))
    analyses[name] = summary
    obj[ANALYSES_KEY] = analyses


def analyses(obj):
    """{name: summary} of the analyses run on a mean object, in the order they ran."""
    return {k: dict(v) for k, v in obj.get(ANALYSES_KEY, {}).items()}


class RegressJob:
    """The study's fitted shapes along the numeric column (study.regress, run() without bpy)
    at its percentiles, as a trajectory object (finish(), see add_trajectory). label: the
    slider's name (default: the column's), e.g. "age (years)"."""

    def __init__(self, obj, column, covariates=(), label=None,
                 percentiles=view.TRAJECTORY_PERCENTILES, collection=None):
        self.study = _study_of(obj)
        if not column:
            raise SpharmError("a regression needs a numeric Column (e.g. age)")
        self.obj, self.column, self.covariates = obj, column, tuple(covariates)
        self.label, self.percentiles, self.collection = label or column, percentiles, collection

    def run(self, progress=None):
        table = self.study.table()
        x = numeric_column(table, self.column, len(table[next(iter(table))]))
        if x is None:
            raise SpharmError(f"column {self.column!r} is not numeric: a trajectory sweeps a number")
        at = view.trajectory_values(x, self.percentiles)
        return at, self.study.regress(self.column, at, self.covariates)

    def finish(self, result):
        at, shapes = result
        return add_trajectory(self.obj, self.label, at, shapes, self.column, self.covariates,
                              self.collection)


def add_trajectory(mean, label, at, shapes, column=None, covariates=(), collection=None):
    """A new object `<study>_<label>` beside the mean: Basis = the fitted shape at at[0], a
    key "<label> = value" per further value, driven together by the object's custom
    property `label` (at[0]..at[-1]) through piecewise-linear weights
    (view.trajectory_expressions), so the slider shows the fitted shape at its value; the
    property is keyframed as a sweep lo, hi, lo over the mean's sweep frames. Returns it."""
    Fs = mesh_io.mesh_arrays(mean)[1]
    name = (mean.name[:-len("_mean")] if mean.name.endswith("_mean") else mean.name) + f"_{label}"
    obj = mesh_io.new_mesh_object(name, shapes[0], Fs, collection or mean.users_collection[0])
    storage.save_sphere(obj.data, storage.load_sphere(mean.data))
    obj.location = mean.location.copy()
    obj.location.y -= 1.3 * float(np.linalg.norm(np.ptp(np.asarray(shapes[0]), axis=0)))
    obj.shape_key_add(name="Basis", from_mix=False)
    obj[label] = float(at[0])
    obj.id_properties_ui(label).update(min=float(at[0]), max=float(at[-1]), soft_min=float(at[0]),
                                       soft_max=float(at[-1]),
                                       description=f"the fitted shape at this value of {column or label}")
    for a, co, expr in list(zip(at, shapes, view.trajectory_expressions(at, "v")))[1:]:
        kb = obj.shape_key_add(name=view.trajectory_key(label, a), from_mix=False)
        kb.data.foreach_set("co", np.asarray(co, dtype=np.float32).ravel())
        kb.slider_min, kb.slider_max = 0.0, 1.0
        _drive(kb, obj, label, expr, "v")
    frames = mean.get(STUDY_KEY, {}).get("sweep_frames", SWEEP_FRAMES)
    for frame, value in view.sweep_values(at[0], at[-1], *frames):
        obj[label] = value
        obj.keyframe_insert(f'["{label}"]', frame=frame)
    obj[label] = float(at[0])
    obj[TRAJECTORY_KEY] = {"label": label, "column": column or label, "values": [float(a) for a in at],
                           "covariates": list(covariates)}
    _record(mean, f"trajectory {column or label}", {
        "kind": "regress", "column": column or label, "label": label, "object": obj.name,
        "values": [float(a) for a in at], "covariates": list(covariates)})
    obj.data.update()
    return obj


def set_trajectory(obj, value):
    """Set a trajectory object's slider to `value` of its regressor."""
    info = obj.get(TRAJECTORY_KEY)
    if info is None:
        raise SpharmError(f"{obj.name} is not a trajectory: run a regression first")
    obj[info["label"]] = float(value)
    obj.update_tag()


class ClassifyJob:
    """The study's classification of groups a and b of `column` (study.classify, run()
    without bpy); finish() stores accuracy, p-value and per-subject scores on the mean and,
    for a linear method, its direction as a shape key (see add_classification)."""

    def __init__(self, obj, column, a, b, **options):
        self.study = _study_of(obj)
        if not column or a in (None, "") or b in (None, ""):
            raise SpharmError("a classification needs a Column and two of its values, Group A and Group B")
        self.obj, self.column, self.a, self.b, self.options = obj, column, a, b, options

    def run(self, progress=None):
        return self.study.classify(self.column, self.a, self.b, **self.options)

    def finish(self, res):
        return add_classification(self.obj, res, self.column)


def _basis_without(mean, name):
    """The mean's Basis coordinates (N, 3) float32, its key `name` removed first (an analysis
    run again replaces its key)."""
    keys = mean.data.shape_keys.key_blocks
    if name in keys:
        mean.shape_key_remove(keys[name])
    base = np.empty(3 * len(mean.data.vertices), dtype=np.float32)
    keys[0].data.foreach_get("co", base)
    return base.reshape(-1, 3)


def direction_property(method):
    return f"{method.upper()} direction (SD)"


def add_classification(mean, res, column):
    """On the mean: obj["spharm_analyses"]["classify <column>"] with accuracy, p-value and
    the per-subject out-of-fold scores, and for a linear method the shape key
    "<METHOD> direction" = mean + 3 SD along the discriminant direction (towards group a),
    driven by "<METHOD> direction (SD)" in -3..+3. Returns the key block or None."""
    kb = None
    name = f"{res.method.upper()} direction"
    if res.direction is not None:
        co = _basis_without(mean, name) + view.DIRECTION_SIGMA * res.direction_sd * res.direction
        kb = _sigma_key(mean, name, co, direction_property(res.method),
                        f"Along the {res.method} discriminant of {res.a} vs {res.b}, in SDs of "
                        "the subjects' projections (positive: towards a)", view.DIRECTION_SIGMA,
                        view.DIRECTION_SIGMA)
    ids = [str(i) for i in (res.ids if res.ids is not None else range(len(res.scores)))]
    _record(mean, f"classify {column}", {
        "kind": "classify", "column": column, "a": str(res.a), "b": str(res.b),
        "method": res.method, "features": res.features, "cv": str(res.cv),
        "accuracy": float(res.accuracy), "p_value": float(res.p_value), "n_perm": int(res.n_perm),
        "key": name if kb is not None else "",
        "scores": {i: float(v) for i, v in zip(ids, res.scores)}})
    return kb


class LinearModelJob:
    """The study's per-point test of a column (kind "glm": study.glm; "mixed": study.mixed
    with subject=) in run() without bpy; finish() paints it on the mean (add_statistics) and
    records it; a mixed model's rate of change also becomes a shape key."""

    def __init__(self, obj, column, kind="glm", alpha=view.ALPHA, show="p_fwe", **options):
        self.study = _study_of(obj)
        if kind not in ("glm", "mixed"):
            raise SpharmError(f"kind must be 'glm' or 'mixed', got {kind!r}")
        if not column:
            raise SpharmError("the test needs a Column")
        self.obj, self.column, self.kind = obj, column, kind
        self.alpha, self.show, self.options = alpha, show, options

    def run(self, progress=None):
        fn = self.study.glm if self.kind == "glm" else self.study.mixed
        return fn(self.column, **self.options)

    def finish(self, test):
        settings = {"analysis": self.kind, "column": self.column,
                    **{k: (list(v) if isinstance(v, (tuple, list)) else v) for k, v in self.options.items()}}
        add_statistics(self.obj, test, self.alpha, settings=settings)
        if self.kind == "mixed":
            table = self.study.table()
            x = numeric_column(table, self.column, len(test.p) and len(table[self.column]))
            add_rate_key(self.obj, test, self.column, float(np.ptp(x)) or 1.0)
        _record(self.obj, f"{self.kind} {self.column}", {
            "kind": self.kind, "column": self.column, "statistic": test.test,
            "tfce": test.tfce is not None, "n_perm": int(test.n_perm),
            "min_p_fwe": float(np.min(test.p_fwe)),
            "significant_fwe": int(np.sum(np.asarray(test.p_fwe) < self.alpha)), "alpha": self.alpha})
        if self.show:
            show_statistic(self.obj, self.show)
        return test


def rate_name(column):
    return f"{column} rate of change"


def add_rate_key(mean, test, column, units=1.0):
    """Shape key "<column> rate of change" = mean + effect x units (the fitted displacement
    over `units` of the column), slider -1..+1, driven by the property of the same name
    with "(x units)"."""
    name = rate_name(column)
    return _sigma_key(mean, name, _basis_without(mean, name) + units * np.asarray(test.effect),
                      f"{name} (x {units:g})", f"the population's change per {units:g} of {column}",
                      1.0, 1.0)
