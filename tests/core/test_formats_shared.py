"""The interchange formats on the real shared files: SPHARM-MAT's degree-15 cohort, SPHARM-PDM's
coefficients and SPHARM surface, its MetaIO surfaces and maps, FreeSurfer's fsaverage5 sphere,
GIPL and Analyze segmentations. Oracles: scipy's spherical harmonics, the files' own other
stages, SPHARM-PDM's icosahedron as its source defines it."""
import numpy as np
import pytest
import scipy.io
import scipy.special

import spharm_tools.core as sp

COHORT = "cohorts/spharmmat_hippo"
PDM = "pdm/a01_l_hippo_fix_surfSPHARM_ellalign"


@pytest.fixture(scope="module")
def cohort(shared_data):
    return shared_data / COHORT


def _scipy_basis(S, L):
    theta = np.arccos(np.clip(S[:, 2], -1, 1))
    phi = np.mod(np.arctan2(S[:, 1], S[:, 0]), 2 * np.pi)
    return np.stack([scipy.special.sph_harm_y(l, m, theta, phi)
                     for l in range(L + 1) for m in range(-l, l + 1)], axis=1)


@pytest.mark.slow
def test_spharmmat_fvec_is_the_least_squares_fit_at_its_own_map(cohort):
    """On all 10 des/ subjects: fvec read as C satisfies the least-squares normal equations of
    its own surface at its own sph_verts in scipy's basis (B^H (V - B C) = 0 to 1e-12 of
    B^H V), our reconstruction equals scipy's B C, and sp.expand finds the same C."""
    files = sorted((cohort / "des").glob("*_des.mat"))
    assert len(files) == 10
    for f in files:
        C, info = sp.load_coefficients(f)
        assert info["degree"] == 15 and not info["half_spectrum"]
        V, F = sp.load_mesh(f)
        S = sp.load_sphere(f, V)
        B = _scipy_basis(S, 15)
        R = B @ C
        assert np.abs(R.imag).max() < 1e-10 * np.abs(V).max(), f.name
        normal = B.conj().T @ (V - R)
        assert np.abs(normal).max() < 1e-12 * np.abs(B.conj().T @ V).max(), f.name
        np.testing.assert_allclose(sp.reconstruct(C, S), R.real, rtol=0, atol=1e-10)
        Ce = sp.expand(V, S, 15)
        assert np.abs(Ce - C).max() < 1e-10 * np.abs(C).max(), f.name


def _pdm_icosahedron_edges(subdiv):
    """SPHARM-PDM's subdivided icosahedron (SphericalHarmonicMeshSource), vertices 0..11 and
    the edge points that follow them: the 12 vertices (+-X, 0, +-Z), (0, +-Z, +-X),
    (+-Z, +-X, 0) in its order, then for each of the 30 edges (pairs i < j in lexicographic
    order) the subdiv - 1 points dividing it evenly, normalised."""
    X, Z = 0.525731112119133606, 0.850650808352039932
    base = np.array([[-X, 0, Z], [X, 0, Z], [-X, 0, -Z], [X, 0, -Z], [0, Z, X], [0, Z, -X],
                     [0, -Z, X], [0, -Z, -X], [Z, X, 0], [-Z, X, 0], [Z, -X, 0], [-Z, -X, 0]])
    d = np.linalg.norm(base[:, None] - base[None], axis=2)
    edges = [(i, j) for i in range(12) for j in range(i + 1, 12) if abs(d[i, j] - 2 * X) < 1e-9]
    assert len(edges) == 30
    pts = [base]
    for i, j in edges:
        t = np.arange(1, subdiv)[:, None] / subdiv
        p = base[i] + t * (base[j] - base[i])
        pts.append(p / np.linalg.norm(p, axis=1, keepdims=True))
    return np.concatenate(pts)


def test_coef_reconstructs_spharmpdm_own_surface(cohort):
    """SPHARM-PDM's SPHARM surface (4002 vertices, icosahedron subdivided 20 times) is the
    .coef reconstruction at the antipodes of its icosahedron points (its angles are
    atan2(y, x) + pi and atan(z / rho) + pi / 2): our C from the .coef, reconstructed at -u,
    matches its vertices to the files' 6 decimals; at +u it does not."""
    C, info = sp.load_coefficients(cohort / (PDM + ".coef"))
    assert info["degree"] == 12
    V, F = sp.load_mesh(cohort / (PDM + ".meta"))
    assert len(V) == 4002
    U = _pdm_icosahedron_edges(20)
    err = np.abs(sp.reconstruct(C, -U) - V[:len(U)]).max()
    assert err < 1e-4 * np.abs(V).max()
    assert np.abs(sp.reconstruct(C, U) - V[:len(U)]).max() > 1.0


def test_coef_power_matches_our_fit_on_its_para_map(cohort):
    """The .coef was fitted on meta/a01's _surf with its _para (then rotated to the first-order
    ellipsoid: a rotation in parameter and object space, which keeps each degree's power
    sum_m,xyz |c_lm|^2). Our own least squares on the same files gives the same power per
    degree l >= 1 (SPHARM-PDM solves in single precision)."""
    C, _ = sp.load_coefficients(cohort / (PDM + ".coef"))
    V, F = sp.load_mesh(cohort / "meta/a01_l_hippo_fix_surf.meta")
    S = sp.load_sphere(cohort / "meta/a01_l_hippo_fix_para.meta", V)
    Cf = sp.expand(V, S, 12)
    power = [np.array([(np.abs(X[l * l:(l + 1) ** 2]) ** 2).sum() for l in range(1, 13)])
             for X in (C, Cf)]
    np.testing.assert_allclose(power[0], power[1], rtol=1e-3)


def test_half_spectrum_reg_file_equals_the_coef(cohort):
    """SPHARM-MAT's import of the same SPHARM-PDM result (_PDM_reg.mat, half spectrum) reads
    as the same coefficients as the .coef, to the 6 decimals both print."""
    C, _ = sp.load_coefficients(cohort / (PDM + ".coef"))
    Ch, info = sp.load_coefficients(cohort / (PDM + "_PDM_reg.mat"))
    assert info["half_spectrum"]
    np.testing.assert_allclose(Ch, C, rtol=0, atol=1e-6)


@pytest.mark.slow
def test_para_meta_is_the_map_of_its_surf(cohort):
    """Each _para.meta loads as unit vectors for its _surf.meta (same count, same triangles)
    and covers the sphere once (signed areas sum to 4 pi). SPHARM-PDM's maps are not all
    fold-free by our measure: a few triangles flip (reported, at most 1%)."""
    surfs = sorted((cohort / "meta").glob("*_surf.meta"))
    assert len(surfs) == 10
    for f in surfs:
        V, F = sp.load_mesh(f)
        sp.check_mesh(V, F)
        para = f.with_name(f.name.replace("_surf", "_para"))
        S = sp.load_sphere(para, V)
        _, Fp = sp.load_mesh(para)
        np.testing.assert_array_equal(Fp, F)
        np.testing.assert_allclose(np.linalg.norm(S, axis=1), 1, atol=1e-14)
        q = sp.parameterization_quality(V, F, S)
        assert q["area_sum"] == pytest.approx(4 * np.pi, rel=1e-9), f.name
        assert q["flipped"] <= 0.01 * len(F), f.name


def test_freesurfer_sphere_is_the_map_of_its_surface(shared_data, tmp_path):
    """fsaverage5's lh.white and lh.sphere (shared as PLY, written here as FreeSurfer geometry
    with nibabel): the sphere loaded as the map of the white surface is bijective."""
    Vw, Fw = sp.load_mesh(shared_data / "meshes/fsaverage5_white_lh.ply")
    Vs, Fs = sp.load_mesh(shared_data / "spheres/fsaverage5_sphere_lh.ply")
    import nibabel as nib
    nib.freesurfer.write_geometry(str(tmp_path / "lh.white"), Vw, Fw)
    nib.freesurfer.write_geometry(str(tmp_path / "lh.sphere"), Vs, Fs)
    V, F = sp.load_mesh(tmp_path / "lh.white")
    S = sp.load_sphere(tmp_path / "lh.sphere", V)
    np.testing.assert_allclose(S * 100, Vs, atol=0.01)  # radius 100, same vertex order
    q = sp.parameterization_quality(V, F, S)
    assert q["flipped"] == 0 and q["bijective"]


def test_gipl_and_analyze_segmentations(cohort):
    """The GIPL files are SPHARM-MAT's bim images padded by one voxel (its origin - 1 in the
    header); the Analyze image becomes a closed genus-0 surface facing outward although
    nibabel's Analyze affine mirrors x."""
    for g in sorted((cohort / "gipl").glob("*.gipl")):
        mask, A = sp.load_segmentation(g)
        raw = scipy.io.loadmat(cohort / "bim" / g.name.replace(".gipl", "_bim.mat"))
        np.testing.assert_array_equal(mask, np.pad(raw["bim"] > 0, 1))
        np.testing.assert_array_equal(A[:3, 3], raw["origin"].ravel() - 1.0)
    mask, A = sp.load_segmentation(next((cohort / "analyze").glob("*.hdr")))
    assert mask.ndim == 3 and np.linalg.det(A[:3, :3]) < 0
    V, F = sp.segmentation_to_mesh(mask, A)
    r = sp.check_mesh(V, F)
    assert r["genus"] == 0 and r["oriented_outward"]
    assert r["signed_volume"] == pytest.approx(mask.sum() * abs(np.linalg.det(A[:3, :3])), rel=0.02)
