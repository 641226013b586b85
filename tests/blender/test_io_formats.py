"""File > Import / Export of the interchange formats (blender/io_formats.py): surfaces arrive
with their spherical map attached (and SPHARM-MAT coefficients), and leave with them."""
import importlib.util

import numpy as np
import pytest

import bpy
import spharm_tools.core as sp
from spharm_tools.blender import storage

from helpers import blob_vertices, coords

S0, F0 = sp.icosphere(2)
V0 = blob_vertices(S0)
needs_nibabel = pytest.mark.skipif(importlib.util.find_spec("nibabel") is None,
                                   reason="GIfTI and FreeSurfer need nibabel")


def _import(path):
    assert bpy.ops.import_mesh.spharm_surface(filepath=str(path)) == {'FINISHED'}
    return bpy.context.active_object


def _map(obj):
    return storage.load_sphere(obj.data)


@pytest.mark.parametrize("surf, sphere", [
    pytest.param("lh.white", "lh.sphere", marks=needs_nibabel),
    pytest.param("x.white.gii", "x.sphere.gii", marks=needs_nibabel),
    ("x_surf.meta", "x_para.meta"),
])
def test_import_attaches_the_map_beside_the_surface(ctx, tmp_path, surf, sphere):
    sp.save_mesh(tmp_path / surf, V0, F0)
    sp.save_mesh(tmp_path / sphere, 100 * S0, F0)  # FreeSurfer-like radius: normalised on import
    obj = _import(tmp_path / surf)
    np.testing.assert_allclose(coords(obj), V0, atol=1e-6)
    np.testing.assert_allclose(_map(obj), S0, atol=1e-6)
    assert obj.data[storage.QUALITY]["flipped"] == 0


def test_import_spharmmat_des_with_map_and_coefficients(ctx, tmp_path):
    C = sp.expand(V0, S0, 6)
    sp.save_coefficients(tmp_path / "x_des.mat", C, V=V0, F=F0, S=S0)
    obj = _import(tmp_path / "x_des.mat")
    np.testing.assert_allclose(_map(obj), S0, atol=1e-6)
    C2, meta = storage.load_coefficients(obj.data)
    np.testing.assert_array_equal(C2, C)
    assert meta["method"] == "imported spharm-mat"
    # and out again: a _des file with the same contents
    assert bpy.ops.export_mesh.spharm_surface(filepath=str(tmp_path / "y_des.mat")) == {'FINISHED'}
    C3, _ = sp.load_coefficients(tmp_path / "y_des.mat")
    np.testing.assert_array_equal(C3, C)
    np.testing.assert_allclose(sp.load_sphere(tmp_path / "y_des.mat"), S0, atol=1e-6)


def test_import_without_map_and_refusal(ctx, tmp_path):
    sp.save_mesh(tmp_path / "lone.meta", V0, F0)
    obj = _import(tmp_path / "lone.meta")
    assert _map(obj) is None
    (tmp_path / "bad.meta").write_text("ObjectType = Mesh\nNPoints = 3\nPoints =\n0 0 0 0\n")
    n = len(bpy.data.objects)
    with pytest.raises(RuntimeError, match=r"bad\.meta"):
        bpy.ops.import_mesh.spharm_surface(filepath=str(tmp_path / "bad.meta"))
    assert len(bpy.data.objects) == n


def test_export_meta_writes_its_para(ctx, tmp_path):
    sp.save_mesh(tmp_path / "a_surf.meta", V0, F0)
    sp.save_mesh(tmp_path / "a_para.meta", S0, F0)
    _import(tmp_path / "a_surf.meta")
    assert bpy.ops.export_mesh.spharm_surface(filepath=str(tmp_path / "b_surf.meta")) == {'FINISHED'}
    V, F = sp.load_mesh(tmp_path / "b_surf.meta")
    np.testing.assert_array_equal(F, F0)
    np.testing.assert_allclose(V, V0, atol=1e-6)
    np.testing.assert_allclose(sp.load_sphere(tmp_path / "b_para.meta", V), S0, atol=1e-6)


def test_import_shared_spharmpdm_surface(ctx, data):
    obj = _import(data / "cohorts/spharmmat_hippo/meta/a01_l_hippo_fix_surf.meta")
    assert len(obj.data.vertices) == 3856 and _map(obj) is not None


def test_import_segmentation(ctx, data):
    """A SPHARM-MAT bim through File > Import: the closed genus-0 surface that
    sp.segmentation_to_mesh makes, in world coordinates; a missing label is refused."""
    path = data / "cohorts/spharmmat_hippo/bim/a03_l_hippo_bim.mat"
    assert bpy.ops.import_mesh.spharm_segmentation(filepath=str(path), smooth=2) == {'FINISHED'}
    obj = bpy.context.active_object
    V, F = sp.segmentation_to_mesh(*sp.load_segmentation(path), smooth=2)
    np.testing.assert_allclose(coords(obj), V, atol=1e-4)
    assert bpy.ops.spharm.check_mesh() == {'FINISHED'}
    n = len(bpy.data.objects)
    with pytest.raises(RuntimeError, match="no voxel with label 9"):
        bpy.ops.import_mesh.spharm_segmentation(filepath=str(path), label=9)
    assert len(bpy.data.objects) == n
