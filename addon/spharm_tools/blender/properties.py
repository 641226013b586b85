"""Settings of the SPHARM panel (Scene.spharm) and the state of a running job
(WindowManager.spharm_job). The operators read their options from Scene.spharm, so a script
sets the same properties a user sets in the panel and runs the operator."""
import bpy
from bpy.props import (BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty,
                       StringProperty)

from ..parameterization import METHODS as PARAM_METHODS

_param_items = [(m, m, f"Method {m!r} of spharm_tools.core.parameterize") for m in PARAM_METHODS]


def _is_mesh(self, obj):
    return obj.type == 'MESH'


class SPHARM_Settings(bpy.types.PropertyGroup):
    param_method: EnumProperty(name="Method", items=_param_items,
                               description="Spherical parameterization method of the core")
    param_options: StringProperty(name="Options", default="",
                                  description="Options of the core's parameterize as name=value, "
                                              "comma-separated (e.g. final_sweeps=5)")
    sphere_source: PointerProperty(name="Sphere Object", type=bpy.types.Object, poll=_is_mesh,
                                   description="A mesh with the same vertices on a sphere (e.g. an "
                                               "imported reference sphere) to use as the map")
    degree: IntProperty(name="Degree", default=15, min=0, max=200,
                        description="Expansion degree L: (L+1)^2 coefficients per coordinate")
    expand_method: EnumProperty(name="Method", default="auto", items=[
        (m, m.upper() if m != "auto" else "Auto", d) for m, d in (
            ("auto", "The fastest exact least-squares solver for this size"),
            ("lsf", "Normal equations, direct solve (exact; memory grows as L^4)"),
            ("irf", "The paper's iterative residual fitting, band by band"),
            ("cg", "Matrix-free conjugate gradients"))])
    use_registered: BoolProperty(name="Registered Map", default=False,
                                 description="Expand / reconstruct on the registered sphere map")
    recon_degree: IntProperty(name="Degree", default=-1, min=-1, max=200,
                              description="Reconstruction degree; -1 uses the expansion degree")
    sampling: EnumProperty(name="Sampling", default="icosphere", items=[
        ("icosphere", "Icosphere", "Icosahedral subdivision: 10*4^level+2 vertices"),
        ("latlong", "Lat-Long", "Latitude-longitude grid with one vertex per pole")])
    ico_level: IntProperty(name="Level", default=4, min=0, max=8)
    n_theta: IntProperty(name="Rows", default=64, min=3, max=2048)
    n_phi: IntProperty(name="Columns", default=128, min=3, max=4096)
    landmark_prefix: StringProperty(name="Prefix", default="LM_",
                                    description="Landmarks are vertex groups named with this prefix, "
                                                "ordered by name (numbers compared numerically)")
    template: PointerProperty(name="Template", type=bpy.types.Object, poll=_is_mesh,
                              description="Template object with the same landmark names")
    reg_method: EnumProperty(name="Registration", default="r-hstps", items=[
        ("object", "Object Space", "Similarity alignment of the landmarks only"),
        ("bstps", "BSTPS", "Basic spherical thin-plate spline"),
        ("hstps", "HSTPS", "Hierarchical spherical thin-plate spline"),
        ("r-bstps", "R-BSTPS", "Rotation search, then BSTPS"),
        ("r-hstps", "R-HSTPS", "Rotation search, then HSTPS")])
    frame_start: IntProperty(name="Start", default=1, min=0)
    frame_end: IntProperty(name="End", default=60, min=1)
    morph_degrees: StringProperty(name="Stages", default="",
                                  description="Intermediate degrees, comma-separated (e.g. 2,5,10): "
                                              "the morph changes coarse shape first")


class SPHARM_Job(bpy.types.PropertyGroup):
    running: StringProperty(name="Running", default="")
    progress: FloatProperty(name="Progress", default=0.0, min=0.0, max=1.0, subtype='FACTOR')


classes = (SPHARM_Settings, SPHARM_Job)


def register():
    for c in classes:
        bpy.utils.register_class(c)
    bpy.types.Scene.spharm = PointerProperty(type=SPHARM_Settings)
    bpy.types.WindowManager.spharm_job = PointerProperty(type=SPHARM_Job)


def unregister():
    del bpy.types.WindowManager.spharm_job
    del bpy.types.Scene.spharm
    for c in reversed(classes):
        bpy.utils.unregister_class(c)
