"""SHREC landmark-free alignment (sp.align_shrec): a shape rotated by known parameter and
object rotations is brought back (both rotations recovered), with noise too; a shape with a
symmetry is reported as ambiguous rather than aligned at random; FOE output on a real
hippocampus pair is improved, not worsened."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import spharm_tools.core as sp
from spharm_tools.shrec import rotation_angle


def blob(L=10, seed=0, amp=0.25):
    """A smooth, asymmetric closed surface: an ellipsoid with decaying random harmonics."""
    rng = np.random.default_rng(seed)
    S, _ = sp.icosphere(4)
    E = S * np.array([2.0, 1.3, 0.8])
    theta, phi = sp.sphere_angles(S)
    Yr = sp.sph_harm(L, theta, phi).real
    k = np.arange(1, (L + 1) ** 2)
    deg = np.floor(np.sqrt(k))
    bump = Yr[:, 1:] @ (rng.normal(size=len(k)) / (1 + deg) ** 1.5)
    V = E * (1 + amp * bump / np.abs(bump).max())[:, None]
    return sp.expand(V, S, L)


def test_recovers_known_parameter_and_object_rotations():
    Ct = blob()
    Rp0, Ro0 = Rotation.random(2, random_state=7).as_matrix()
    C = sp.rotate_coefficients(Ct, Rp0) @ Ro0.T
    C[0] += np.sqrt(4 * np.pi) * np.array([0.5, -1.0, 2.0])   # a translation too
    res = sp.align_shrec(C, Ct)
    assert rotation_angle(res.param_rotation, Rp0.T) < np.radians(0.01)
    assert rotation_angle(res.object_rotation, Ro0.T) < np.radians(0.01)
    assert np.allclose(res.translation, -Ro0.T @ np.array([0.5, -1.0, 2.0]), atol=1e-8)
    assert res.distance < 1e-6 * res.initial_distance
    assert np.abs(res.coeffs - Ct).max() < 1e-6 * np.abs(Ct).max()
    assert not res.ambiguous and res.runner_up > 10 * res.distance
    # a bounded search, not an exhaustive one: level 1 (298 samples), then local levels and
    # BFGS in each of the 6 seeded basins (the count varies with rounding)
    assert res.candidates < 5000


def test_grid_alone_lands_within_its_resolution():
    Ct = blob(seed=1)
    Rp0, Ro0 = Rotation.random(2, random_state=8).as_matrix()
    C = sp.rotate_coefficients(Ct, Rp0) @ Ro0.T
    res = sp.align_shrec(C, Ct, refine=False)
    # level 4: axes ~4 degrees apart, spins 360/56 degrees
    assert rotation_angle(res.param_rotation, Rp0.T) < np.radians(8)


def test_noisy_copy_and_scale():
    Ct = blob(seed=2)
    Rp0, Ro0 = Rotation.random(2, random_state=9).as_matrix()
    other = blob(seed=5)
    C = 1.7 * (sp.rotate_coefficients(Ct + 0.05 * other, Rp0) @ Ro0.T)   # a different shape, nearby
    res = sp.align_shrec(C, Ct, scale=True)
    assert rotation_angle(res.param_rotation, Rp0.T) < np.radians(2)
    assert rotation_angle(res.object_rotation, Ro0.T) < np.radians(2)
    # oracle: the least-squares scale at the true rotations
    P = sp.rotate_coefficients(C, Rp0.T) @ Ro0
    s_true = np.real(np.vdot(P[1:], Ct[1:])) / np.linalg.norm(P[1:]) ** 2
    assert res.scale == pytest.approx(s_true, rel=1e-2)
    assert res.distance <= np.sqrt(np.linalg.norm(s_true * P[1:] - Ct[1:]) ** 2 / (4 * np.pi)) * (1 + 1e-9)


def test_near_ellipsoid_searches_every_half_turn_basin():
    # 4% off an ellipsoid: its four half-turn alignments score nearly alike on the coarse
    # grid (with n_starts=3 this case ends 180 degrees off); the default seeds them all.
    Ct = blob(seed=3, amp=0.04)
    Rp0, Ro0 = Rotation.random(2, random_state=103).as_matrix()
    C = sp.rotate_coefficients(Ct, Rp0) @ Ro0.T
    res = sp.align_shrec(C, Ct)
    assert rotation_angle(res.param_rotation, Rp0.T) < np.radians(0.01)
    assert res.distance < 1e-6 and not res.ambiguous


def test_symmetric_shape_is_reported_ambiguous():
    # An exact ellipsoid: its half-turns about x, y, z (object and map together) leave it
    # unchanged, so four alignments are equally good.
    S, _ = sp.icosphere(3)
    Ct = sp.expand(S * np.array([2.0, 1.3, 0.8]), S, 4)
    Rp0, Ro0 = Rotation.random(2, random_state=10).as_matrix()
    C = sp.rotate_coefficients(Ct, Rp0) @ Ro0.T
    res = sp.align_shrec(C, Ct)
    assert res.distance < 1e-6
    assert res.ambiguous
    assert res.runner_up < 1e-6
    assert rotation_angle(res.param_rotation, res.runner_up_rotation) > np.radians(45)


def test_improves_foe_on_a_real_pair(shared_data):
    scipy_io = pytest.importorskip("scipy.io")
    des = shared_data / "cohorts" / "spharmmat_hippo" / "des"
    files = sorted(des.glob("*.mat"))[:2]
    if len(files) < 2:
        pytest.skip(f"needs two subjects in {des}")
    Cs = []
    for f in files:
        m = scipy_io.loadmat(f)
        V = np.asarray(m["vertices"], float)
        S = np.asarray(m["sph_verts"], float)
        S /= np.linalg.norm(S, axis=1, keepdims=True)
        Cs.append(sp.align_foe(V, S, 12))
    res = sp.align_shrec(Cs[1], Cs[0])
    assert res.distance <= res.initial_distance + 1e-12
    # the reported distance is the surface L2 distance (Parseval): check by quadrature
    Sq, Fq = sp.icosphere(5)
    w = sp.vertex_sphere_areas(Sq, Fq)
    X = sp.reconstruct(res.coeffs, Sq)
    Y = sp.reconstruct(Cs[0], Sq)
    d = np.sqrt(w @ np.sum((X - Y) ** 2, axis=1) / (4 * np.pi))
    assert d == pytest.approx(res.distance, rel=2e-2)


def test_refuses_bad_arguments():
    Ct = blob(L=4)
    with pytest.raises(sp.SpharmError, match="degree"):
        sp.align_shrec(Ct, Ct, degree=9)
    with pytest.raises(sp.SpharmError, match="max_level"):
        sp.align_shrec(Ct, Ct, max_level=0)
    with pytest.raises(sp.SpharmError, match="point"):
        sp.align_shrec(np.zeros_like(Ct), Ct)
