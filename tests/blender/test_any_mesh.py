"""Any mesh in the add-on (issue 23): Check Mesh's proxy offer and overlay, maps through a
genus-0 proxy, and the one-click morph of Suzanne (4 holes, 3 parts, no landmarks) written as
shape keys on Suzanne's own vertices."""
import numpy as np
import pytest

import bpy
from spharm_tools.blender import api, storage

from helpers import blob, coords

pytest.importorskip("igl", reason="the genus-0 proxy needs the libigl package (install_deps.sh)")


def suzanne():
    bpy.ops.mesh.primitive_monkey_add()
    obj = bpy.context.active_object
    obj.name = "Suzanne"
    return obj


def test_check_offers_a_proxy_and_shows_it(ctx):
    obj = suzanne()
    with pytest.raises(RuntimeError, match="mesh is open: 4 holes.*Use a Genus-0 Proxy"):
        bpy.ops.spharm.check_mesh()
    assert obj.data[storage.CHECK] != "ok"
    assert bpy.ops.spharm.proxy.poll()
    assert bpy.ops.spharm.proxy(proxy_resolution=48) == {'FINISHED'}
    wire = bpy.data.objects["Suzanne_proxy"]
    assert wire.display_type == 'WIRE' and wire["spharm_proxy_of"] == "Suzanne"
    r = storage.load_dict(obj.data, storage.PROXY)
    assert r["holes_closed"] == 4 and r["parts_joined"] == 2
    V, F, _ = api.mesh_io.mesh_arrays(wire)
    assert api.sp.check_mesh(V, F)["genus"] == 0
    assert len(obj.data.vertices) == 507  # Suzanne herself unchanged
    # Parameterize (Proxy: Auto) maps her through a proxy and says so
    ctx.scene.spharm.proxy_resolution = 48
    assert bpy.ops.spharm.parameterize() == {'FINISHED'}
    assert storage.load_dict(obj.data, storage.QUALITY)["proxy"] == 1
    assert storage.load_sphere(obj.data).shape == (507, 3)
    assert "mesh is open" in storage.load_dict(obj.data, storage.PROXY)["reason"]


def test_morph_selected_suzanne_into_a_blob_on_her_own_vertices(ctx):
    """No landmarks anywhere: landmark-free alignment; the keys live on a copy of Suzanne
    (507 vertices, her faces and UVs), the Basis her own surface, the last key the
    individual on her map."""
    ind = blob("ind", level=3, a=0.3)
    ind.scale = (1.0, 1.0, 1.0)
    tpl = suzanne()
    ctx.view_layer.update()
    for o in ctx.view_layer.objects:
        o.select_set(o in (tpl, ind))
    ctx.view_layer.objects.active = tpl
    s = ctx.scene.spharm
    s.degree, s.frame_end, s.proxy_resolution, s.morph_degrees = 6, 30, 48, "3"
    before = coords(tpl)
    assert bpy.ops.spharm.morph_selected() == {'FINISHED'}
    m = ctx.active_object
    assert m.name == "morph_Suzanne_ind" and m["spharm_morph"]["on_template"] == 1
    assert len(m.data.vertices) == 507 and len(m.data.polygons) == len(tpl.data.polygons)
    assert len(m.data.uv_layers) == len(tpl.data.uv_layers)
    keys = m.data.shape_keys.key_blocks
    assert [k.name for k in keys] == ["Basis", "L3", "L6"]
    basis = np.array([v.co[:] for v in keys["Basis"].data])
    assert np.allclose(basis, before, atol=1e-6)  # the Basis is Suzanne herself
    info = storage.load_dict(ind.data, storage.REGISTRATION)
    assert info["landmarks"] == 0 and info["method"].startswith("foe")
    assert storage.load_dict(tpl.data, storage.PROXY)["holes_closed"] == 4
    # the last key: the individual (registered) on Suzanne's own map, her detail faded out
    Ct, _ = api.coefficients(tpl)
    Ci, _ = api.coefficients(ind, registered=True)
    St = storage.load_sphere(tpl.data)
    last = np.array([v.co[:] for v in keys["L6"].data])
    assert np.allclose(last, api.sp.reconstruct(Ci[: len(Ct)], St), atol=1e-4)
    # ... which is the blob's shape (now in Suzanne's frame): the principal moments of the
    # registered individual on a uniform sampling are the blob's, to 10%, and not Suzanne's
    U, _ = api.sp.icosphere(4)

    def moments(X):
        return np.linalg.eigvalsh(np.cov(X.T))

    # the stage between: degrees 0..3 the individual's, half of Suzanne's detail above 6
    Cm = Ct.copy()
    Cm[:16] = Ci[:16]
    mid = np.array([v.co[:] for v in keys["L3"].data])
    want = api.sp.reconstruct(Cm, St) + 0.5 * (before - api.sp.reconstruct(Ct, St))
    assert np.allclose(mid, want, atol=1e-4)
    mi, mb = moments(api.sp.reconstruct(Ci, U)), moments(coords(ind))
    assert np.allclose(mi, mb, rtol=0.1)
    assert not np.allclose(moments(api.sp.reconstruct(Ct, U)), mb, rtol=0.1)
    assert np.array_equal(coords(tpl), before)  # Suzanne herself unchanged


def test_batch_maps_suzanne_through_a_proxy(ctx, data, tmp_path, capsys):
    from spharm_tools import batch

    tpl = suzanne()
    path = tmp_path / "suzanne.ply"
    api.sp.save_mesh(str(path), *api.mesh_io.mesh_arrays(tpl)[:2])
    out = tmp_path / "out.blend"
    argv = ["--template", str(path), "--individual", str(data / "meshes" / "knight_502.ply"),
            "--proxy", "auto", "--proxy-resolution", "48", "--register", "auto", "--on-template",
            "--degree", "6", "--frames", "1", "20", "--output", str(out)]
    assert batch.main(argv) == 0
    text = capsys.readouterr().out
    assert "mapped through a genus-0 proxy" in text and "proxy: suzanne: mesh is open" in text
    assert "landmark-free" in text
    bpy.ops.wm.open_mainfile(filepath=str(out))
    m = bpy.data.objects["morph_suzanne_knight_502"]
    assert len(m.data.vertices) == 507 and [k.name for k in m.data.shape_keys.key_blocks] == ["Basis", "L6"]


def test_landmarks_on_a_proxy_mapped_individual(ctx):
    """Suzanne as the individual, with landmark groups: her transferred map is not bijective,
    so the registration warps her proxy's certified map (landmarks carried to it) and carries
    the warped map back to her vertices."""
    tpl = blob("tpl", level=3, a=0.3)
    ind = suzanne()
    V = coords(ind)
    tips = [int(np.argmax(V @ d)) for d in np.eye(3)] + [int(np.argmin(V @ d)) for d in np.eye(3)]
    for k, (o, ix) in enumerate([(ind, i) for i in tips]):
        o.vertex_groups.new(name=f"LM_{k + 1:02d}").add([ix], 1.0, 'REPLACE')
    S, _ = api.sp.icosphere(3)
    at = [int(np.argmax(S @ d)) for d in np.eye(3)] + [int(np.argmin(S @ d)) for d in np.eye(3)]
    for k, ix in enumerate(at):
        tpl.vertex_groups.new(name=f"LM_{k + 1:02d}").add([ix], 1.0, 'REPLACE')
    ctx.view_layer.update()
    for o in ctx.view_layer.objects:
        o.select_set(o in (tpl, ind))
    ctx.view_layer.objects.active = tpl
    s = ctx.scene.spharm
    s.degree, s.reg_method, s.frame_end, s.proxy_resolution = 6, "bstps", 30, 48
    assert bpy.ops.spharm.morph_selected() == {'FINISHED'}
    info = storage.load_dict(ind.data, storage.REGISTRATION)
    assert info["landmarks"] == 6 and info["method"] == "bstps"
    assert info["cost_flipped"] == 0  # the proxy's warped map is fold-free
    Sreg = storage.load_sphere(ind.data, storage.SPHERE_REGISTERED)
    assert Sreg.shape == V.shape and np.allclose(np.linalg.norm(Sreg, axis=1), 1, atol=1e-6)
    # her landmarks land near the template's on the sphere
    St = storage.load_sphere(tpl.data)
    err = np.degrees(np.arccos(np.clip(np.sum(Sreg[tips] * St[at], axis=1), -1, 1)))
    # each landmark sits within the offset of its proxy vertex before the warp, and the
    # smooth warp about doubles that at most: the proxy vertex meets the template's landmark
    assert info["landmark_error_deg"] < 0.1
    assert err.max() < 2 * info["proxy_landmark_offset_deg"] + 1
    assert len(ctx.active_object.data.vertices) == len(tpl.data.vertices)  # the morph on the template
