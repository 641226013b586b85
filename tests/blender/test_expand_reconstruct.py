"""Expansion and reconstruction through the panel's operators, on generated blobs and on a
shared mesh with its reference sphere; storage survives saving and reopening the .blend."""
import numpy as np
import pytest

import bpy
import spharm_tools.core as sp
from spharm_tools.blender import api, mesh_io, storage
from spharm_tools.blender.operators import classes as operator_classes

from helpers import activate, blob, coords, mesh_object


def expand(obj, degree, method="auto"):
    activate(obj)
    s = bpy.context.scene.spharm
    s.degree, s.expand_method = degree, method
    return bpy.ops.spharm.expand()


def test_every_operator_is_undoable():
    for c in operator_classes:
        assert {'REGISTER', 'UNDO'} <= c.bl_options, c.__name__


def test_expand_stores_the_least_squares_coefficients(ctx):
    obj = blob("blob")
    before = coords(obj)
    assert expand(obj, 6, "lsf") == {'FINISHED'}
    C, meta = storage.load_coefficients(obj.data)
    assert C.shape == (49, 3) and meta["degree"] == 6 and meta["n_vertices"] == len(before)
    # oracle: the same least squares solved densely by numpy on the stored map
    S = storage.load_sphere(obj.data)
    theta, phi = sp.sphere_angles(S)
    Y = sp.sph_harm(6, theta, phi)
    C_ref = np.linalg.lstsq(Y, before.astype(np.complex128), rcond=None)[0]
    assert np.abs(C - C_ref).max() < 1e-9
    assert np.array_equal(coords(obj), before)  # the user's geometry is untouched


@pytest.mark.parametrize("sampling, size, n", [("icosphere", 2, 162), ("icosphere", 4, 2562),
                                               ("latlong", (10, 20), 8 * 20 + 2)])
def test_reconstruction_vertex_counts(ctx, sampling, size, n):
    obj = blob("blob")
    expand(obj, 8)
    s = ctx.scene.spharm
    s.sampling, s.recon_degree = sampling, 5
    if sampling == "icosphere":
        s.ico_level = size
    else:
        s.n_theta, s.n_phi = size
    assert bpy.ops.spharm.reconstruct() == {'FINISHED'}
    rec = ctx.active_object
    assert rec is not obj and rec.name == "blob_L5" and len(rec.data.vertices) == n
    # the new object is the truncated synthesis at its own sampling points, and carries both
    C, _ = storage.load_coefficients(obj.data)
    S2 = storage.load_sphere(rec.data)
    assert np.abs(coords(rec) - sp.reconstruct(C, S2, 5)).max() < 1e-5
    C2, meta2 = storage.load_coefficients(rec.data)
    assert meta2["degree"] == 5 and np.array_equal(C2, C[:36])


def test_reconstruction_is_expandable_again(ctx):
    """Every step works on its results: a reconstruction carries a map and can be re-expanded."""
    obj = blob("blob")
    expand(obj, 6)
    ctx.scene.spharm.recon_degree, ctx.scene.spharm.ico_level = -1, 3
    bpy.ops.spharm.reconstruct()
    rec = ctx.active_object
    expand(rec, 6)
    C0, _ = storage.load_coefficients(obj.data)
    C1, _ = storage.load_coefficients(rec.data)
    assert np.abs(C1 - C0).max() < 1e-4  # float32 vertices of the reconstruction


def test_reconstruct_above_expansion_degree_is_refused(ctx):
    obj = blob("blob")
    expand(obj, 4)
    n_objects = len(bpy.data.objects)
    ctx.scene.spharm.recon_degree = 9
    with pytest.raises(RuntimeError, match="must be in 0..4"):
        bpy.ops.spharm.reconstruct()
    assert len(bpy.data.objects) == n_objects


def test_steps_out_of_order_say_what_to_do(ctx):
    S, F = sp.icosphere(2)
    obj = activate(mesh_io.new_mesh_object("plain", 2 * S, F))
    with pytest.raises(RuntimeError, match="no sphere map"):
        bpy.ops.spharm.expand()
    with pytest.raises(RuntimeError, match="Expand it first"):
        bpy.ops.spharm.reconstruct()
    assert storage.COEFFS not in obj.data


def test_cancelled_expansion_stores_nothing(ctx):
    obj = blob("blob", level=4)
    job = api.ExpandJob(obj, 20, "cg")
    with pytest.raises(sp.Cancelled):
        job.run(lambda f: False)
    assert storage.COEFFS not in obj.data


def test_save_and_reload_keep_map_and_coefficients(ctx, tmp_path):
    obj = blob("blob")
    expand(obj, 7)
    C, _ = storage.load_coefficients(obj.data)
    S = storage.load_sphere(obj.data)
    path = str(tmp_path / "saved.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.read_homefile(use_empty=True)
    assert "blob" not in bpy.data.objects
    bpy.ops.wm.open_mainfile(filepath=path)
    me = bpy.data.objects["blob"].data
    C2, meta = storage.load_coefficients(me)
    assert np.array_equal(C2, C) and meta["degree"] == 7  # float64 in custom properties
    assert np.abs(storage.load_sphere(me) - S).max() < 1e-6  # float32 attribute
    assert storage.load_dict(me, storage.QUALITY)["flipped"] == 0


def test_reference_sphere_of_a_shared_mesh(ctx, data):
    """spot_2930 with Praun-Hoppe's map: quality as measured independently in NOTES.md
    (0 flips, ADC avg 1.324), then a fit whose error falls with the degree."""
    obj = mesh_object(data / "meshes" / "spot_2930.ply", "spot")
    sphere = mesh_object(data / "spheres" / "spot_2930_sphere_praunhoppe.ply", "spot_sphere")
    activate(obj)
    ctx.scene.spharm.sphere_source = sphere
    assert bpy.ops.spharm.sphere_from_object() == {'FINISHED'}
    q = storage.load_dict(obj.data, storage.QUALITY)
    assert q["flipped"] == 0 and q["adc_avg"] == pytest.approx(1.324, abs=0.01)
    V = coords(obj)
    errors = []
    for L in (4, 12):
        expand(obj, L)
        C, _ = storage.load_coefficients(obj.data)
        errors.append(sp.reconstruction_error(V, sp.reconstruct(C, storage.load_sphere(obj.data)))[1])
    assert errors[1] < 0.6 * errors[0] and errors[1] < 0.03


def test_sphere_object_shows_the_map(ctx):
    obj = blob("blob", level=2)
    activate(obj)
    assert bpy.ops.spharm.sphere_object() == {'FINISHED'}
    sph = bpy.data.objects["blob_sphere"]
    P = coords(sph)
    assert len(sph.data.polygons) == len(obj.data.polygons)
    assert np.abs(np.linalg.norm(P, axis=1) - 1).max() < 1e-6


def test_stale_coefficients_are_refused(ctx):
    """Coefficients fitted before the mesh was edited (vertex count changed) are not used."""
    obj = blob("blob", level=2)
    expand(obj, 4)
    obj.data.vertices.add(1)
    with pytest.raises(RuntimeError, match="fitted on 162 vertices"):
        bpy.ops.spharm.reconstruct()


def test_the_panels_menus_list_the_cores_enumerations(ctx):
    """Each menu is the enumeration the core (or the owning module) exports, defaults
    included: the solver menu offers every method expand accepts, the fast pass too."""
    from spharm_tools import _native, expansion, parameterization, registration

    s = ctx.scene.spharm
    props = s.bl_rna.properties

    def items(name):
        return [i.identifier for i in props[name].enum_items]

    assert items("expand_method") == list(expansion.METHODS) and "fast" in items("expand_method")
    assert items("param_method") == list(parameterization.METHODS)
    assert items("param_length_term") == list(parameterization.LENGTH_TERMS)
    assert items("reg_method") == list(api.REGISTRATION_METHODS)
    assert s.reg_method == registration.DEFAULT_METHOD == api.DEFAULTS["register"]
    assert s.expand_method == expansion.DEFAULT_METHOD
    assert (s.ico_level, s.n_theta, s.n_phi) == (api.DEFAULTS["level"], api.DEFAULTS["n_theta"],
                                                   api.DEFAULTS["n_phi"])
    assert s.landmark_prefix == api.DEFAULT_PREFIX
    method = _native.ParameterizeOptions().method
    assert s.param_length_weight == pytest.approx(_native.method_length_weight(method))


def test_expand_with_the_fast_pass_from_the_panel(ctx):
    """The solver menu's fast pass reaches the core: the same least-squares fit as lsf."""
    from spharm_tools import _native

    if not _native.fast_pass_available():
        pytest.skip("this build has no fast pass (built without ducc0)")
    obj = blob("blob")
    assert expand(obj, 6, "lsf") == {'FINISHED'}
    C_lsf, _ = storage.load_coefficients(obj.data)
    assert expand(obj, 6, "fast") == {'FINISHED'}
    C_fast, meta = storage.load_coefficients(obj.data)
    assert meta["method"] == "fast"
    # the fast pass stops once its squared residual exceeds the least-squares minimum by
    # less than fast_excess of it (expand.hpp)
    V, S = coords(obj), storage.load_sphere(obj.data)
    r_lsf, r_fast = (((V - sp.reconstruct(C, S)) ** 2).sum() for C in (C_lsf, C_fast))
    assert r_lsf <= r_fast <= (1 + _native.ExpandOptions().fast_excess) * r_lsf * (1 + 1e-9)
