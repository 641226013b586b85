"""Correspondence refinement (sp.refine_correspondence) on a planted case: the subject is the
template re-parameterized by a known smooth warp of the sphere plus a local bump, so the true
correspondence is known. After refinement the points match the template's at the same sample
index away from the bump (far better than before), the bump stays (its displacement is not
slid away), and the warped sampling is certified fold-free."""
import numpy as np
import pytest

import spharm_tools.core as sp
from spharm_tools.correspondence import cached_warp_basis, warp_basis


def blob(L=8, seed=0):
    rng = np.random.default_rng(seed)
    S, _ = sp.icosphere(4)
    th, ph = sp.sphere_angles(S)
    Y = sp.sph_harm(L, th, ph).real[:, 1:]
    deg = np.floor(np.sqrt(np.arange(1, Y.shape[1] + 1)))
    f = Y @ (rng.normal(size=Y.shape[1]) / (1 + deg) ** 2)
    return sp.expand(S * np.array([1.6, 1.0, 0.7]) * (1 + 0.2 * f / np.abs(f).max())[:, None], S, L)


def unit(X):
    return X / np.linalg.norm(X, axis=1, keepdims=True)


def psi(S):
    """A known smooth bijective warp: a twist about z, then a push towards e."""
    a = 0.5 * S[:, 2]
    c, s = np.cos(a), np.sin(a)
    T = np.stack([c * S[:, 0] - s * S[:, 1], s * S[:, 0] + c * S[:, 1], S[:, 2]], axis=1)
    e = unit(np.array([[1.0, 0.5, 0.3]]))[0]
    return unit(T + 0.3 * (e - (T @ e)[:, None] * T))


BUMP_AT = unit(np.array([[0.2, 1.0, 0.4]]))[0]


def planted(L=20, height=0.3, width=0.35):
    """Template coefficients, subject coefficients, and the bump profile g(s) in [0, 1]."""
    Ct = blob()
    S5, _ = sp.icosphere(5)
    Xt = sp.reconstruct(Ct, S5)
    mu = Xt.mean(axis=0)
    rms = np.sqrt(np.mean(np.sum((Xt - mu) ** 2, axis=1)))
    g = np.exp(-np.arccos(np.clip(S5 @ BUMP_AT, -1, 1)) ** 2 / width ** 2)
    V = Xt + height * rms * g[:, None] * unit(Xt - mu)
    C = sp.expand(V, psi(S5), L)                     # X_sub(psi(s)) = X_t(s) + bump(s)
    return Ct, C, lambda S: np.exp(-np.arccos(np.clip(S @ BUMP_AT, -1, 1)) ** 2 / width ** 2), height * rms


@pytest.fixture(scope="module")
def case():
    Ct, C, g, h = planted()
    res = sp.refine_correspondence(C, Ct, sampling=3)
    return Ct, C, g, h, res


def test_points_correspond_far_from_the_bump(case):
    Ct, C, g, h, res = case
    S, F = sp.icosphere(3)
    Y = sp.reconstruct(Ct, S)
    far = g(S) < 1e-3
    before = np.linalg.norm(sp.reconstruct(C, S) - Y, axis=1)[far]
    after = np.linalg.norm(res.points - Y, axis=1)[far]
    assert np.sqrt(np.mean(after ** 2)) < 0.2 * np.sqrt(np.mean(before ** 2))
    # the warped sample points approach the true correspondence psi(s)
    ang = np.arccos(np.clip(np.sum(res.sphere * psi(S), axis=1), -1, 1))[far]
    ang0 = np.arccos(np.clip(np.sum(S * psi(S), axis=1), -1, 1))[far]
    assert np.median(ang) < 0.25 * np.median(ang0)
    assert res.rms_after < res.rms_before


def test_bump_is_not_slid_away(case):
    Ct, C, g, h, res = case
    S, _ = sp.icosphere(3)
    Y = sp.reconstruct(Ct, S)
    top = g(S) > 0.8
    kept = np.linalg.norm(res.points - Y, axis=1)[top]
    assert np.mean(kept) > 0.7 * h * np.mean(g(S)[top])
    # against the true correspondence the bump is there at its full height
    truth = np.linalg.norm(sp.reconstruct(C, psi(S)) - Y, axis=1)[top]
    assert np.mean(kept) > 0.7 * np.mean(truth)


def test_a_bump_along_the_normal_slides_its_neighbours_less(case):
    """The true correspondence is psi: with the template-normal component of the residual
    weighed down (the default), the bump's top and flank stay nearer it than with positions
    matched in full, and the far points stay on it."""
    Ct, C, g, h, res = case
    S, _ = sp.icosphere(3)
    full = sp.refine_correspondence(C, Ct, sampling=3, normal_weight=1.0)

    def error(r, mask):
        return np.sqrt(np.mean(np.arccos(np.clip(np.sum(r.sphere * psi(S), axis=1), -1, 1))[mask] ** 2))
    near = g(S) > 0.05
    assert error(res, near) < 0.7 * error(full, near)
    far = g(S) < 1e-3
    ang0 = np.arccos(np.clip(np.sum(S * psi(S), axis=1), -1, 1))[far]
    assert error(res, far) < 0.02 * np.sqrt(np.mean(ang0 ** 2))


def test_warp_is_certified_fold_free(case):
    *_, res = case
    S, F = sp.icosphere(3)
    q = sp.parameterization_quality(S, F, res.sphere)
    assert q["bijective"] and q["flipped"] == 0
    assert res.quality["bijective"]
    assert np.allclose(np.linalg.norm(res.sphere, axis=1), 1)


def test_identity_when_already_corresponding():
    Ct = blob(seed=4)
    res = sp.refine_correspondence(Ct, Ct, sampling=2)
    S, _ = sp.icosphere(2)
    assert np.abs(res.sphere - S).max() < 1e-8
    assert res.rms_after < 1e-8


def test_warp_basis_fields_are_tangent_and_unit_norm():
    S, F = sp.icosphere(4)
    B, deg = warp_basis(3, S)
    assert np.abs(np.einsum("pj,pjk->pk", S, B)).max() < 1e-8
    w = sp.vertex_sphere_areas(S, F)
    norms = np.einsum("p,pk->k", w, np.sum(B ** 2, axis=1))
    assert np.allclose(norms, 1, rtol=2e-2)
    # the degree-1 curls are the infinitesimal rotations: omega x s
    curl1 = B[:, :, len(deg) // 2: len(deg) // 2 + 3]
    A = np.stack([np.cross(np.eye(3)[j], S) for j in range(3)], axis=2).reshape(-1, 3)  # A omega = omega x s
    for k in range(3):
        omega, *_ = np.linalg.lstsq(A, curl1[:, :, k].reshape(-1), rcond=None)
        assert np.linalg.norm(omega) > 0.1
        assert np.abs(np.cross(omega, S) - curl1[:, :, k]).max() < 1e-6


def test_cached_warp_basis_is_the_basis_read_only_per_sampling():
    S3, _ = sp.icosphere(3)
    S2, _ = sp.icosphere(2)
    B3, d3 = cached_warp_basis(2, S3)
    # The same basis to its finite-difference precision: h = 1e-5 turns a last-bit
    # difference of the two evaluations into ~1e-11. Bitwise equality failed in the full
    # suite, after the icosphere property test (1.1e-11); the cause of the last-bit
    # difference is not pinned down (not thread count, not the angles' alignment).
    B, d = warp_basis(2, S3)
    np.testing.assert_allclose(B3, B, rtol=0, atol=1e-9)
    assert np.array_equal(d3, d)
    assert cached_warp_basis(2, S3)[0] is B3                 # reused for the same (L, S)
    assert cached_warp_basis(2, S2)[0].shape[0] == len(S2)   # another sampling, another basis
    assert cached_warp_basis(3, S3)[0].shape[2] == 2 * 15    # another degree, another basis
    with pytest.raises(ValueError):
        B3[0, 0, 0] = 1.0                                    # callers cannot corrupt the cache


def test_refuses_bad_arguments():
    Ct = blob(seed=5)
    with pytest.raises(sp.SpharmError, match="coeffs_degree"):
        sp.refine_correspondence(Ct, Ct, sampling=1, coeffs_degree=10)
    S, F = sp.icosphere(1)
    folded = S.copy()
    folded[0] = -folded[0]
    with pytest.raises(sp.SpharmError, match="flipped"):
        sp.refine_correspondence(Ct, Ct, sampling=(folded, F))
    with pytest.raises(sp.SpharmError, match="smoothness"):
        sp.refine_correspondence(Ct, Ct, sampling=1, smoothness=-1)
    with pytest.raises(sp.SpharmError, match="robust must be one of 'tukey', 'huber'"):
        sp.refine_correspondence(Ct, Ct, sampling=1, robust="cauchy")
    for bad in (-0.1, 1.5, float("nan")):
        with pytest.raises(sp.SpharmError, match=r"normal_weight must be a number in \[0, 1\]"):
            sp.refine_correspondence(Ct, Ct, sampling=1, normal_weight=bad)


def test_robust_losses_weigh_as_defined():
    """Tukey's biweight and Huber's weights at their tuning constants, on residual norms
    0, 1, 3 and 10 robust standard deviations (the IRLS weights, by their formulas)."""
    from spharm_tools.correspondence import _robust_weights
    r = np.array([0.0, 1.0, 3.0, 10.0])[:, None] * np.array([[0.6, 0.8, 0.0]])
    np.testing.assert_allclose(_robust_weights(r, "huber", 1.0), [1, 1, 1.345 / 3, 0.1345])
    u = np.array([0, 1, 3]) / 4.685
    np.testing.assert_allclose(_robust_weights(r, "tukey", 1.0), list((1 - u * u) ** 2) + [1e-6])


def test_landmarks_are_held_and_the_shape_match_kept():
    """Landmarks held at their true correspondents psi(p): they stay within the penalty's
    tolerance, and the rest of the correspondence is still the shape match (as good far from
    the bump as without landmarks)."""
    Ct, C, g, h = planted()
    S, _ = sp.icosphere(3)
    p = unit(np.array([[1.0, 0, 0], [0, 0, 1.0], [-1, 0.2, 0], [0, -1, 0.3], [0.5, 0.5, -0.7]]))
    res = sp.refine_correspondence(C, Ct, sampling=3, landmarks=(p, psi(p)))
    assert res.landmark_residual < 2e-3
    got = np.arccos(np.clip(np.sum(unit(p + warp_basis(10, p)[0] @ res.warp) * psi(p), axis=1), -1, 1))
    assert got.max() == pytest.approx(res.landmark_residual, rel=1e-6)
    far = g(S) < 1e-3
    ang = np.arccos(np.clip(np.sum(res.sphere * psi(S), axis=1), -1, 1))[far]
    ang0 = np.arccos(np.clip(np.sum(S * psi(S), axis=1), -1, 1))[far]
    assert np.median(ang) < 0.25 * np.median(ang0)
    with pytest.raises(sp.SpharmError, match="landmarks p and q differ"):
        sp.refine_correspondence(C, Ct, sampling=1, landmarks=(p, p[:3]))
