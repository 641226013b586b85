"""lsf where the Gram matrix is too ill-conditioned for the exact answer (issue 15): the
Tikhonov fit with the Laplace-Beltrami penalty that info["regularization"] names, checked
against numpy's dense least squares with the same penalty; samplings with a density gap and
a shared mesh with thin parts."""
import numpy as np
import pytest

import spharm_tools.core as sp

from test_basis import random_sphere
from test_parameterization import mapped  # noqa: F401  (fixture)

pytestmark = pytest.mark.slow  # see the development loop in README


def penalised_lstsq(V, S, L, weight):
    """Oracle: argmin ||Y c - V||^2 + mu sum l(l+1)/(L(L+1)) |c_lm|^2 by numpy's lstsq of the
    stacked system, mu = weight * N / (4 pi) (the Gram matrix's mean diagonal: by the addition
    theorem every point adds (L+1)^2 / (4 pi) to its trace)."""
    Y = sp.sph_harm(L, *sp.sphere_angles(S))
    deg = np.repeat(np.arange(L + 1), 2 * np.arange(L + 1) + 1)
    pen = np.sqrt(weight * len(S) / (4 * np.pi) * deg * (deg + 1) / (L * (L + 1)))
    A = np.vstack([Y, np.diag(pen).astype(complex)])
    rhs = np.vstack([V, np.zeros((len(pen), 3))]).astype(complex)
    return np.linalg.lstsq(A, rhs, rcond=None)[0], Y


def heldout_error(C, V, F, S):
    """E_a at the face centroids (points the fit never saw), against the mesh's centroids."""
    Sc = S[F].mean(axis=1)
    Sc /= np.linalg.norm(Sc, axis=1, keepdims=True)
    return sp.reconstruction_error(V[F].mean(axis=1), sp.reconstruct(C, Sc))[1]


def gap_sampling():
    """4000 random points with nothing in the cap z > 0.6 (a fifth of the sphere) and a
    thinned band below it: enough points for degree 20, but an ill-posed fit there."""
    S = random_sphere(12000, 31)
    band = (S[:, 2] > 0.2) & (S[:, 2] <= 0.6)
    keep = (S[:, 2] <= 0.2) | (band & (np.arange(len(S)) % 8 == 0))
    return S[keep][:4000]


def test_density_gap_gets_numpys_penalised_least_squares():
    L = 20
    S = gap_sampling()
    V = S * np.array([2.0, 1.0, 0.7]) + 0.05 * np.sin(4 * S[:, :1]) * S[:, 1:2]
    got, info = sp.expand(V, S, L, "lsf", return_info=True)
    assert info["method"] == "lsf" and info["regularization"] > 0, info
    ref, Y = penalised_lstsq(V, S, L, info["regularization"])
    # To the solve's accuracy (CG to 1e-11 on a matrix of condition ~1e7); a weight 10 times
    # larger or smaller gives coefficients 1e-3 to 1e-2 apart.
    assert np.abs(got - ref).max() < 1e-4 * np.abs(ref).max(), info
    # It really needed the penalty: the exact least squares is numerically singular here.
    s = np.linalg.svd(Y, compute_uv=False)
    assert s[-1] / s[0] < 1e-7
    # auto ends in the same fit (to the solve's rounding: the two runs' OpenMP sums may
    # add in another order, and the condition ~1e7 magnifies that; 1.2e-9 seen under load).
    assert np.abs(sp.expand(V, S, L) - got).max() < 1e-8 * np.abs(got).max()


def test_a_well_spread_sampling_gets_the_exact_answer():
    L = 20
    S = random_sphere(3000, 33)
    V = S * (1 + 0.2 * np.cos(3 * S[:, 2:]) * S[:, :1])
    got, info = sp.expand(V, S, L, "lsf", return_info=True)
    assert info["regularization"] == 0, info
    Y = sp.sph_harm(L, *sp.sphere_angles(S))
    assert np.abs(got - np.linalg.lstsq(Y, V.astype(complex), rcond=None)[0]).max() < 1e-9


def test_thin_parts_map_gets_numpys_penalised_fit_and_a_better_surface_between_the_points(mapped):  # noqa: F811
    # spot_2930 at degree 53: 2930 points for 2916 coefficients on our certified map.
    V, F, S = mapped("spot_2930")
    L = 53
    got, info = sp.expand(V, S, L, "lsf", return_info=True)
    assert info["regularization"] > 0, info
    ref, Y = penalised_lstsq(V, S, L, info["regularization"])
    assert np.abs(got - ref).max() < 1e-4 * np.abs(ref).max(), info
    # Between the points (face centroids) the regularised surface is closer to the mesh than
    # numpy's unregularised least squares.
    exact = np.linalg.lstsq(Y, V.astype(complex), rcond=None)[0]
    assert heldout_error(got, V, F, S) < heldout_error(exact, V, F, S)
