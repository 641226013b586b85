"""Expansion: every method against exact band-limited data and against a dense least-squares
solve in numpy; the paper's IRF on real meshes with their reference spheres."""
import os
from pathlib import Path

import numpy as np
import pytest

import spharm_tools.core as sp
from spharm_tools.errors import Cancelled
from spharm_tools.expansion import fast_pass_available

from test_basis import random_sphere


def band_limited(L, S, seed):
    """Random real surface of degree L (Hermitian complex coefficients) and its samples."""
    rng = np.random.default_rng(seed)
    C = np.zeros(((L + 1) ** 2, 3), complex)
    for l in range(L + 1):
        C[l * l + l] = rng.normal(size=3)
        for m in range(1, l + 1):
            c = rng.normal(size=3) + 1j * rng.normal(size=3)
            C[l * l + l + m] = c
            C[l * l + l - m] = (-1) ** m * np.conj(c)
    Y = sp.sph_harm(L, *sp.sphere_angles(S))
    return C, (Y @ C).real


@pytest.mark.slow
@pytest.mark.parametrize("method", ["lsf", "irf", "cg", "auto"])
def test_recovers_band_limited_coefficients_from_scattered_points(method):
    L = 18
    S = random_sphere(1500, 3)
    C, V = band_limited(L, S, 4)
    got = sp.expand(V, S, L, method)
    assert got.shape == C.shape and got.dtype == np.complex128
    assert np.abs(got - C).max() < 1e-8


@pytest.mark.slow
def test_cg_recovers_at_high_degree():
    L = 40
    S = random_sphere(6000, 5)
    C, V = band_limited(L, S, 6)
    got, info = sp.expand(V, S, L, "cg", return_info=True)
    assert info["method"] == "cg" and info["relative_residual"] <= 1e-11
    assert np.abs(got - C).max() < 1e-8


def test_matches_dense_least_squares_on_noisy_data():
    # Not band-limited: the answer is the least-squares one, checked against numpy's lstsq.
    L = 12
    S = random_sphere(800, 7)
    rng = np.random.default_rng(8)
    V = S * (1 + 0.3 * np.sin(5 * S[:, :1]) * S[:, 1:2]) + 0.01 * rng.normal(size=S.shape)
    Y = sp.sph_harm(L, *sp.sphere_angles(S))
    ref = np.linalg.lstsq(Y, V.astype(complex), rcond=None)[0]
    for method in ("lsf", "cg", "auto"):
        assert np.abs(sp.expand(V, S, L, method) - ref).max() < 1e-9, method
    # IRF sweeps converge to the same answer.
    irf = sp.expand(V, S, L, "irf", irf_initial_degree=4, irf_band=3, irf_tol=1e-12, irf_passes=400)
    assert np.abs(irf - ref).max() < 1e-6


def cap_sampling():
    """70% of 2000 points in a cap of 5% of the sphere, and a noisy surface on them."""
    rng = np.random.default_rng(21)
    cap = random_sphere(20000, 22)
    cap = cap[cap[:, 2] > 0.9][:1400]
    S = np.vstack([random_sphere(600, 23), cap])
    return S, S * (1 + 0.2 * np.cos(4 * S[:, 2:]) * S[:, :1]) + 0.01 * rng.normal(size=S.shape)


def test_lsf_is_exact_on_very_uneven_samplings():
    # 70% of the points in a cap of 5% of the sphere (density ratio ~45, as on adaptive
    # meshes): lsf's Gram matrix comes from moments, auto hands over to it; both must still
    # be numpy's dense least squares.
    L = 14
    S, V = cap_sampling()
    Y = sp.sph_harm(L, *sp.sphere_angles(S))
    ref = np.linalg.lstsq(Y, V.astype(complex), rcond=None)[0]
    for method in ("lsf", "auto", "cg"):
        got, info = sp.expand(V, S, L, method, return_info=True)
        assert np.abs(got - ref).max() < 1e-9, (method, info)


@pytest.mark.slow
def test_auto_hands_over_from_cg_to_lsf_on_uneven_samplings():
    # Degree 60 on 6500 points: the direct solve costs a dozen CG passes, so auto starts CG;
    # 1500 of the points crowd a 5% cap, where CG converges too slowly (20 passes leave it
    # far from the answer), and auto must hand over to lsf's answer (itself checked against
    # numpy above).
    L = 60
    cap = random_sphere(60000, 24)
    S = np.vstack([random_sphere(5000, 25), cap[cap[:, 2] > 0.9][:1500]])
    V = S * (1 + 0.2 * np.cos(3 * S[:, 2:]) * S[:, 1:2])
    _, cg = sp.expand(V, S, L, "cg", max_iter=20, return_info=True)
    assert cg["relative_residual"] > 1e-8, cg
    got, info = sp.expand(V, S, L, "auto", return_info=True)
    assert info["method"] == "lsf", info
    assert np.abs(got - sp.expand(V, S, L, "lsf")).max() < 1e-9


def test_single_irf_sweep_is_the_papers_residual_fit():
    # One sweep = fit degrees 0..L0, then each band to the residual of all before.
    L, L0, band = 9, 3, 3
    S = random_sphere(600, 9)
    V = np.cos(3 * S) + S ** 3
    Y = sp.sph_harm(L, *sp.sphere_angles(S))
    r = V.astype(complex)
    C = np.zeros(((L + 1) ** 2, 3), complex)
    for lo, hi in [(0, L0), (4, 6), (7, 9)]:
        cols = slice(lo * lo, (hi + 1) ** 2)
        d = np.linalg.lstsq(Y[:, cols], r, rcond=None)[0]
        C[cols] += d
        r = r - Y[:, cols] @ d
    got = sp.expand(V, S, L, "irf", irf_initial_degree=L0, irf_band=band, irf_passes=1)
    assert np.abs(got - C).max() < 1e-9


def test_real_surface_gives_hermitian_coefficients():
    S = random_sphere(500, 10)
    C = sp.expand(S * [1, 2, 3], S, 6)
    for l in range(7):
        for m in range(1, l + 1):
            assert np.allclose(C[l * l + l - m], (-1) ** m * np.conj(C[l * l + l + m]), atol=1e-12)


def test_ellipsoid_is_degree_one():
    # x, y, z on the unit sphere are degree-1 harmonics: an ellipsoid has no higher content.
    S = random_sphere(400, 11)
    C = sp.expand(S * [1.0, 2.0, 3.0], S, 8)
    assert np.abs(C[4:]).max() < 1e-12
    assert np.abs(C[1:4]).max() > 0.5


def test_errors_a_user_can_cause():
    S = random_sphere(50, 12)
    with pytest.raises(sp.SpharmError, match="use degree <="):
        sp.expand(S, S, 10)  # 121 coefficients, 50 points
    with pytest.raises(sp.SpharmError, match="unit vectors"):
        sp.expand(S, S * 2, 3)
    with pytest.raises(sp.SpharmError, match="correspond"):
        sp.expand(S[:-1], S, 3)
    with pytest.raises(sp.SpharmError, match="unknown expansion method"):
        sp.expand(S, S, 3, "fft")
    bad = S.copy()
    bad[3, 1] = np.nan
    with pytest.raises(sp.SpharmError, match="NaN"):
        sp.expand(bad, S, 3)
    with pytest.raises(sp.SpharmError, match="lsf"):
        sp.expand(S, S, 3, "lsf", max_gram_gb=1e-9)
    before = S.copy()
    with pytest.raises(sp.SpharmError):
        sp.expand(S, S * 2, 3)
    assert np.array_equal(S, before)  # inputs untouched


@pytest.mark.parametrize("method", ["auto", "lsf", "irf", "cg"])
def test_coincident_points_are_refused_not_garbage(method):
    # cg used to report "converged" here with coefficients that fit only 10 points.
    S = np.repeat(random_sphere(10, 13), 20, axis=0)  # 200 points, only 10 distinct
    with pytest.raises(sp.SpharmError, match=r"only 10 distinct.*use degree <= 2"):
        sp.expand(S, S, 5, method)


@pytest.mark.parametrize("option,value,name", [
    ("tol", float("nan"), "tol"), ("tol", 0.0, "tol"), ("max_iter", 0, "max_iter"),
    ("max_iter", -4, "max_iter"), ("irf_initial_degree", -5, "irf_initial_degree"),
    ("irf_band", 0, "irf_band"), ("irf_passes", 0, "irf_passes"), ("irf_tol", float("inf"), "irf_tol"),
    ("max_gram_gb", float("nan"), "max_gram_gb"),
])
def test_options_out_of_range_are_refused_by_name(option, value, name):
    # cg with tol=nan or max_iter <= 0 used to return all-zero coefficients silently.
    S = random_sphere(300, 16)
    for method in ("cg", "auto"):
        with pytest.raises(sp.SpharmError, match=name):
            sp.expand(S, S, 4, method, **{option: value})


def test_progress_reports_and_cancels():
    S = random_sphere(3000, 14)
    seen = []
    sp.expand(S, S, 30, "cg", progress=lambda f: seen.append(f))
    assert seen and all(0 <= f <= 1 for f in seen)
    with pytest.raises(Cancelled):
        sp.expand(S, S, 30, "cg", progress=lambda f: False)
    with pytest.raises(Cancelled):
        sp.expand(S, S, 30, "lsf", progress=lambda f: False)


@pytest.mark.slow
def test_degree_200_on_50k_points_fits_in_memory():
    # The reach target: L = 200 on 50K points. Only a few CG passes here (the
    # benchmark runs it to convergence); the point is that it runs in bounded memory.
    S = random_sphere(50000, 15)
    C, info = sp.expand(S, S, 200, "cg", max_iter=2, return_info=True)
    assert C.shape == (201 ** 2, 3) and np.isfinite(C).all()
    assert info["iterations"] <= 2
    # Degree 1 of the identity map is exact after the first preconditioned step.
    assert np.abs(C[1:4]).max() > 0.5


def load_pair(shared_data, surface, sphere):
    V, F = sp.load_mesh(shared_data / "meshes" / f"{surface}.ply")
    S, F2 = sp.load_mesh(shared_data / "spheres" / f"{sphere}.ply")
    assert np.array_equal(F, F2)
    return V, F, S / np.linalg.norm(S, axis=1, keepdims=True)


@pytest.mark.parametrize("surface,sphere", [
    ("fsaverage5_white_lh", "fsaverage5_sphere_lh"),
    ("spot_2930", "spot_2930_sphere_praunhoppe"),
    ("bunny_closed_37k", "bunny_closed_37k_sphere_praunhoppe"),
])
@pytest.mark.slow
def test_irf_reaches_lsf_error_on_reference_spheres(shared_data, surface, sphere):
    V, F, S = load_pair(shared_data, surface, sphere)
    L = 40 if len(V) > 5000 else 20
    ea = {}
    for method in ("lsf", "irf", "auto"):
        C = sp.expand(V, S, L, method)
        ea[method] = sp.reconstruction_error(V, sp.reconstruct(C, S))[1]
    assert ea["irf"] <= ea["lsf"] * 1.01
    # auto may take the fast pass, whose squared residual is within 1e-6 of the optimum's.
    assert ea["auto"] == pytest.approx(ea["lsf"], rel=1e-6)


def test_bunny_matches_the_independent_measurement(shared_data):
    # NOTES.md section 5: E_a = 1.49e-3 at L = 40 by an independent numpy least squares.
    V, F, S = load_pair(shared_data, "bunny_closed_37k", "bunny_closed_37k_sphere_praunhoppe")
    C = sp.expand(V, S, 40)
    assert sp.reconstruction_error(V, sp.reconstruct(C, S))[1] == pytest.approx(1.49e-3, rel=0.01)


@pytest.mark.slow
def test_long_calls_release_the_gil():
    # Another Python thread keeps running while the native expansion works.
    import threading

    S = random_sphere(20000, 16)
    ticks = []
    done = threading.Event()

    def count():
        while not done.is_set():
            ticks.append(1)
            done.wait(0.001)

    t = threading.Thread(target=count)
    t.start()
    try:
        before = len(ticks)
        sp.expand(S, S, 40, "cg")
        during = len(ticks) - before
    finally:
        done.set()
        t.join()
    assert during > 10


# The fast pass (method "fast": CG through NUFFT-based transforms) must reach the exact
# least-squares answer: its squared residual within 1e-6 (relative) of lsf's, its coefficients
# those of lsf. Builds without ducc0's sources have no fast pass (CMakeLists.txt).
needs_fast = pytest.mark.skipif(not fast_pass_available(),
                                reason="this build has no fast pass (built without ducc0's sources)")


def test_project_build_has_the_fast_pass():
    """scripts/install_deps.sh fetches ducc0's sources into this cache, so a module built by the
    project's own scripts has the fast pass: the tests above must not skip for a lost step."""
    cache = Path(os.environ.get("SPHARM_DEPS_CACHE", Path.home() / ".cache" / "spharm-tools"))
    if not list(cache.glob("ducc0-*.tar.gz")):
        pytest.fail(f"ducc0's sources are not in {cache}: run scripts/install_deps.sh")
    assert fast_pass_available(), "ducc0's sources are fetched but the module was built without them"


def fast_against_lsf(V, S, L):
    """(squared-residual excess of fast over lsf, max |C_fast - C_lsf| / max |C_lsf|, info)."""
    fast, info = sp.expand(V, S, L, "fast", return_info=True)
    exact = sp.expand(V, S, L, "lsf")
    r2 = [((V - sp.reconstruct(C, S)) ** 2).sum() for C in (fast, exact)]
    return r2[0] / r2[1] - 1, np.abs(fast - exact).max() / np.abs(exact).max(), info


@needs_fast
def test_fast_pass_is_our_basis():
    # A band-limited surface is fitted exactly, so its coefficients come back: this checks the
    # conversion to and from the transforms' own layout (every m, both signs) and its adjoint.
    L = 30
    S = random_sphere(4000, 31)
    C, V = band_limited(L, S, 32)
    got, info = sp.expand(V, S, L, "fast", return_info=True)
    assert info["method"] == "fast"
    assert np.abs(got - C).max() < 1e-6 * np.abs(C).max(), info


@needs_fast
def test_fast_reaches_lsf_on_noisy_random_points():
    L = 40
    S = random_sphere(12000, 33)
    rng = np.random.default_rng(34)
    V = S * (1 + 0.3 * np.sin(5 * S[:, :1]) * S[:, 1:2]) + 0.02 * rng.normal(size=S.shape)
    excess, dc, info = fast_against_lsf(V, S, L)
    assert abs(excess) <= 1e-6 and dc < 1e-3, (excess, dc, info)


@needs_fast
def test_fast_reaches_lsf_on_uneven_samplings():
    # 70% of the points in a cap of 5% of the sphere (density ratio ~45): the point-density
    # preconditioner must carry the fast CG to the optimum.
    L = 14
    S, V = cap_sampling()
    excess, dc, info = fast_against_lsf(V, S, L)
    assert abs(excess) <= 1e-6 and dc < 1e-3, (excess, dc, info)


@needs_fast
def test_fast_reaches_lsf_on_a_real_map(shared_data):
    # fsaverage5 on its Praun-Hoppe map: the point density varies several-fold over the sphere.
    V, F, S = load_pair(shared_data, "fsaverage5_white_lh", "fsaverage5_white_lh_sphere_praunhoppe")
    excess, dc, info = fast_against_lsf(V, S, 30)
    assert abs(excess) <= 1e-6 and dc < 1e-3, (excess, dc, info)


@needs_fast
def test_auto_takes_the_fast_pass_where_it_pays_and_says_so():
    # Degree 60 on 15,000 points: the direct solve costs dozens of fast iterations.
    L = 60
    S = random_sphere(15000, 35)
    rng = np.random.default_rng(36)
    V = S * (1 + 0.3 * np.cos(4 * S[:, 1:2]) * S[:, :1]) + 0.02 * rng.normal(size=S.shape)
    got, info = sp.expand(V, S, L, "auto", return_info=True)
    assert info["method"] == "fast", info
    exact = sp.expand(V, S, L, "lsf")
    r2 = [((V - sp.reconstruct(C, S)) ** 2).sum() for C in (got, exact)]
    assert abs(r2[0] / r2[1] - 1) <= 1e-6


@needs_fast
def test_auto_hands_an_uneven_map_over_to_the_exact_solve(shared_data):
    # fsaverage5 on its Praun-Hoppe map at degree 70: the direct solve costs dozens of fast
    # iterations, so auto tries the fast pass first, which stalls on this sampling (its
    # density falls below half the mean); auto must hand over and return the optimum.
    V, F, S = load_pair(shared_data, "fsaverage5_white_lh", "fsaverage5_white_lh_sphere_praunhoppe")
    got, info = sp.expand(V, S, 70, "auto", return_info=True)
    assert info["method"] == "lsf", info
    exact = sp.expand(V, S, 70, "lsf")
    assert np.abs(got - exact).max() <= 1e-9 * np.abs(exact).max()

