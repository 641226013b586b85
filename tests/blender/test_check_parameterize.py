"""Step 1 and 2 as a user meets them: the panel's check names what is wrong with an invalid
mesh (shared/data/invalid), selects it in Edit Mode and leaves the object as it was;
parameterization stores a bijective map with its quality figures."""
import numpy as np
import pytest

import bpy
import spharm_tools.core as sp
from spharm_tools.blender import mesh_io, storage

from helpers import activate, blob_vertices, coords, mesh_object

INVALID = [  # file, a word the message must contain, whether vertices get selected
    ("neg_bunny_open_35947", "boundary", True),
    ("neg_eight_genus2", "genus", False),
    ("neg_blobby_3cc", "component", True),
    ("neg_nefertiti_nme", "manifold", True),
    ("neg_blobby_shuffled", "orient", True),
]


@pytest.mark.parametrize("name, words, selects", INVALID)
def test_check_refuses_invalid_mesh(ctx, data, name, words, selects):
    obj = activate(mesh_object(data / "invalid" / f"{name}.ply"))
    before = coords(obj)
    with pytest.raises(RuntimeError, match=f"(?i){words}"):
        bpy.ops.spharm.check_mesh()
    assert words in obj.data[storage.CHECK].lower()
    if obj.mode == 'EDIT':
        bpy.ops.object.mode_set(mode='OBJECT')
    assert np.array_equal(coords(obj), before)
    if selects:  # the offending vertices, not the whole mesh
        selected = np.zeros(len(obj.data.vertices), dtype=bool)
        obj.data.vertices.foreach_get("select", selected)
        assert selected.any() and not selected.all()
    # the later steps refuse it too without a proxy (Proxy: Never), and add nothing to it
    with pytest.raises(RuntimeError):
        bpy.ops.spharm.parameterize(proxy="never")
    assert storage.SPHERE not in obj.data.attributes
    assert np.array_equal(coords(obj), before)


def test_check_accepts_a_closed_genus0_mesh(ctx, data):
    obj = activate(mesh_object(data / "meshes" / "knight_502.ply"))
    assert bpy.ops.spharm.check_mesh() == {'FINISHED'}
    assert obj.data[storage.CHECK] == "ok"


def test_check_selects_the_hole_of_an_opened_blob(ctx):
    S, F = sp.icosphere(2)
    obj = activate(mesh_io.new_mesh_object("open", blob_vertices(S), F[1:]))  # one face missing
    with pytest.raises(RuntimeError, match="(?i)boundary"):
        bpy.ops.spharm.check_mesh()
    assert obj.mode == 'EDIT'
    bpy.ops.object.mode_set(mode='OBJECT')
    assert {v.index for v in obj.data.vertices if v.select} == set(F[0].tolist())


def test_parameterize_a_shared_mesh(ctx, data):
    obj = activate(mesh_object(data / "meshes" / "spot_2930.ply", "spot"))
    before = coords(obj)
    ctx.scene.spharm.param_level_growth = 1.0  # the typed options reach the core, which refuses this
    with pytest.raises(RuntimeError, match="level_growth must be a finite number > 1"):
        bpy.ops.spharm.parameterize()
    assert storage.load_sphere(obj.data) is None
    ctx.scene.spharm.param_level_growth = 1.2
    ctx.scene.spharm.param_final_sweeps = 2
    assert bpy.ops.spharm.parameterize() == {'FINISHED'}
    S = storage.load_sphere(obj.data)
    assert S is not None and S.shape == before.shape
    q = storage.load_dict(obj.data, storage.QUALITY)
    assert q["flipped"] == 0 and 1 <= q["adc_avg"] < 3
    assert np.array_equal(coords(obj), before)


def test_a_jobs_worker_thread_yields_the_cpu_to_the_ui(addon):
    """The worker of a long step lowers its own priority (Linux, per thread), not Blender's."""
    import os
    import threading

    from spharm_tools.blender import operators

    main = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())
    seen = []

    def worker():
        operators._yield_cpu_to_the_ui()
        seen.append(os.getpriority(os.PRIO_PROCESS, threading.get_native_id()))

    t = threading.Thread(target=worker)
    t.start()
    t.join()
    assert seen == [min(19, main + 10)]
    assert os.getpriority(os.PRIO_PROCESS, threading.get_native_id()) == main
