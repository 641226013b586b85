"""Settings of the SPHARM panel (Scene.spharm), the state of a running job
(WindowManager.spharm_job) and the add-on preferences. The operators read their options from
Scene.spharm, so a script sets the same properties a user sets in the panel and runs the
operator. The options of the core's parameterize and expand are typed properties whose
defaults are read from the core (each default lives there once)."""

import builtins
import types

import bpy
from bpy.props import (BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty,
                       StringProperty)

from .. import _native, _validate, expansion, native_isa, parameterization, proxy
from . import api, landmarks

ADDON = __package__.rpartition(".")[0]  # spharm_tools, or bl_ext.<repo>.spharm_tools
DEFAULT_DEGREE = api.DEFAULTS["degree"]  # of a new scene, unless the add-on preferences say otherwise


def _items(names, text):
    """EnumProperty items of the enumeration `names` (the core's or the owning module's
    list), each with its (label, tooltip) from `text`: a name without its text fails here."""
    return [(n, *text[n]) for n in names]


_param_items = _items(parameterization.METHODS, {
    "equal_area": ("Equal Area", "Area distortion first, a small length term keeps triangles from shearing"),
    "low_stretch": ("Low Stretch", "Area and length distortion balanced"),
})
_length_term_items = _items(parameterization.LENGTH_TERMS, {
    "symmetric": ("Symmetric", "Lengths neither stretched nor squeezed on the sphere (symmetric Dirichlet)"),
    "stretch": ("Stretch", "Only surface lengths squeezed on the sphere cost (L2 stretch, as Praun-Hoppe)"),
})
_expand_items = _items(expansion.METHODS, {
    "auto": ("Auto", "The fastest exact least-squares solver for this size"),
    "lsf": ("LSF", "Normal equations, direct solve (exact; memory grows as L^4)"),
    "irf": ("IRF", "The paper's iterative residual fitting, band by band"),
    "cg": ("CG", "Matrix-free conjugate gradients"),
    "fast": ("FAST", "Conjugate gradients through NUFFT transforms (builds with ducc0 only)"),
})
_proxy_items = _items(proxy.PROXY_MODES, {
    "auto": ("Auto", "A mesh that fails the check, or a very large one, is mapped through a "
                     "genus-0 proxy; a clean genus-0 mesh gets its own certified map"),
    "always": ("Always", "Always map a genus-0 proxy and carry its map to the mesh's vertices"),
    "never": ("Never", "Only the mesh's own certified map (a mesh that fails the check stops)"),
})
_sampling_items = _items(api.SAMPLINGS, {
    "icosphere": ("Icosphere", "Icosahedral subdivision: 10*4^level+2 vertices"),
    "latlong": ("Lat-Long", "Latitude-longitude grid with one vertex per pole"),
})
_reg_items = _items(api.REGISTRATION_METHODS, {
    "object": ("Object Space", "Similarity alignment of the landmarks only"),
    "bstps": ("BSTPS", "Basic spherical thin-plate spline"),
    "hstps": ("HSTPS", "Hierarchical spherical thin-plate spline"),
    "r-bstps": ("R-BSTPS", "Rotation search, then BSTPS"),
    "r-hstps": ("R-HSTPS", "Rotation search, then HSTPS"),
})
_param_defaults = _validate.option_defaults(_native.ParameterizeOptions)
_expand_defaults = _validate.option_defaults(_native.ExpandOptions)
_method_weights = {m: _native.method_length_weight(m) for m in parameterization.METHODS}
_LENGTH_WEIGHT_TIP = ("Set the weight of the length-distortion term (off: the method's own, "
                      + ", ".join(f"{w:g} {m.replace('_', '-')}" for m, w in _method_weights.items()) + ")")

# Tooltips of the core's parameterize options (defaults: the native ParameterizeOptions).
PARAM_OPTION_HELP = {
    "area_power": ("Area Power", "Exponent of the area term: above 1 weighs the worst faces more"),
    "level_growth": ("Level Growth", "Relax the whole map each time the vertex count grows by this factor"),
    "level_sweeps": ("Level Sweeps", "Vertex-local sweeps at each refinement level"),
    "level_global_steps": ("Level Steps", "Whole-mesh L-BFGS steps at each refinement level"),
    "final_sweeps": ("Final Rounds", "Rounds at full resolution (L-BFGS steps and a local sweep each)"),
    "global_steps": ("Round Steps", "L-BFGS steps in each final round"),
    "vertex_iterations": ("Vertex Steps", "Descent steps per vertex visit"),
    "tolerance": ("Tolerance", "Stop the final rounds when a round lowers the energy by less than this fraction"),
}
EXPAND_OPTION_HELP = {
    "irf": {"irf_initial_degree": ("First Degree", "IRF: degrees 0..this fitted first"),
            "irf_band": ("Band", "IRF: degrees fitted together in each later band"),
            "irf_passes": ("Sweeps", "IRF: most sweeps over the bands (1: the paper's single sweep)"),
            "irf_tol": ("Sweep Tolerance", "IRF: stop when a sweep lowers the residual by less than this")},
    "cg": {"max_iter": ("Max Passes", "Most conjugate-gradient passes")},
    "lsf": {"max_gram_gb": ("Memory Limit (GB)", "Refuse the direct solve above this Gram-matrix size")},
}


def _typed(name, default, label, tip):
    if isinstance(default, bool):
        return BoolProperty(name=label, default=default, description=tip)
    if isinstance(default, int):
        return IntProperty(name=label, default=default, min=0, description=tip)
    return FloatProperty(name=label, default=float(default), min=0.0, precision=6 if default < 0.01 else 3,
                         description=tip)


def detached(func):
    """`func` (two arguments) as a bpy.props callback (update=, poll=) that holds no reference
    to its module: it looks `func` up by name in sys.modules at each call.

    Why: bpy 4.2 (the module from PyPI) keeps every property callback alive after its class is
    unregistered. A callback's globals hold `bpy`, so the bpy module is never freed while Python
    shuts down and Blender's clean exit (run when it is freed) never happens; the C++ static
    destructors then free Blender's space types after the interpreter is gone, and
    bpy_class_free's PyGILState_Ensure segfaults (exit 139, gdb: SpaceType::~SpaceType ->
    bpy_class_free -> PyThreadState_New(interp=0x0)). A callback whose globals are only the
    builtins leaves that chain open: the process exits 0. Later Blenders are unaffected."""
    where = (func.__module__, func.__qualname__)
    return types.FunctionType(_FORWARD, {"__builtins__": builtins}, func.__name__, None,
                              (types.CellType(where),))


def _forwarder():
    where = None

    def forward(a, b):
        module, name = where
        return getattr(__import__("sys").modules[module], name)(a, b)
    return forward


_FORWARD = _forwarder().__code__


def _is_mesh(self, obj):
    return obj.type == 'MESH'


def _overlay_update(self, context):
    landmarks.set_overlay(context, self.show_landmarks)


def param_options(s):
    """{option: value} of the core's parameterize set in the panel."""
    out = {k: getattr(s, "param_" + k) for k in PARAM_OPTION_HELP}
    out["length_term"] = s.param_length_term
    if s.param_custom_length:
        out["length_weight"] = s.param_length_weight
    return out


def expand_options(s, method):
    """{option: value} of the core's expand for `method` set in the panel (none for auto)."""
    return {k: getattr(s, "expand_" + k) for k in EXPAND_OPTION_HELP.get(method, {})}


class SPHARM_Settings(bpy.types.PropertyGroup):
    param_method: EnumProperty(name="Method", items=_param_items,
                               description="Spherical parameterization method")
    param_custom_length: BoolProperty(name="Length Weight", default=False,
                                      description=_LENGTH_WEIGHT_TIP)
    param_length_weight: FloatProperty(name="Weight", default=_method_weights[_param_defaults["method"]], min=0.0,
                                       description="Weight of the length-distortion term against the area term")
    param_length_term: EnumProperty(name="Length Term", items=_length_term_items,
                                    default=_param_defaults["length_term"],
                                    description="What the length-distortion term prices")
    proxy: EnumProperty(name="Proxy", default=api.DEFAULTS["proxy"], items=_proxy_items,
        description="Map any mesh (open, in parts, non-manifold, with handles, very large) through a "
                    "closed genus-0 proxy; the map is carried back to the mesh's own vertices")
    proxy_resolution: IntProperty(name="Proxy Voxels", default=0, min=0, max=1024,
                                  description="The genus-0 proxy's voxels along the mesh's longest "
                                              "side (0: the core's default); raise it for thin parts")
    sphere_source: PointerProperty(name="Sphere Object", type=bpy.types.Object, poll=detached(_is_mesh),
                                   description="A mesh with the same vertices on a sphere (e.g. an "
                                               "imported reference sphere) to use as the map")
    degree: IntProperty(name="Degree", default=DEFAULT_DEGREE, min=0, max=200,
                        description="Expansion degree L: (L+1)^2 coefficients per coordinate")
    expand_method: EnumProperty(name="Solver", default=api.DEFAULTS["expand_method"], items=_expand_items,
                                description="Least-squares solver of the expansion")
    use_registered: BoolProperty(name="Registered Map", default=False,
                                 description="Expand / reconstruct on the registered sphere map")
    recon_degree: IntProperty(name="Degree", default=-1, min=-1, max=200,
                              description="Reconstruction degree; -1 uses the expansion degree")
    sampling: EnumProperty(name="Sampling", default=api.DEFAULTS["sampling"], items=_sampling_items,
        description="Sphere points the surface is rebuilt on")
    ico_level: IntProperty(name="Level", default=api.DEFAULTS["level"], min=0, max=8,
                           description="Icosphere subdivisions: 10*4^level+2 vertices (4: 2562)")
    n_theta: IntProperty(name="Rows", default=api.DEFAULTS["n_theta"], min=3, max=2048, description="Latitude rows of the grid")
    n_phi: IntProperty(name="Columns", default=api.DEFAULTS["n_phi"], min=3, max=4096, description="Longitude columns of the grid")
    landmark_prefix: StringProperty(name="Prefix", default=api.DEFAULT_PREFIX,
                                    description="Landmarks are vertex groups named with this prefix, "
                                                "ordered by name (numbers compared numerically)")
    show_landmarks: BoolProperty(name="Show Landmarks", default=False, update=detached(_overlay_update),
                                 description="Draw the landmarks of the active object and the template "
                                             "as labelled points in the viewport")
    landmark_mismatch: StringProperty(name="Mismatch", default="",
                                      description="Names found on one side only at the last Match")
    template: PointerProperty(name="Template", type=bpy.types.Object, poll=detached(_is_mesh),
                              description="Template object with the same landmark names")
    reg_method: EnumProperty(name="Registration", default=api.DEFAULTS["register"], items=_reg_items,
        description="How the individual's sphere map is warped so its landmarks meet the template's")
    frame_start: IntProperty(name="Start", default=1, min=0, description="First frame of the morph (the template)")
    frame_end: IntProperty(name="End", default=60, min=1, description="Last frame of the morph (the individual)")
    morph_degrees: StringProperty(name="Stages", default="",
                                  description="Intermediate degrees, comma-separated (e.g. 2,5,10): "
                                              "the morph changes coarse shape first")


# The core's options as typed properties, named param_<option> / expand_<option>, with the
# defaults of the C++ option structs (the one copy of each).
for _k, (_label, _tip) in PARAM_OPTION_HELP.items():
    SPHARM_Settings.__annotations__["param_" + _k] = _typed(_k, _param_defaults[_k], _label, _tip)
for _group in EXPAND_OPTION_HELP.values():
    for _k, (_label, _tip) in _group.items():
        SPHARM_Settings.__annotations__["expand_" + _k] = _typed(_k, _expand_defaults[_k], _label, _tip)


class SPHARM_Job(bpy.types.PropertyGroup):
    running: StringProperty(name="Running", default="", description="The step running in the background")
    progress: FloatProperty(name="Progress", default=0.0, min=0.0, max=1.0, subtype='FACTOR',
                            description="Fraction done of the running step")


class SPHARM_Preferences(bpy.types.AddonPreferences):
    bl_idname = ADDON

    threads: IntProperty(name="Threads", default=0, min=0, max=256,
                         description="Threads for the long steps (0: all cores)")
    default_degree: IntProperty(name="Default Degree", default=DEFAULT_DEGREE, min=0, max=200,
                                description="Expansion degree of a scene the add-on has not set yet")

    def draw(self, context):
        row = self.layout.row()
        row.prop(self, "threads")
        row.prop(self, "default_degree")
        self.layout.label(text=f"Native module: {native_isa()}", icon='INFO')  # for bug reports


def preferences(context=None):
    """The add-on preferences, or None where the add-on was registered without being
    enabled (tests, scripts)."""
    addon = (context or bpy.context).preferences.addons.get(ADDON)
    return addon.preferences if addon is not None else None


def threads(context=None):
    """Threads the preferences ask for (0: all)."""
    prefs = preferences(context)
    return prefs.threads if prefs is not None else 0


@bpy.app.handlers.persistent
def _apply_default_degree(*_):
    """Scenes whose SPHARM settings were never stored start at the preferred degree."""
    prefs = preferences()
    if prefs is None:
        return
    for scene in bpy.data.scenes:
        if scene.get("spharm") is None:
            scene.spharm.degree = prefs.default_degree


classes = (SPHARM_Settings, SPHARM_Job, SPHARM_Preferences)


def register():
    for c in classes:
        bpy.utils.register_class(c)
    bpy.types.Scene.spharm = PointerProperty(type=SPHARM_Settings)
    bpy.types.WindowManager.spharm_job = PointerProperty(type=SPHARM_Job)
    bpy.app.handlers.load_post.append(_apply_default_degree)


def unregister():
    if _apply_default_degree in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(_apply_default_degree)
    del bpy.types.WindowManager.spharm_job
    del bpy.types.Scene.spharm
    for c in reversed(classes):
        bpy.utils.unregister_class(c)
