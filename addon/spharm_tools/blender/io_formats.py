"""File > Import / Export entries for the interchange formats (spharm_tools.formats): surfaces
come in with their spherical map attached (and SPHARM-MAT coefficients when the file has
them); the active object goes out with its map and coefficients where the format holds them.
Only moves data between Blender and the bpy-free core."""
from pathlib import Path

import bpy
from bpy.props import BoolProperty, IntProperty, StringProperty
from bpy_extras.io_utils import ExportHelper, ImportHelper

from .. import core as sp
from .. import formats
from . import api, mesh_io, storage

_GLOB = "*.gii;*.meta;*.mat;*.vtk;*.vtu;*.vtp;lh.*;rh.*"
_IMAGE_GLOB = "*.nii;*.nii.gz;*.hdr;*.img;*.nrrd;*.nhdr;*.gipl;*.mat"


def import_surface(filepath, attach_map=True, collection=None):
    """Read a surface file into a new object; attach its map (formats.companion_map) and, for
    SPHARM-MAT .mat files with fvec, its coefficients. Returns (object, map path or None)."""
    V, F = sp.load_mesh(filepath)
    map_path = formats.companion_map(filepath) if attach_map else None
    S = sp.load_sphere(map_path, V) if map_path is not None else None
    obj = mesh_io.new_mesh_object(Path(filepath).name, V, F, collection)
    if S is not None:
        api.set_sphere(obj, S)
        if Path(filepath).suffix.lower() == ".mat" and "fvec" in formats.spharmmat.load(filepath):
            C, info = sp.load_coefficients(filepath)
            storage.save_coefficients(obj.data, C, method="imported " + info["format"],
                                      sphere=storage.SPHERE)
    return obj, map_path


def import_segmentation(filepath, label=None, smooth=0, collection=None):
    """A label image (sp.load_segmentation) as a new object holding its closed genus-0 surface
    (sp.segmentation_to_mesh) in world coordinates."""
    mask, affine = sp.load_segmentation(filepath, label)
    V, F = sp.segmentation_to_mesh(mask, affine, smooth)
    return mesh_io.new_mesh_object(Path(filepath).name, V, F, collection)


def export_surface(obj, filepath):
    """Write obj's mesh to `filepath` (format by extension). A .mat also gets the map and the
    coefficients fitted on it (a SPHARM-MAT _des file); X_surf.meta also writes X_para.meta."""
    V, F, _ = mesh_io.mesh_arrays(obj)
    S = storage.load_sphere(obj.data)
    p = Path(filepath)
    if p.suffix.lower() == ".mat" and S is not None:
        C, _ = storage.load_coefficients(obj.data)
        if C is not None:
            sp.save_coefficients(p, C, V=V, F=F, S=S)
            return
    sp.save_mesh(p, V, F)
    if S is not None and p.name.endswith("_surf.meta"):
        sp.save_mesh(p.with_name(p.name[:-len("_surf.meta")] + "_para.meta"), S, F)


class SPHARM_OT_import_surface(bpy.types.Operator, ImportHelper):
    """Import a GIfTI, FreeSurfer, MetaIO, SPHARM-MAT or VTK surface with its spherical map"""
    bl_idname = "import_mesh.spharm_surface"
    bl_label = "Import SPHARM Surface"
    bl_options = {'REGISTER', 'UNDO'}

    filter_glob: StringProperty(default=_GLOB, options={'HIDDEN'})
    attach_map: BoolProperty(name="Attach Map", default=True,
                             description="Also read the surface's spherical map (lh.sphere, "
                                         "_para.meta, sph_verts, ...) when it is found")

    def execute(self, context):
        try:
            obj, map_path = import_surface(self.filepath, self.attach_map)
        except sp.SpharmError as e:
            self.report({'ERROR'}, str(e))
            return {'CANCELLED'}
        _make_active(context, obj)
        self.report({'INFO'}, f"{obj.name}: {len(obj.data.vertices)} vertices"
                    + (f", map from {Path(map_path).name}" if map_path else ", no map"))
        return {'FINISHED'}


class SPHARM_OT_import_segmentation(bpy.types.Operator, ImportHelper):
    """Import a label image (NIfTI, Analyze, NRRD, GIPL, SPHARM-MAT bim) as a closed genus-0
    surface: largest component, cavities filled, handles removed"""
    bl_idname = "import_mesh.spharm_segmentation"
    bl_label = "Import Segmentation as Surface"
    bl_options = {'REGISTER', 'UNDO'}

    filter_glob: StringProperty(default=_IMAGE_GLOB, options={'HIDDEN'})
    label: IntProperty(name="Label", default=0, min=0,
                       description="The label value to keep (0: every nonzero voxel)")
    smooth: IntProperty(name="Smoothing Passes", default=0, min=0, max=1000,
                        description="Taubin smoothing passes (vertices only: the topology stays)")

    def execute(self, context):
        try:
            obj = import_segmentation(self.filepath, self.label or None, self.smooth)
        except sp.SpharmError as e:
            self.report({'ERROR'}, str(e))
            return {'CANCELLED'}
        _make_active(context, obj)
        self.report({'INFO'}, f"{obj.name}: {len(obj.data.vertices)} vertices")
        return {'FINISHED'}


class SPHARM_OT_export_surface(bpy.types.Operator, ExportHelper):
    """Export the active mesh as GIfTI, FreeSurfer, MetaIO, SPHARM-MAT or VTK"""
    bl_idname = "export_mesh.spharm_surface"
    bl_label = "Export SPHARM Surface"

    filename_ext = ".gii"
    check_extension = None  # FreeSurfer names (lh.white) carry no extension
    filter_glob: StringProperty(default=_GLOB, options={'HIDDEN'})

    @classmethod
    def poll(cls, context):
        return context.active_object is not None and context.active_object.type == 'MESH'

    def execute(self, context):
        try:
            export_surface(context.active_object, self.filepath)
        except sp.SpharmError as e:
            self.report({'ERROR'}, str(e))
            return {'CANCELLED'}
        return {'FINISHED'}


def _make_active(context, obj):
    for o in context.selected_objects:
        o.select_set(False)
    obj.select_set(True)
    context.view_layer.objects.active = obj


def _menu_import(self, context):
    self.layout.operator(SPHARM_OT_import_surface.bl_idname,
                         text="SPHARM Surface (.gii, FreeSurfer, .meta, .mat, .vtk)")
    self.layout.operator(SPHARM_OT_import_segmentation.bl_idname,
                         text="SPHARM Segmentation (.nii, .nrrd, .gipl, .mat)")


def _menu_export(self, context):
    self.layout.operator(SPHARM_OT_export_surface.bl_idname,
                         text="SPHARM Surface (.gii, FreeSurfer, .meta, .mat, .vtk)")


classes = [SPHARM_OT_import_surface, SPHARM_OT_import_segmentation, SPHARM_OT_export_surface]


def register():
    for c in classes:
        bpy.utils.register_class(c)
    bpy.types.TOPBAR_MT_file_import.append(_menu_import)
    bpy.types.TOPBAR_MT_file_export.append(_menu_export)


def unregister():
    bpy.types.TOPBAR_MT_file_export.remove(_menu_export)
    bpy.types.TOPBAR_MT_file_import.remove(_menu_import)
    for c in reversed(classes):
        bpy.utils.unregister_class(c)
