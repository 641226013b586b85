"""Label images to closed genus-0 surfaces (spharm_tools.segmentation): digital topology on
small synthetic volumes with known answers, and SPHARM-MAT's 20 shared segmentations
(bim/ raw, fix/ topology-fixed) through the whole map pipeline."""
import numpy as np
import pytest
from scipy import ndimage

import spharm_tools.core as sp
from spharm_tools import segmentation as seg

COHORT = "cohorts/spharmmat_hippo"


def _grid(n):
    return np.mgrid[-n:n + 1, -n:n + 1, -n:n + 1].astype(float)


def _edge_use(F):
    E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    return np.unique(E, axis=0, return_counts=True)


def _links_are_cycles(F, n):
    """Every vertex's faces form one cycle (a disc around it): the manifold vertex condition."""
    nxt = {}
    for f in F:
        for i in range(3):
            nxt.setdefault(f[i], {})[f[(i + 1) % 3]] = f[(i + 2) % 3]
    for v in range(n):
        ring = nxt[v]
        start = next(iter(ring))
        x, steps = ring[start], 1
        while x != start and steps <= len(ring):
            x, steps = ring[x], steps + 1
        if steps != len(ring):
            return False
    return True


def test_cube_surface_is_exact():
    """A 2x2x2 block: 24 boundary faces, 26 corner vertices, volume 8, outward, genus 0."""
    m = np.zeros((4, 4, 4), bool)
    m[1:3, 1:3, 1:3] = True
    V, F = sp.segmentation_to_mesh(m)
    r = sp.check_mesh(V, F)
    assert (r["n_vertices"], r["n_faces"], r["genus"]) == (26, 48, 0)
    assert r["signed_volume"] == pytest.approx(8.0)
    assert r["bbox_min"] == [0.5] * 3 and r["bbox_max"] == [2.5] * 3  # voxel faces at +-1/2


def test_random_volumes_give_closed_manifolds_with_the_digital_euler_number():
    """Random 5^3 volumes (many edge and corner contacts): every edge in exactly two
    triangles, every vertex link one cycle (a closed 2-manifold), one surface piece per
    boundary between an object 6-component and a background 18-component (counted by scipy on
    the voxels), and the genus from the corner table equal to the surface's own V - E + F."""
    rng = np.random.default_rng(7)
    s6 = ndimage.generate_binary_structure(3, 1)
    s18 = ndimage.generate_binary_structure(3, 2)
    for trial in range(40):
        b = np.pad(rng.random((5, 5, 5)) < 0.45, 1)
        V, F = seg.voxel_surface(b)
        _, use = _edge_use(F)
        assert np.all(use == 2), trial
        assert _links_are_cycles(F, len(V)), trial
        # Components of the surface = object 6-components + enclosed 18-background pieces.
        n_obj = ndimage.label(b, s6)[1]
        n_bg = ndimage.label(~b, s18)[1]
        A = np.zeros((len(V), len(V)), bool)
        A[F[:, 0], F[:, 1]] = A[F[:, 1], F[:, 2]] = A[F[:, 2], F[:, 0]] = True
        from scipy.sparse.csgraph import connected_components
        n_surf = connected_components(A, directed=False)[0]
        assert n_surf == n_obj + n_bg - 1, trial
        n_edges = len(_edge_use(F)[0])
        assert seg.euler_characteristic(b) == len(V) - n_edges + len(F), trial


def test_cavity_is_filled_and_small_pieces_dropped():
    x, y, z = _grid(8)
    shell = (x**2 + y**2 + z**2 <= 49) & (x**2 + y**2 + z**2 > 9)
    m = shell.copy()
    m[0, 0, 0] = True  # a separate voxel: not the largest component
    V, F = sp.segmentation_to_mesh(m)
    r = sp.check_mesh(V, F)
    solid = ndimage.binary_fill_holes(shell)
    assert r["signed_volume"] == pytest.approx(solid.sum())
    assert r["genus"] == 0 and r["components"] == 1


def test_thin_handle_is_cut_and_thick_torus_refused():
    x, y, z = _grid(12)
    ball = x**2 + y**2 + z**2 <= 25
    m = ball.copy()
    m[17:21, 12, 12] = True   # a one-voxel wire from the ball's surface ...
    m[20, 12, 12:16] = True   # ... up ...
    m[12:21, 12, 15] = True   # ... and back into the ball: one thin handle
    assert seg.genus(seg.fill_cavities(seg.largest_component(np.pad(m, 2)))) == 1
    V, F = sp.segmentation_to_mesh(m)
    r = sp.check_mesh(V, F)
    assert r["genus"] == 0
    # Only the wire changes: the volume stays between the ball's and the ball-and-wire's.
    assert ball.sum() <= r["signed_volume"] <= m.sum()

    R, rr = 9, 4
    x, y, z = _grid(14)
    torus = (np.sqrt(x**2 + y**2) - R) ** 2 + z**2 <= rr * rr
    A = np.diag([2.0, 2.0, 2.0, 1.0])
    A[:3, 3] = [10, 20, 30]
    with pytest.raises(sp.MeshError, match=r"1 handle") as e:
        sp.segmentation_to_mesh(torus, A)
    assert e.value.defect == "genus"
    # The named site is on the torus tube, in world coordinates.
    site = np.array([float(t) for t in str(e.value).split("near (world coordinates) (")[1]
                     .split(")")[0].split(",")])
    p = (site - A[:3, 3]) / 2 - 14  # back to grid coordinates centred on the torus
    assert abs(np.hypot(p[0], p[1]) - R) <= rr + 1 and abs(p[2]) <= rr + 1


def test_affine_and_smoothing():
    x, y, z = _grid(6)
    m = x**2 + 2 * y**2 + 3 * z**2 <= 30
    V0, F0 = sp.segmentation_to_mesh(m)
    A = np.array([[0, 0, -1.5, 4], [2.0, 0, 0, -1], [0, 1.0, 0, 7], [0, 0, 0, 1]])
    V1, F1 = sp.segmentation_to_mesh(m, A)
    np.testing.assert_allclose(V1, V0 @ A[:3, :3].T + A[:3, 3], atol=1e-12)
    r1 = sp.check_mesh(V1, F1)
    assert r1["oriented_outward"]  # the mirroring affine (det < 0) keeps faces outward
    assert r1["signed_volume"] == pytest.approx(m.sum() * abs(np.linalg.det(A[:3, :3])))
    Vs, Fs = sp.segmentation_to_mesh(m, smooth=10)
    np.testing.assert_array_equal(Fs, F0)  # smoothing moves vertices only
    rs = sp.check_mesh(Vs, Fs)
    assert rs["genus"] == 0 and rs["min_face_angle_deg"] > 0
    # Taubin keeps the volume near the voxel count while rounding the staircase.
    assert abs(rs["signed_volume"] / m.sum() - 1) < 0.05
    assert np.abs(Vs - V0).max() > 0.05


def test_refusals():
    with pytest.raises(sp.SpharmError, match="empty"):
        sp.segmentation_to_mesh(np.zeros((3, 3, 3)))
    with pytest.raises(sp.SpharmError, match="3-D"):
        sp.segmentation_to_mesh(np.ones((3, 3)))
    with pytest.raises(sp.SpharmError, match="affine"):
        sp.segmentation_to_mesh(np.ones((3, 3, 3)), np.eye(3))
    with pytest.raises(sp.SpharmError, match="smooth"):
        sp.segmentation_to_mesh(np.ones((3, 3, 3)), smooth=-1)
    m = np.ones((3, 3, 3), np.uint8)
    before = m.copy()
    sp.segmentation_to_mesh(m)
    np.testing.assert_array_equal(m, before)


@pytest.fixture(scope="module")
def cohort(shared_data):
    return shared_data / COHORT


@pytest.mark.slow
@pytest.mark.parametrize("stage", ["bim", "fix"])
def test_shared_segmentations_map_without_flips(cohort, stage):
    """All 20 SPHARM-MAT segmentations: closed genus-0 surfaces that sp.parameterize maps
    bijectively. From bim/, the object we keep matches SPHARM-MAT's own fix/ in volume
    within a few voxels."""
    files = sorted((cohort / stage).glob("*.mat"))
    assert len(files) == 10
    for f in files:
        mask, A = sp.load_segmentation(f)
        V, F = sp.segmentation_to_mesh(mask, A)
        r = sp.check_mesh(V, F)
        assert r["genus"] == 0 and r["oriented_outward"], f.name
        S = sp.parameterize(V, F)
        q = sp.parameterization_quality(V, F, S)
        assert q["flipped"] == 0, f.name
        if stage == "bim":
            fix, _ = sp.load_segmentation(cohort / "fix" / f.name.replace("_bim", "_fix"))
            assert abs(r["signed_volume"] - fix.sum()) <= 10, f.name


def test_surface_matches_spharmmat_vertices(cohort):
    """SPHARM-MAT's own surfaces of its fixed images (des/ vertices, on voxel corners) are
    exactly our voxel-face surfaces of fix/ in the frame of load_segmentation's affine: the
    same vertex positions, one each (its fixed objects have no edge-only contacts)."""
    for f in sorted((cohort / "fix").glob("*.mat")):
        mask, A = sp.load_segmentation(f)
        V, _ = sp.segmentation_to_mesh(mask, A)
        Vd, _ = sp.load_mesh(cohort / "des" / f.name.replace("_fix", "_CALD_LSF_des"))
        assert len(V) == len(Vd), f.name
        assert {tuple(v) for v in np.round(V, 9)} == {tuple(v) for v in Vd}, f.name


@pytest.mark.slow
def test_cohort_from_segmentation_to_coefficients_and_back_out(cohort, tmp_path):
    """The issue's path for one subject: SPHARM-MAT bim -> surface -> map -> degree-15
    coefficients -> SPHARM-MAT _des.mat, SPHARM-PDM .coef and _surf/_para.meta, each read back
    to the same arrays (the .coef and .meta at their 17 printed digits: exactly)."""
    mask, A = sp.load_segmentation(cohort / "bim" / "a01_l_hippo_bim.mat")
    V, F = sp.segmentation_to_mesh(mask, A)
    S = sp.parameterize(V, F)
    C = sp.expand(V, S, 15)
    sp.save_coefficients(tmp_path / "a01_des.mat", C, V=V, F=F, S=S)
    sp.save_coefficients(tmp_path / "a01.coef", C)
    sp.save_mesh(tmp_path / "a01_surf.meta", V, F)
    sp.save_mesh(tmp_path / "a01_para.meta", S, F)
    for p in ("a01_des.mat", "a01.coef"):
        C2, _ = sp.load_coefficients(tmp_path / p)
        # .coef keeps the real surface's part only: C is real-symmetric up to rounding
        np.testing.assert_allclose(C2, C, rtol=0, atol=1e-12 * np.abs(C).max())
    V2, F2 = sp.load_mesh(tmp_path / "a01_des.mat")
    np.testing.assert_array_equal(V2, V)
    np.testing.assert_array_equal(F2, F)
    V3, F3 = sp.load_mesh(tmp_path / "a01_surf.meta")
    np.testing.assert_array_equal(V3, V)
    np.testing.assert_array_equal(sp.load_sphere(tmp_path / "a01_para.meta", V3), S)
    np.testing.assert_array_equal(sp.load_sphere(tmp_path / "a01_des.mat", V2), S)
