"""Step 1, the mesh check: every shared genus-0 mesh passes with the facts of an independent
numpy checker (shared/tools/meshcheck.py); every shared invalid mesh is refused for its known
defect; each defect on a small mesh names the right vertices; bad arrays are refused cleanly."""
import importlib.util
import json

import numpy as np
import pytest

import spharm_tools.core as sp
from spharm_tools.mesh_check import mesh_facts

INVALID = {  # shared/data/invalid: the defect named first (see mesh_check.hpp for the order)
    "neg_bunny_open_35947": "open_boundary",  # also 1113 unreferenced vertices
    "neg_cow_pinch_2903": "non_manifold_vertex",
    "neg_rocker_arm_genus1": "genus",
    "neg_eight_genus2": "genus",
    "neg_elephant_genus3": "genus",
    "neg_nefertiti_nme": "duplicate_faces",  # the duplicates make its 2 non-manifold edges
    "neg_blobby_shuffled": "inconsistent_orientation",
    "neg_blobby_3cc": "open_boundary",  # three open pieces: holes first, components after
    "neg_sctx_lh": "non_manifold_edge",  # also 9 components
}


@pytest.fixture(scope="module")
def oracle(shared_data):
    path = shared_data.parent / "tools" / "meshcheck.py"
    spec = importlib.util.spec_from_file_location("meshcheck_oracle", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def edge_counts(F):
    """Undirected edges of F and how many faces each has (numpy, independent of the core)."""
    E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    return np.unique(E, axis=0, return_counts=True)


@pytest.mark.slow
def test_every_shared_mesh_passes_with_the_oracles_facts(shared_data, oracle):
    paths = sorted((shared_data / "meshes").glob("*.ply")) + sorted((shared_data / "spheres").glob("*.ply"))
    assert len(paths) >= 59
    for path in paths:
        V, F = sp.load_mesh(path)
        r = sp.check_mesh(V, F)
        o = oracle.analyse(*oracle.load(str(path)))
        assert o["genus0_usable"], path.name
        assert (r["n_vertices"], r["n_faces"], r["n_edges"]) == (o["V_file"], o["F_tri"], o["E"]), path.name
        assert (r["euler_characteristic"], r["genus"], r["components"]) == (2, 0, 1), path.name
        assert r["signed_volume"] == pytest.approx(o["signed_volume"], rel=1e-9), path.name
        assert r["oriented_outward"] == (o["signed_volume"] > 0), path.name
        assert np.allclose(r["bbox_min"], o["bbox_min"], atol=6e-6), path.name
        assert np.allclose(r["bbox_max"], o["bbox_max"], atol=6e-6), path.name
        assert r["min_face_angle_deg"] == pytest.approx(o["min_angle_deg"], abs=1e-4), path.name


def test_inward_facing_horse_is_valid_and_reported(shared_data):
    r = sp.check_mesh(*sp.load_mesh(shared_data / "meshes" / "horse_48k.ply"))
    assert r["oriented_outward"] is False and r["signed_volume"] < 0


@pytest.mark.parametrize("name", sorted(INVALID))
def test_invalid_meshes_are_refused_with_the_oracles_counts(shared_data, oracle, name):
    path = shared_data / "invalid" / f"{name}.ply"
    V, F = sp.load_mesh(path)
    with pytest.raises(sp.MeshError) as err:
        sp.check_mesh(V, F)
    assert err.value.defect == INVALID[name], str(err.value)
    f = mesh_facts(V, F)["facts"]
    o = oracle.analyse(*oracle.load(str(path)))
    assert f["n_edges"] == o["E"]
    assert f["boundary_edges"] == o["boundary_edges"]
    assert f["boundary_loops"] == o["boundary_loops"]
    assert f["non_manifold_edges"] == o["nonmanifold_edges"]
    assert f["duplicate_faces"] == o["duplicate_faces"]
    assert f["unreferenced_vertices"] == o["unreferenced_verts"]
    assert len(f["component_sizes"]) == o["components"]
    assert f["euler_characteristic"] == o["euler_chi"]
    if not o["nonmanifold_edges"]:  # the oracle counts these on manifold edges only
        assert f["non_manifold_vertices"] == o["nonmanifold_vertices"]
        assert f["orientation_conflicts"] == o["orientation_conflicts"]
    if o["closed"] and o["manifold"] and o["components"] == 1 and not o["orientation_conflicts"]:
        assert f["genus"] == o["genus"]
    elements = np.asarray(err.value.elements)
    assert np.all((elements >= 0) & (elements < len(V)))
    assert np.array_equal(elements, np.unique(elements))


def test_open_bunny_names_its_holes_then_its_loose_vertices(shared_data):
    V, F = sp.load_mesh(shared_data / "invalid" / "neg_bunny_open_35947.ply")
    with pytest.raises(sp.MeshError) as err:
        sp.check_mesh(V, F)
    msg = str(err.value)
    assert msg.startswith("mesh is open: 5 holes, 223 boundary edges (first at vertices ")
    assert "also found: 1113 unreferenced vertices" in msg
    E, count = edge_counts(F)
    assert np.array_equal(err.value.elements, np.unique(E[count == 1]))


def test_other_invalid_messages_name_the_defect_and_where(shared_data):
    def refuse(name):
        with pytest.raises(sp.MeshError) as err:
            sp.check_mesh(*sp.load_mesh(shared_data / "invalid" / f"{name}.ply"))
        return err.value

    e = refuse("neg_sctx_lh")
    assert "86 (first at vertices" in str(e) and "9 components" in str(e)
    e = refuse("neg_eight_genus2")
    assert "genus 2" in str(e) and "= -2" in str(e) and len(e.elements) == 0
    e = refuse("neg_cow_pinch_2903")
    assert len(e.elements) == 1 and f"first at vertices {e.elements[0]};" in str(e)
    # The faces to flip include both sides of every edge traversed twice the same way.
    V, F = sp.load_mesh(shared_data / "invalid" / "neg_blobby_shuffled.ply")
    e = refuse("neg_blobby_shuffled")
    H = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    _, index, count = np.unique(H, axis=0, return_index=True, return_counts=True)
    assert np.isin(H[index[count > 1]], e.elements).all()
    assert "3069 edges are traversed the same way" in str(e)
    e = refuse("neg_blobby_3cc")
    assert "4 holes" in str(e) and "3 components" in str(e)


# ---------------------------------------------------------------- small hand-made meshes

def blob():
    V, F = sp.icosphere(2)
    return V * [1.0, 0.8, 0.6], F.astype(np.int64)


def torus(n=8, m=6):
    i, j = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
    u, w = 2 * np.pi * i.ravel() / n, 2 * np.pi * j.ravel() / m
    V = np.column_stack([(2 + np.cos(w)) * np.cos(u), (2 + np.cos(w)) * np.sin(u), np.sin(w)])
    a = i * m + j
    b, c, d = ((i + 1) % n) * m + j, ((i + 1) % n) * m + (j + 1) % m, i * m + (j + 1) % m
    F = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return V, F


def test_icosphere_facts():
    V, F = blob()
    r = sp.check_mesh(V, F)
    assert (r["n_vertices"], r["n_faces"], r["n_edges"]) == (162, 320, 480)
    assert r["oriented_outward"] and 0 < r["signed_volume"] < 4 / 3 * np.pi * 0.48
    assert r["bbox_max"] == pytest.approx([1, 0.8, 0.6]) and r["bbox_min"] == pytest.approx([-1, -0.8, -0.6])
    assert 0 < r["min_face_angle_deg"] < 60
    json.dumps(r)  # plain Python values
    inward = sp.check_mesh(V, F[:, ::-1])
    assert not inward["oriented_outward"] and inward["signed_volume"] == pytest.approx(-r["signed_volume"])


def defective(kind):
    """(V, F, defect, vertices that must be selected) for one defect made on the blob."""
    V, F = blob()
    n = len(V)
    if kind == "hole":
        return V, F[1:], "open_boundary", F[0]
    if kind == "flip":
        F[7] = F[7, ::-1]
        return V, F, "inconsistent_orientation", F[7]
    if kind == "repeat":
        F[3, 2] = F[3, 0]
        return V, F, "repeated_index_faces", F[3]
    if kind == "duplicate":
        return V, np.vstack([F, F[5, [1, 2, 0]]]), "duplicate_faces", F[5]
    if kind == "two":
        return np.vstack([V, V + 3]), np.vstack([F, F + n]), "multiple_components", np.arange(n, 2 * n)
    if kind == "pinch":  # a second blob sharing vertex 0 only
        G = F + n - 1
        G[G == n - 1] = 0
        return np.vstack([V, V[1:] - 2 * V[0]]), np.vstack([F, G]), "non_manifold_vertex", [0]
    if kind == "fin":  # a tetrahedron on edge a-b: four faces there, no boundary
        a, b = F[0, 0], F[0, 1]
        fin = np.array([[b, a, n], [a, b, n + 1], [a, n, n + 1], [b, n + 1, n]])
        return np.vstack([V, 2 * V[a], 2 * V[b]]), np.vstack([F, fin]), "non_manifold_edge", [a, b]
    if kind == "loose":
        return np.vstack([V, [5, 5, 5]]), F, "unreferenced_vertices", [n]
    if kind == "flat":
        V[F[9, 1]] = V[F[9, 0]]  # two corners at one position: topology fine, zero area
        return V, F, "degenerate_faces", None
    if kind == "torus":
        return (*torus(), "genus", [])
    raise ValueError(kind)


@pytest.mark.parametrize("kind", ["hole", "flip", "repeat", "duplicate", "two", "pinch", "fin",
                                  "loose", "flat", "torus"])
def test_each_defect_selects_its_vertices(kind):
    V, F, defect, selected = defective(kind)
    V0, F0 = V.copy(), F.copy()
    with pytest.raises(sp.MeshError) as err:
        sp.check_mesh(V, F)
    assert err.value.defect == defect, str(err.value)
    if selected is not None:
        assert np.array_equal(err.value.elements, np.unique(selected)), str(err.value)
    assert np.array_equal(V, V0) and np.array_equal(F, F0)  # inputs untouched


def test_small_defect_messages():
    def message(kind):
        with pytest.raises(sp.MeshError) as err:
            sp.check_mesh(*defective(kind)[:2])
        return str(err.value)

    V, F = blob()
    a, b = sorted(F[0, :2])
    assert message("hole").startswith("mesh is open: 1 hole, 3 boundary edges (first at vertices")
    assert message("two").startswith("mesh has 2 separate components (sizes 162, 162 vertices)")
    assert message("torus").startswith("surface has genus 1 (1 handle): Euler characteristic")
    assert f"first at vertices {a}-{b}; the first has 4 faces" in message("fin")
    assert "flipping 1 face (first at faces 7)" in message("flip")
    assert "zero area to rounding" in message("flat")


@pytest.mark.parametrize("V, F, defect", [
    (np.zeros((0, 3)), np.zeros((0, 3), int), "empty"),
    (np.eye(3), np.zeros((0, 3), int), "empty"),
    ([], [[0, 1, 2]], "empty"),
    (np.zeros((4, 2)), [[0, 1, 2]], "bad_shape"),
    (np.zeros(12), [[0, 1, 2]], "bad_shape"),
    (np.zeros((4, 3)), [[0, 1, 2, 3]], "bad_shape"),
    (np.zeros((4, 3)), [[0.0, 1.0, 2.0]], "bad_shape"),
    (np.zeros((4, 3)), [[True, False, True]], "bad_shape"),
    (np.zeros((4, 3), complex), [[0, 1, 2]], "bad_shape"),
    ([["a", "b", "c"]], [[0, 0, 0]], "bad_shape"),
    ([[0, 0], [1, 2, 3]], [[0, 1, 2]], "bad_shape"),
    (np.eye(3), [[0, 1, -1]], "index_out_of_range"),
    (np.eye(3), [[0, 1, 3]], "index_out_of_range"),
    (np.eye(3), np.array([[0, 1, 2**40]]), "index_out_of_range"),
    (np.eye(3), np.array([[0, 1, 2**64 - 1]], np.uint64), "index_out_of_range"),
    (np.eye(3), np.array([[0, 1, -2**33]]), "index_out_of_range"),
])
def test_bad_arrays_raise_mesh_error(V, F, defect):
    with pytest.raises(sp.MeshError) as err:
        sp.check_mesh(V, F)
    assert err.value.defect == defect, str(err.value)
    assert isinstance(err.value, ValueError)


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_coordinates(value):
    V, F = blob()
    V[[4, 17], 1] = value
    with pytest.raises(sp.MeshError) as err:
        sp.check_mesh(V, F)
    assert err.value.defect == "non_finite"
    assert list(err.value.elements) == [4, 17]
    assert str(err.value).startswith("NaN or Inf coordinates at 2 vertices (first at vertices 4, 17)")


def test_any_integer_or_real_dtype_and_lists_are_accepted():
    V, F = blob()
    expected = sp.check_mesh(V, F)
    for Vx, Fx in [(V.astype(np.float32), F.astype(np.uint16)), (V.tolist(), F.tolist()),
                   (np.asfortranarray(V), np.asfortranarray(F))]:
        r = sp.check_mesh(Vx, Fx)
        assert (r["n_vertices"], r["n_edges"], r["genus"]) == (162, 480, 0)
    assert sp.check_mesh((V * 1e4).astype(int), F)["n_edges"] == expected["n_edges"]


def test_parameterize_checks_the_mesh_once_inside_the_core(monkeypatch):
    """parameterize's one mesh check is the core's: with the Python-side check disabled, a
    valid mesh still maps, and a defective one raises, from C++, the MeshError (message,
    defect, vertices) that check_mesh raises for it."""
    from spharm_tools import _native
    V, F = sp.icosphere(2)
    cases = [F[:-1], np.vstack([F, F[:1]]), np.vstack([F, [[0, 0, 1]]])]  # open, duplicate, repeated
    wanted = []
    for G in cases:
        with pytest.raises(sp.MeshError) as e:
            sp.check_mesh(V, G)
        wanted.append(e.value)

    def python_side_check(*args):
        raise AssertionError("the Python-side mesh check ran")

    monkeypatch.setattr(_native, "check_mesh", python_side_check)
    assert sp.parameterization_quality(V, F, sp.parameterize(V, F))["bijective"]
    for G, want in zip(cases, wanted):
        with pytest.raises(sp.MeshError) as e:
            sp.parameterize(V, G)
        got = e.value
        assert type(got) is sp.MeshError and isinstance(got, sp.SpharmError) and isinstance(got, ValueError)
        assert (str(got), got.defect) == (str(want), want.defect) and want.defect != "none"
        assert np.array_equal(got.elements, want.elements) and len(got.elements) > 0
