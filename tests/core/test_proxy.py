"""Any mesh onto the sphere (spharm_tools.proxy): genus-0 proxies of meshes check_mesh refuses
(Blender's Suzanne, an open cylinder, overlapping spheres, a non-manifold fin, a torus,
duplicated vertices), judged against the known truth of each, and the map carried back."""
import importlib.util

import numpy as np
import pytest
from scipy.spatial import cKDTree

import spharm_tools.core as sp

pytest.importorskip("igl", reason="the genus-0 proxy needs the libigl package (install_deps.sh)")


def _polys_to_tris(polys):
    return np.array([[p[0], p[k], p[k + 1]] for p in polys for k in range(1, len(p) - 1)])


@pytest.fixture(scope="module")
def suzanne():
    """Blender's Suzanne as arrays (507 vertices, 500 faces, fan-triangulated): 4 holes and 3
    parts (head, two eyes)."""
    if importlib.util.find_spec("bpy") is None:
        pytest.skip("Suzanne comes from Blender's bpy module (pip install bpy), not installed")
    import bpy

    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.mesh.primitive_monkey_add()
    me = bpy.context.active_object.data
    V = np.array([v.co[:] for v in me.vertices], dtype=np.float64)
    F = _polys_to_tris([list(p.vertices) for p in me.polygons])
    bpy.ops.wm.read_homefile(use_empty=True)
    return V, F


def _tube(nu, nv, point, closed_v):
    """Quad grid over (u, v) in [0, 1) x [0, 1] (v closed or not), triangulated."""
    u = np.arange(nu) / nu
    v = np.arange(nv) / nv if closed_v else np.linspace(0, 1, nv)
    U, W = np.meshgrid(u, v, indexing="ij")
    V = point(U.ravel(), W.ravel())
    idx = lambda i, j: (i % nu) * nv + (j % nv)  # noqa: E731
    F = []
    for i in range(nu):
        for j in range(nv if closed_v else nv - 1):
            F += [[idx(i, j), idx(i + 1, j), idx(i + 1, j + 1)], [idx(i, j), idx(i + 1, j + 1), idx(i, j + 1)]]
    return V, np.array(F)


def _surface_samples(V, F, n=20):
    """Points spread over every triangle (barycentric grid of step 1/n)."""
    a, b = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    keep = a + b <= n
    w = np.stack([a[keep], b[keep], n - a[keep] - b[keep]], axis=1) / n
    return np.einsum("kw,fwj->fkj", w, V[F]).reshape(-1, 3)


def _check_distances(V, p):
    """The report's distances against an independent estimate: nearest dense samples of the
    proxy (an upper bound of the true distance, within the sample spacing of it)."""
    X = _surface_samples(p.V, p.F)
    d, _ = cKDTree(X).query(V)
    spacing = np.linalg.norm(p.V[p.F[:, 1]] - p.V[p.F[:, 0]], axis=1).max() / 20
    r = p.report
    assert r["distance_max"] <= d.max() + 1e-9
    assert r["distance_max"] >= d.max() - spacing
    assert abs(r["distance_mean"] - d.mean()) <= spacing
    assert r["distance_mean"] <= r["distance_p95"] <= r["distance_max"]


def test_suzanne_proxy_is_genus0_and_close(suzanne):
    V, F = suzanne
    assert len(V) == 507
    with pytest.raises(sp.MeshError):
        sp.check_mesh(V, F)
    p = sp.genus0_proxy(V, F, resolution=64)
    facts = sp.check_mesh(p.V, p.F)
    assert facts["genus"] == 0 and facts["components"] == 1
    r = p.report
    assert r["holes_closed"] == 4  # Blender's own figure for Suzanne (and the issue's)
    assert r["parts_joined"] == 2 and r["parts_dropped"] == []  # the eyes join the head
    assert len(p.V) == 2000  # the default target: the vertex count clamped to 2000..20000
    _check_distances(V, p)
    # within a few voxels of the original (Suzanne is 2.7 wide, a voxel 0.043)
    assert r["distance_p95"] < 2 * r["voxel_size"]
    lo, hi = V.min(axis=0), V.max(axis=0)
    assert all(np.all((lo <= s) & (s <= hi)) for s in np.asarray(r["handles_cut"]).reshape(-1, 3))


def test_open_cylinder(tmp_path):
    V, F = _tube(32, 17, lambda u, v: np.stack([np.cos(2 * np.pi * u), np.sin(2 * np.pi * u),
                                                 3 * v - 1.5], axis=1), closed_v=False)
    p = sp.genus0_proxy(V, F, resolution=64)
    sp.check_mesh(p.V, p.F)
    assert p.report["holes_closed"] == 2
    assert p.report["parts_joined"] == 0 and p.report["handles_cut"] == []
    _check_distances(V, p)
    # the proxy stays inside the capped cylinder's box, to a voxel
    h = p.report["voxel_size"]
    assert np.all(np.hypot(p.V[:, 0], p.V[:, 1]) < 1 + h) and np.all(np.abs(p.V[:, 2]) < 1.5 + h)


def test_two_overlapping_spheres_join():
    S, Fs = sp.icosphere(3)
    V = np.concatenate([S, S + [1.2, 0, 0]])
    F = np.concatenate([Fs, Fs + len(S)])
    p = sp.genus0_proxy(V, F, resolution=64)
    facts = sp.check_mesh(p.V, p.F)
    assert p.report["parts_joined"] == 1 and p.report["holes_closed"] == 0
    # the union's volume (two unit balls 1.2 apart, less their lens) within 5% (the voxels,
    # the smoothing and the icospheres' own inscribed volume)
    union = 2 * 4 / 3 * np.pi - np.pi * (4 + 1.2) * (2 - 1.2) ** 2 / 12
    assert abs(abs(facts["signed_volume"]) - union) < 0.05 * union


def test_non_manifold_fin_is_ignored():
    """A closed cube with a fin (one triangle) on an edge: three faces at that edge."""
    V = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    V, F = np.concatenate([V, [[0.5, -0.6, -0.6]]]), np.array(
        [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
         [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3], [0, 4, 8]])
    assert sp.mesh_facts(V, F)["facts"]["non_manifold_edges"] == 1
    p = sp.genus0_proxy(V, F, resolution=32)
    facts = sp.check_mesh(p.V, p.F)
    assert p.report["non_manifold_edges"] == 1
    assert abs(abs(facts["signed_volume"]) - 1.0) < 0.1  # the cube's volume; the fin has none


def test_torus_handle_cut_at_its_place():
    R, r = 1.0, 0.35
    V, F = _tube(48, 24, lambda u, v: np.stack([
        (R + r * np.cos(2 * np.pi * v)) * np.cos(2 * np.pi * u),
        (R + r * np.cos(2 * np.pi * v)) * np.sin(2 * np.pi * u), r * np.sin(2 * np.pi * v)], axis=1),
        closed_v=True)
    assert sp.mesh_facts(V, F)["facts"]["genus"] == 1
    p = sp.genus0_proxy(V, F, resolution=48)
    assert sp.check_mesh(p.V, p.F)["genus"] == 0
    (site,) = p.report["handles_cut"]
    # cut through the tube (within its radius of the core circle) or across the hole (in
    # the torus' plane, inside the ring)
    s = np.asarray(site)
    ring = abs(np.hypot(s[0], s[1]) - R)
    assert np.hypot(ring, s[2]) <= r + p.report["voxel_size"] or \
        (abs(s[2]) <= r and np.hypot(s[0], s[1]) < R)


def test_duplicated_vertices_are_a_seam_not_holes():
    S, Fs = sp.icosphere(2)
    # every face gets its own three vertices: a triangle soup of the closed sphere
    V, F = S[Fs.ravel()], np.arange(3 * len(Fs)).reshape(-1, 3)
    assert sp.mesh_facts(V, F)["defect"] != "none"
    p = sp.genus0_proxy(V, F, resolution=32, target_vertices=500)
    sp.check_mesh(p.V, p.F)
    # the counts are on the welded mesh; its loose faces are the parts the proxy joins
    assert p.report["holes_closed"] == 0 and p.report["parts_joined"] == len(Fs) - 1
    assert p.report["duplicate_vertices"] == len(V) - len(S)
    assert len(p.V) == 500


def test_transfer_map_agrees_with_the_direct_map():
    """A clean genus-0 mesh: the map through its proxy and the mesh's own certified map,
    aligned by the best rotation (a map is fixed up to one), agree to 0.02 rad RMS and 0.05
    rad at worst (the two relaxations' optima differ a little; the proxy lies within a voxel
    of the mesh)."""
    V, F = _ellipsoid()
    S0 = sp.parameterize(V, F)
    S1, p = sp.sphere_map(V, F, proxy="always", resolution=48, target_vertices=1000)
    assert p is not None and S1.shape == V.shape
    # the public transfer gives what sphere_map's (on its cached closest points) gave
    assert np.allclose(sp.transfer_map(V, F, p.V, p.F, p.S), S1, atol=1e-12)
    assert np.allclose(np.linalg.norm(S1, axis=1), 1)
    from scipy.spatial.transform import Rotation
    rot, _ = Rotation.align_vectors(S0, S1)
    err = np.arccos(np.clip(np.sum(rot.apply(S1) * S0, axis=1), -1, 1))
    assert np.sqrt(np.mean(err ** 2)) < 0.02 and err.max() < 0.05
    assert p.report["transfer_folded"] == 0


def _ellipsoid():
    S, F = sp.icosphere(3)
    return S * [1.6, 1.0, 0.7], F


def test_sphere_map_auto_chooses(caplog):
    V, F = _ellipsoid()
    with caplog.at_level("INFO", logger="spharm_tools"):
        S, p = sp.sphere_map(V, F)
    assert p is None and sp.parameterization_quality(V, F, S)["bijective"]
    assert "certified" in caplog.text
    Vo, Fo = V, F[:-1]  # one face off: open
    with caplog.at_level("INFO", logger="spharm_tools"):
        S, p = sp.sphere_map(Vo, Fo, resolution=48, target_vertices=400)
    assert p is not None and "open" in p.report["reason"] and "proxy" in caplog.text
    with pytest.raises(sp.MeshError):
        sp.sphere_map(Vo, Fo, proxy="never")
    with pytest.raises(sp.SpharmError, match="unknown proxy"):
        sp.sphere_map(V, F, proxy="sometimes")


def test_no_volume_is_refused():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    with pytest.raises(sp.MeshError, match="encloses no volume"):
        sp.genus0_proxy(V, np.array([[0, 1, 2]]), resolution=16)


def test_manifest_proxy_column(tmp_path, monkeypatch):
    """A cohort row with proxy=auto maps its open mesh through a proxy; the same mesh with an
    empty cell (never) fails in the mesh check, naming its row."""
    from spharm_tools import proxy
    from spharm_tools.population import manifest, pipeline

    monkeypatch.setitem(proxy.DEFAULTS, "resolution", 32)  # a small proxy: a quick test
    monkeypatch.setitem(proxy.DEFAULTS, "min_vertices", 300)

    V, F = _ellipsoid()
    sp.save_mesh(str(tmp_path / "open.ply"), V, F[:-1])
    (tmp_path / "m.csv").write_text("id,mesh,proxy\na,open.ply,auto\nb,open.ply,\n")
    a, b = manifest.read_manifest(tmp_path / "m.csv").subjects
    assert (a.proxy, b.proxy) == ("auto", "never") and "proxy" not in a.covariates
    settings = pipeline.resolve_settings(degree=4)
    st = pipeline._prepare(a, settings, 4)
    assert st["S"].shape == V.shape and np.allclose(np.linalg.norm(st["S"], axis=1), 1)
    with pytest.raises(pipeline._Fail, match="row 3, column mesh.*open"):
        pipeline._prepare(b, settings, 4)
    (tmp_path / "bad.csv").write_text("id,mesh,proxy\na,open.ply,sometimes\n")
    with pytest.raises(sp.SpharmError, match="row 2, column proxy"):
        manifest.read_manifest(tmp_path / "bad.csv")


def test_sphere_map_auto_maps_a_proxy_of_a_large_clean_mesh(monkeypatch, caplog):
    from spharm_tools import proxy

    monkeypatch.setitem(proxy.DEFAULTS, "large", 100)  # the ellipsoid's 642 vertices are "large"
    V, F = _ellipsoid()
    sp.check_mesh(V, F)
    with caplog.at_level("INFO", logger="spharm_tools"):
        S, p = sp.sphere_map(V, F, resolution=32, target_vertices=300)
    assert p is not None and "642 vertices, above 100" in p.report["reason"]
    assert "642 vertices, above 100" in caplog.text and len(p.V) == 300
    assert S.shape == V.shape


def test_parts_apart_are_bridged():
    """Two unit spheres 0.6 apart (a gap of 11 voxels): one proxy, joined by one bridge in the
    gap, with both spheres' points close to it."""
    S, Fs = sp.icosphere(3)
    V = np.concatenate([S, S + [2.6, 0, 0]])
    F = np.concatenate([Fs, Fs + len(S)])
    p = sp.genus0_proxy(V, F, resolution=64)
    assert sp.check_mesh(p.V, p.F)["components"] == 1
    r = p.report
    assert r["parts_joined"] == 1 and r["parts_dropped"] == []
    (b,) = r["bridges"]
    # in the gap, where the spheres come closest: points of a unit sphere within a voxel
    # (0.056) of its point nearest the other lie within sqrt(2 * 0.056) = 0.33 of the axis
    assert 1.0 < b[0] < 1.6 and np.hypot(b[1], b[2]) < 0.35
    assert r["distance_p95"] < 2 * r["voxel_size"]


def test_shuffled_orientation_is_mended_first():
    """An ellipsoid with every other face turned inside out: the winding number of the faces
    as given would cancel; oriented alike first, the proxy is the ellipsoid (volume within 5%)."""
    V, F = _ellipsoid()
    F = F.copy()
    F[::2] = F[::2, ::-1]
    assert sp.mesh_facts(V, F)["defect"] == "inconsistent_orientation"
    S, p = sp.sphere_map(V, F, proxy="always", resolution=48, target_vertices=500)
    vol = abs(sp.check_mesh(p.V, p.F)["signed_volume"])
    truth = abs(sp.check_mesh(*_ellipsoid())["signed_volume"])
    assert abs(vol - truth) < 0.05 * truth
    # the turned faces are known: folds are judged on the faces oriented alike
    assert np.array_equal(p.turned, np.arange(len(F)) % 2 == 0) or \
        np.array_equal(p.turned, np.arange(len(F)) % 2 == 1)
    assert p.report["transfer_folded"] == 0


@pytest.mark.parametrize("name", ["neg_eight_genus2", "neg_elephant_genus3", "neg_blobby_3cc"])
def test_shared_invalid_meshes(shared_data, name):
    """Shared meshes the check refuses: the proxy passes it, cuts as many handles as the mesh's
    genus (its Euler characteristic says), joins its parts, and stays within two voxels of
    it at the 95th percentile (four where handles were cut: a tunnel's fill covers its rim)."""
    V, F = sp.load_mesh(str(shared_data / "invalid" / f"{name}.ply"))
    facts = sp.mesh_facts(V, F)["facts"]
    p = sp.genus0_proxy(V, F, resolution=64)
    sp.check_mesh(p.V, p.F)
    r = p.report
    if facts["topology_known"] and len(facts["component_sizes"]) == 1:
        assert len(r["handles_cut"]) == facts["genus"]
    assert r["parts_joined"] == len(facts["component_sizes"]) - 1
    assert r["distance_p95"] < (4 if r["handles_cut"] else 2) * r["voxel_size"]
