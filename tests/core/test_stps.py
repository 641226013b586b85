"""Spherical thin-plate pseudo-spline (paper section 4.1; NOTES 6): the kernel against its
series and its defining integral, exact interpolation, the side condition's constant-shift
invariance (by an independent numpy solve), rotation equivariance of the default scheme."""
import numpy as np
import pytest
from scipy import integrate
from scipy.spatial.transform import Rotation

import spharm_tools.core as sp
from spharm_tools import registration as rg
from spharm_tools.errors import SpharmError


def unit(X):
    return X / np.linalg.norm(X, axis=1, keepdims=True)


def angle(A, B):
    return np.arctan2(np.linalg.norm(np.cross(A, B), axis=1), np.einsum("ij,ij->i", A, B))


@pytest.fixture
def landmarks():
    rng = np.random.default_rng(7)
    P = unit(rng.normal(size=(22, 3)))
    Q = unit(P + 0.15 * rng.normal(size=P.shape))
    return P, Q


def test_kernel_matches_series():
    # R(z) = (1/4pi) sum_{l>=1} (2l+1) P_l(z) / [(l+1/2)(l+1)(l+2)(l+3)]
    z = np.array([-1.0, -0.95, -0.6, -0.2, 0.0, 0.3, 0.7, 0.95])
    s = np.zeros_like(z)
    p_prev, p = np.ones_like(z), z.copy()
    for l in range(1, 60000):
        s += (2 * l + 1) * p / ((l + 0.5) * (l + 1) * (l + 2) * (l + 3))
        p_prev, p = p, ((2 * l + 1) * z * p - l * p_prev) / (l + 1)
    assert np.max(np.abs(rg.stps_kernel(z) - s / (4 * np.pi))) < 1e-10


def test_q2_closed_form_matches_its_integral_and_end_values():
    # q_2(a) = int_0^1 (1-h)^2 (1 - 2 h a + h^2)^(-1/2) dh
    from spharm_tools import _native
    for a in (-1.0, -0.5, 0.1, 0.8, 0.999):
        ref, _ = integrate.quad(lambda h: (1 - h) ** 2 / np.sqrt(1 - 2 * h * a + h * h), 0, 1,
                                epsabs=1e-14, epsrel=1e-13)
        assert abs(_native.stps_q2((1 - a) / 2) - ref) < 1e-12
    assert _native.stps_q2(0.0) == 0.5
    assert abs(_native.stps_q2(1.0) - (4 * np.log(2) - 2.5)) < 1e-15
    assert abs(rg.stps_kernel(1.0) - (0.5 - 1 / 3) / (4 * np.pi)) < 1e-16


@pytest.mark.parametrize("scheme", rg.SCHEMES)
def test_landmarks_land_on_targets(landmarks, scheme):
    P, Q = landmarks
    u = sp.stps(P, Q, scheme=scheme)
    assert angle(u(P), Q).max() < 1e-9
    X = unit(np.random.default_rng(1).normal(size=(500, 3)))
    Y = u(X)
    assert np.allclose(np.linalg.norm(Y, axis=1), 1, atol=1e-14)


def test_clustered_real_landmarks_land(shared_data):
    # The 22 sulcal targets of brain_choi12k lie within a few degrees of one another:
    # an ill-conditioned system (the one refinement step keeps them exact).
    import json
    d = json.loads((shared_data / "landmarks" / "brain_choi12k_landmark.json").read_text())
    Q = unit(np.array(d["target_sphere_positions"]))
    P = unit(Q @ Rotation.from_euler("xyz", [0.3, -0.2, 0.5]).as_matrix().T
             + 0.01 * np.random.default_rng(2).normal(size=Q.shape))
    for scheme in rg.SCHEMES:
        assert angle(sp.stps(P, Q, scheme=scheme)(P), Q).max() < 1e-9


def numpy_field(P, Z, X, shift):
    """Independent oracle: solve [K + shift, 1; 1^T, 0][c; d] = [Z; 0] and evaluate."""
    n = len(P)
    K = rg.stps_kernel(np.clip(P @ P.T, -1, 1)) + shift
    M = np.block([[K, np.ones((n, 1))], [np.ones((1, n)), np.zeros((1, 1))]])
    cd = np.linalg.solve(M, np.vstack([Z, np.zeros((1, Z.shape[1]))]))
    return (rg.stps_kernel(np.clip(X @ P.T, -1, 1)) + shift) @ cd[:n] + cd[n]


def test_constant_shift_of_kernel_leaves_interpolant_unchanged(landmarks):
    P, Q = landmarks
    Z = Q - P  # chord scheme: the splined field is the chord
    X = unit(np.random.default_rng(3).normal(size=(300, 3)))
    native = sp.stps(P, Q, scheme="chord").field(X)
    for shift in (0.0, 5.0, -3.0, 100.0):
        assert np.max(np.abs(numpy_field(P, Z, X, shift) - native)) < 1e-9


@pytest.mark.parametrize("scheme", ["tangent", "chord"])
def test_default_schemes_are_rotation_equivariant(landmarks, scheme):
    P, Q = landmarks
    G = Rotation.random(random_state=11).as_matrix()
    X = unit(np.random.default_rng(4).normal(size=(400, 3)))
    a = sp.stps(P @ G.T, Q @ G.T, scheme=scheme)(X @ G.T)
    b = sp.stps(P, Q, scheme=scheme)(X) @ G.T
    assert np.max(np.abs(a - b)) < 1e-11


def test_angle_scheme_is_not_equivariant(landmarks):
    # The paper's scheme depends on where the poles are (why it needs the R-variants).
    P, Q = landmarks
    G = Rotation.random(random_state=11).as_matrix()
    X = unit(np.random.default_rng(4).normal(size=(400, 3)))
    a = sp.stps(P @ G.T, Q @ G.T, scheme="angles")(X @ G.T)
    b = sp.stps(P, Q, scheme="angles")(X) @ G.T
    assert np.max(np.abs(a - b)) > 1e-3


def test_tangent_scheme_handles_poles_and_date_line():
    # Landmarks at the poles and straddling phi = 0 / 2 pi: smooth, exact, fold-free.
    P = unit(np.array([[0, 0, 1], [0, 0, -1], [1, -0.01, 0], [1, 0.01, 0.3], [-1, 0, 0.2], [0, 1, 0.]]))
    Q = unit(P + np.array([[0.05, 0.02, 0], [0.03, -0.04, 0], [0, 0.03, 0.02], [0, -0.03, 0],
                           [0, 0.02, -0.03], [0.02, 0, 0.02]]))
    u = sp.stps(P, Q)
    assert angle(u(P), Q).max() < 1e-9
    S, F = sp.icosphere(4)
    assert sp.distortion_costs(S, u(S), F)["flipped"] == 0


def test_identity_when_landmarks_do_not_move(landmarks):
    P, _ = landmarks
    X = unit(np.random.default_rng(5).normal(size=(100, 3)))
    for scheme in rg.SCHEMES:
        assert np.max(np.abs(sp.stps(P, P, scheme=scheme)(X) - X)) < 1e-12


def test_bad_landmarks_are_refused(landmarks):
    P, Q = landmarks
    with pytest.raises(SpharmError, match="coincide"):
        sp.stps(np.vstack([P, P[:1]]), np.vstack([Q, Q[:1]]))
    with pytest.raises(SpharmError, match="antipodal"):
        sp.stps(P[:3], np.vstack([-P[:1], P[1:3]]))
    with pytest.raises(SpharmError, match="correspond"):
        sp.stps(P, Q[:-1])
    with pytest.raises(SpharmError, match="scheme"):
        sp.stps(P, Q, scheme="polar")
    with pytest.raises(SpharmError, match="unit sphere"):
        sp.stps(2 * P, Q)
