"""Landmark-guided registration (paper section 4): distortion costs against an independent
numpy implementation of eqs. 7-10, the selection rule, the R-rotation objective, object-space
alignment, FOE normalisation on analytic shapes, and the four methods on generated cases."""
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import spharm_tools.core as sp
from spharm_tools import registration as rg
from spharm_tools.errors import SpharmError


def unit(X):
    return X / np.linalg.norm(X, axis=1, keepdims=True)


def fibonacci(n):
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    ph = np.pi * (1 + 5 ** 0.5) * i
    r = np.sqrt(1 - z * z)
    return np.c_[r * np.cos(ph), r * np.sin(ph), z]


def ring(theta_deg, n, offset_deg=0.0):
    th, ph = np.radians(theta_deg), np.radians(offset_deg) + 2 * np.pi * np.arange(n) / n
    return np.c_[np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.full(n, np.cos(th))]


def smooth_warp(X, a=0.2):
    return unit(X + a * np.c_[np.sin(2 * X[:, 1]), np.sin(2 * X[:, 2]), np.sin(2 * X[:, 0])])


# ------------------------------------------------------------- distortion costs (eqs. 7-10)

def costs_oracle(F, X0, X1):
    """Eqs. 7-10 by numpy: areas normalised to 1, Sander's singular values by SVD."""
    def tri(X):
        return X[F[:, 0]], X[F[:, 1]], X[F[:, 2]]
    a0, b0, c0 = tri(X0)
    a1, b1, c1 = tri(X1)
    A0 = 0.5 * np.linalg.norm(np.cross(b0 - a0, c0 - a0), axis=1)
    A1 = 0.5 * np.linalg.norm(np.cross(b1 - a1, c1 - a1), axis=1)
    k0, k1 = 1 / np.sqrt(A0.sum()), 1 / np.sqrt(A1.sum())
    A0, A1 = A0 / A0.sum(), A1 / A1.sum()
    ca = A1 / A0
    sym = np.maximum(ca, 1 / ca)
    G, g = [], []
    for i in range(len(F)):
        e1, e2 = (b0[i] - a0[i]) * k0, (c0[i] - a0[i]) * k0
        u = e1 / np.linalg.norm(e1)
        v = np.cross(np.cross(e1, e2), e1)
        v /= np.linalg.norm(v)
        D = np.array([[e1 @ u, e2 @ u], [e1 @ v, e2 @ v]])      # 2D before-triangle edges
        E = np.c_[(b1[i] - a1[i]) * k1, (c1[i] - a1[i]) * k1]     # 3D after-triangle edges
        s = np.linalg.svd(E @ np.linalg.inv(D), compute_uv=False)
        G.append(s[0])
        g.append(s[1])
    G, g = np.array(G), np.array(g)
    return dict(adc_avg=np.sum(sym * A1) / A1.sum(), adc_worst=sym.max(),
                ldc_avg=np.sqrt(np.sum((G ** 2 + 1 / g ** 2) * A1) / (2 * A1.sum())),
                ldc_worst=np.max(np.maximum(G, 1 / g)))


def test_costs_of_identity_and_uniform_scaling_are_one():
    S, F = sp.icosphere(3)
    for after in (S, 3.0 * S):
        c = sp.distortion_costs(S, after, F)
        for k in ("adc_avg", "adc_worst", "ldc_avg", "ldc_worst"):
            assert abs(c[k] - 1) < 1e-12
        assert c["flipped"] == 0


def test_costs_of_a_known_stretch():
    # A flat grid stretched by (2, 1): areas double uniformly (ADC 1 after normalisation),
    # singular values (2, 1) / sqrt(2): LDC sqrt((2 + 2) / 2) = sqrt(2), worst sqrt(2).
    x, y = np.meshgrid(np.arange(5.0), np.arange(4.0))
    X0 = np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]
    F = np.array([[i * 5 + j, i * 5 + j + 1, i * 5 + j + 6] for i in range(3) for j in range(4)]
                 + [[i * 5 + j, i * 5 + j + 6, i * 5 + j + 5] for i in range(3) for j in range(4)])
    c = sp.distortion_costs(X0, X0 * [2, 1, 1], F, after_is_sphere=False)
    assert abs(c["adc_avg"] - 1) < 1e-12 and abs(c["adc_worst"] - 1) < 1e-12
    assert abs(c["ldc_avg"] - np.sqrt(2)) < 1e-12 and abs(c["ldc_worst"] - np.sqrt(2)) < 1e-12


@pytest.mark.slow
def test_costs_match_independent_oracle_on_a_warp():
    S, F = sp.icosphere(3)
    after = smooth_warp(S, 0.3)
    c = sp.distortion_costs(S, after, F)
    ref = costs_oracle(F, S, after)
    for k, v in ref.items():
        assert abs(c[k] - v) < 1e-9 * v, k


def test_a_flipped_face_makes_worst_costs_infinite():
    S, F = sp.icosphere(2)
    bad = S.copy()
    a, b, c = F[0]
    bad[a] = unit((S[b] + S[c] - S[a])[None])[0]  # reflect one vertex across its opposite edge
    out = sp.distortion_costs(S, bad, F)
    assert out["flipped"] > 0 and np.isinf(out["adc_worst"]) and np.isinf(out["ldc_worst"])


# ------------------------------------------------------------- selection rule (4.2.3)

def test_selection_rule_order():
    def c(aw, aa, lw, la, flipped=0):
        return dict(adc_worst=aw, adc_avg=aa, ldc_worst=lw, ldc_avg=la, flipped=flipped)
    costs = [
        c(2.0, 1.1, 1.5, 1.1),      # 0
        c(1.5, 1.9, 9.0, 3.0),      # 1: best worst ADC wins regardless of the rest
        c(2.0, 1.0, 9.0, 3.0),      # 2: ties 0 on worst ADC, better average ADC
        c(2.0, 1.1, 1.4, 9.0),      # 3: ties 0 on both ADCs, better worst LDC
        c(2.0, 1.1, 1.5, 1.0),      # 4: ties 0 down to average LDC
        c(np.inf, 1.0, np.inf, 1.0, flipped=3),   # 5: folded
        c(np.inf, 5.0, np.inf, 5.0, flipped=1),   # 6: folded, fewer flips
    ]
    assert rg.selection_order(costs) == [1, 2, 3, 4, 0, 6, 5]


# ------------------------------------------------------------- R-rotation objective (4.3.3)

def test_pole_point_minimises_the_objective():
    rng = np.random.default_rng(3)
    grid = fibonacci(200000)
    for n in (5, 22):
        L = unit(rng.normal(size=(n, 3)))
        P = rg.pole_point(L)
        f = np.max(np.abs(L @ P))
        brute = np.min(np.max(np.abs(grid @ L.T), axis=1))
        assert f <= brute + 1e-9
        assert abs(np.linalg.norm(P) - 1) < 1e-12


def test_pole_point_of_a_great_circle_is_its_normal():
    n = np.array([1.0, 2.0, 2.0]) / 3
    L = ring(90, 7) @ Rotation.align_vectors([n], [[0, 0, 1]])[0].as_matrix().T
    P = rg.pole_point(L)
    assert np.max(np.abs(L @ P)) < 1e-12
    assert abs(abs(P @ n) - 1) < 1e-12


def test_r_variants_rotate_the_template_pole_to_the_north_pole():
    S, F = sp.icosphere(3)
    rng = np.random.default_rng(5)
    P = unit(rng.normal(size=(8, 3)))
    Q = smooth_warp(P, 0.1)
    res = sp.register_landmarks(S, F, P, Q, "r-bstps", fold_free=False)
    p = rg.pole_point(Q)
    assert abs(abs((res.template_rotation @ p)[2]) - 1) < 1e-12
    assert res.landmark_error < 1e-9


# ------------------------------------------------------------- object space

def test_align_landmarks_recovers_a_similarity():
    rng = np.random.default_rng(8)
    V = rng.normal(size=(300, 3))
    R = Rotation.random(random_state=9).as_matrix()
    s, t = 2.5, np.array([1.0, -2.0, 0.5])
    W = s * V @ R.T + t
    idx = rng.choice(300, 12, replace=False)
    Vn, T = sp.align_landmarks(V, V[idx], W[idx])
    assert np.allclose(T[:3, :3], s * R, atol=1e-12) and np.allclose(T[:3, 3], t, atol=1e-12)
    assert np.allclose(Vn, W, atol=1e-11)
    Vn1, T1 = sp.align_landmarks(V, V[idx], W[idx], scale=False)
    assert np.allclose(T1[:3, :3], R, atol=1e-12)


def test_align_landmarks_never_reflects():
    rng = np.random.default_rng(10)
    A = rng.normal(size=(10, 3))
    B = A * [-1, 1, 1]  # a mirror image: the best proper rotation, not the reflection
    _, T = sp.align_landmarks(A, A, B)
    assert abs(np.linalg.det(T[:3, :3]) - 1) < 1e-12
    with pytest.raises(SpharmError, match="collinear"):
        sp.align_landmarks(A, np.outer(np.arange(4.0), [1, 1, 1]), np.outer(np.arange(4.0), [1, 0, 0]))


# ------------------------------------------------------------- FOE (landmark-free)

HALF_TURNS = [np.diag(d) for d in ([1, 1, 1], [-1, -1, 1], [-1, 1, -1], [1, -1, -1])]


def ellipsoid_case(R0, Q0, bump):
    S, _ = sp.icosphere(4)
    q = S @ Q0.T  # the parameter point in the ellipsoid's own frame
    V = (q + bump * q ** 2) @ np.diag([3.0, 2.0, 1.0]) @ R0.T + np.array([1.0, -2.0, 3.0])
    return V, S


def test_foe_recovers_rotation_of_an_ellipsoid_up_to_half_turns():
    R0 = Rotation.random(random_state=3).as_matrix()
    Q0 = Rotation.random(random_state=4).as_matrix()
    V, S = ellipsoid_case(R0, Q0, 0.0)
    C, info = sp.align_foe(V, S, 4, return_info=True)
    assert np.allclose(rg._degree1_matrix(C), np.diag([3.0, 2.0, 1.0]), atol=1e-9)
    assert np.allclose(info["axes"], [3, 2, 1], atol=1e-9)
    assert np.allclose(info["center"], [1, -2, 3], atol=1e-9)
    assert abs(C[0]).max() < 1e-9  # centred
    # Object and map rotations are the inverses of the applied ones, up to a shared half-turn.
    assert any(np.allclose(info["R"] @ R0, H, atol=1e-9) and np.allclose(info["Q"] @ Q0.T, H, atol=1e-9)
               for H in HALF_TURNS)


def test_foe_sign_convention_makes_the_result_unique():
    # An asymmetric (egg-like) shape: any rotation of object and map gives the same coefficients.
    outs = []
    for seed in (3, 13, 23):
        R0 = Rotation.random(random_state=seed).as_matrix()
        Q0 = Rotation.random(random_state=seed + 1).as_matrix()
        V, S = ellipsoid_case(R0, Q0, 0.3)
        C, info = sp.align_foe(V, S, 6, return_info=True)
        assert np.allclose(info["R"] @ R0, np.eye(3), atol=1e-6)
        outs.append(C)
    assert np.max(np.abs(outs[1] - outs[0])) < 1e-8 and np.max(np.abs(outs[2] - outs[0])) < 1e-8
    # a caller's own expansion is used as given: the same answer (to rounding: a fit's last
    # bits follow the memory alignment of its arrays, e.g. under AddressSanitizer's allocator),
    # and a wrong degree refused
    C0 = sp.expand(V, S, 6)
    assert np.max(np.abs(sp.align_foe(V, S, 6, coefficients=C0) - C)) < 1e-12
    with pytest.raises(SpharmError, match="degree 6, not L = 5"):
        sp.align_foe(V, S, 5, coefficients=C0)


# ------------------------------------------------------------- register_landmarks

def paper_method(*args, **kw):
    """The paper's method as published (no fold avoidance): its folded map is never returned,
    only carried by the RegistrationFoldError."""
    with pytest.raises(rg.RegistrationFoldError) as e:
        sp.register_landmarks(*args, fold_free=False, **kw)
    assert e.value.result.folded
    return e.value.result


@pytest.fixture(scope="module")
def generated_case():
    """An icosphere map and 16 landmarks whose targets are a smooth warp plus a rotation."""
    S, F = sp.icosphere(4)
    idx = np.random.default_rng(0).choice(len(S), 16, replace=False)
    Q = smooth_warp(S[idx], 0.2) @ Rotation.random(random_state=6).as_matrix().T
    return S, F, idx, Q


@pytest.mark.parametrize("method", rg.METHODS)
def test_methods_land_landmarks(generated_case, method):
    S, F, idx, Q = generated_case
    res = sp.register_landmarks(S, F, idx, Q, method)
    moved = res.sphere[idx]
    err = np.arctan2(np.linalg.norm(np.cross(moved, Q), axis=1), np.einsum("ij,ij->i", moved, Q))
    assert err.max() < 1e-9 and res.landmark_error < 1e-9
    assert np.allclose(np.linalg.norm(res.sphere, axis=1), 1, atol=1e-12)
    assert np.allclose(res.rotation @ res.rotation.T, np.eye(3), atol=1e-12)
    assert res.costs == sp.distortion_costs(S, res.sphere, F)
    if method == "r-hstps":
        assert res.costs["flipped"] == 0 and np.isfinite(res.costs["adc_worst"])


def test_hierarchical_search_beats_plain_stps(generated_case):
    # BSTPS with the maps 120 degrees apart folds; HSTPS finds a rotation that does not.
    S, F, idx, Q = generated_case
    b = paper_method(S, F, idx, Q, "bstps")
    h = sp.register_landmarks(S, F, idx, Q, "hstps", fold_free=False)
    assert b.costs["flipped"] > 0
    assert h.costs["flipped"] == 0 and h.candidates > 42 and h.levels >= 2


def test_r_hstps_recomputes_coefficients(generated_case):
    S, F, idx, Q = generated_case
    V = S * [2.0, 1.5, 1.0]
    res = sp.register_landmarks(S, F, idx, Q, V=V, L=6)
    assert res.coeffs.shape == (49, 3)
    assert np.allclose(res.coeffs, sp.expand(V, res.sphere, 6), atol=1e-10)


def test_fold_avoidance_splits_the_displacement():
    # A 100-degree twist of a cap between fixed rings folds one STPS; two steps do not.
    S, F = sp.icosphere(4)
    P = np.vstack([ring(25, 6), ring(70, 8), ring(130, 6)])
    Q = np.vstack([ring(25, 6, 100), ring(70, 8), ring(130, 6)])
    assert paper_method(S, F, P, Q, "bstps").costs["flipped"] > 0
    res = sp.register_landmarks(S, F, P, Q, "bstps")
    assert res.steps > 1 and res.costs["flipped"] == 0 and res.landmark_error < 1e-9


def test_swapped_landmarks_still_give_a_fold_free_map():
    # Two landmarks trading places while eight stay (a braid: possible on the sphere, but every
    # single STPS folds): steps plus untangling find a bijective map with exact landmarks.
    S, F = sp.icosphere(3)
    P = unit(np.random.default_rng(0).normal(size=(10, 3)))
    Q = P.copy()
    Q[[0, 1]] = P[[1, 0]]
    assert paper_method(S, F, P, Q, "r-hstps").costs["flipped"] > 0
    res = sp.register_landmarks(S, F, P, Q, "r-hstps", max_steps=8)
    assert res.costs["flipped"] == 0 and res.landmark_error < 1e-9


def test_fold_free_failure_raises_with_the_least_folding_result():
    S, F = sp.icosphere(3)
    P = unit(np.random.default_rng(0).normal(size=(10, 3)))
    Q = P.copy()
    Q[[0, 1]] = P[[1, 0]]
    with pytest.raises(rg.RegistrationFoldError, match="fold-free") as e:
        sp.register_landmarks(S, F, P, Q, "r-hstps", max_steps=1, repair_faces=0)
    assert e.value.result.costs["flipped"] > 0


def test_large_mesh_scores_on_an_icosphere_then_the_full_mesh():
    S = fibonacci(12000)
    from scipy.spatial import ConvexHull
    F = ConvexHull(S).simplices
    a, b, c = S[F[:, 0]], S[F[:, 1]], S[F[:, 2]]
    flip = np.einsum("ij,ij->i", a, np.cross(b, c)) < 0
    F[flip] = F[flip][:, [0, 2, 1]]
    idx = np.random.default_rng(1).choice(len(S), 12, replace=False)
    Q = smooth_warp(S[idx], 0.15)
    res = sp.register_landmarks(S, F, idx, Q, search_faces=5120)
    assert res.search_faces == 5120 and res.costs["flipped"] == 0 and res.landmark_error < 1e-9


def test_brain_targets_on_a_generated_individual(shared_data):
    # The real, clustered 22 sulcal targets; the individual's landmarks a rotated, jittered copy.
    d = json.loads((shared_data / "landmarks" / "brain_choi12k_landmark.json").read_text())
    Q = unit(np.array(d["target_sphere_positions"]))
    S, F = sp.icosphere(5)
    P = unit(Q @ Rotation.from_euler("zyx", [40, 70, -20], degrees=True).as_matrix().T
             + 0.005 * np.random.default_rng(4).normal(size=Q.shape))
    res = sp.register_landmarks(S, F, P, Q)
    assert res.costs["flipped"] == 0 and res.landmark_error < 1e-9


def test_bad_inputs_are_refused(generated_case):
    S, F, idx, Q = generated_case
    with pytest.raises(SpharmError, match="method"):
        sp.register_landmarks(S, F, idx, Q, "tps")
    with pytest.raises(SpharmError, match="landmarks"):
        sp.register_landmarks(S, F, idx[:-1], Q)
    with pytest.raises(SpharmError, match="indices"):
        sp.register_landmarks(S, F, np.array([0, len(S)]), Q[:2])
    with pytest.raises(SpharmError, match="both V and L"):
        sp.register_landmarks(S, F, idx, Q, V=S)
    folded = S.copy()
    folded[F[0, 0]] = unit((S[F[0, 1]] + S[F[0, 2]] - S[F[0, 0]])[None])[0]
    with pytest.raises(SpharmError, match="flipped faces"):
        sp.register_landmarks(folded, F, idx, Q)


def test_bad_options_are_refused_by_the_core_check(generated_case):
    # RegisterOptions::validate is the options' one check: its message reaches Python as a
    # SpharmError naming the option (Python declares no ranges of its own).
    S, F, idx, Q = generated_case
    for bad, name in ((dict(top_k=0), "top_k"), (dict(max_level=8), "max_level.*in 1..7"),
                      (dict(max_steps=0), "max_steps"), (dict(search_faces=19), "search_faces"),
                      (dict(repair_faces=-2), "repair_faces"), (dict(spin="none"), "spin"),
                      (dict(scheme="tps"), "scheme")):
        with pytest.raises(SpharmError, match=name):
            sp.register_landmarks(S, F, idx, Q, **bad)


def test_progress_and_cancel(generated_case):
    S, F, idx, Q = generated_case
    seen = []
    sp.register_landmarks(S, F, idx, Q, progress=lambda f: seen.append(f) or True)
    assert seen[0] == 0 and seen[-1] == 1 and seen == sorted(seen)
    with pytest.raises(sp.Cancelled):
        sp.register_landmarks(S, F, idx, Q, progress=lambda f: f < 0.5)


def test_a_sliver_flipped_by_the_warp_is_untangled_locally():
    # A map with one sliver (a vertex 1e-4 from its opposite edge): a smooth warp flips it,
    # fold_free moves a few vertices around it and keeps every landmark exact.
    S, F = sp.icosphere(3)
    a, b, c = F[100]
    m = unit(((S[b] + S[c]) / 2)[None])[0]
    S = S.copy()
    S[a] = unit((m + 1e-4 * (S[a] - m))[None])[0]
    assert sp.distortion_costs(S, S, F)["flipped"] == 0
    idx = np.random.default_rng(4).choice(len(S), 10, replace=False)
    X = S[idx]
    Q = unit(X + 0.2 * np.c_[np.sin(3 * X[:, 1]), np.sin(3 * X[:, 2]), np.sin(3 * X[:, 0])])
    assert paper_method(S, F, idx, Q, "bstps").costs["flipped"] == 1
    res = sp.register_landmarks(S, F, idx, Q, "bstps")
    assert res.costs["flipped"] == 0 and 0 < res.repaired <= 10 and res.steps == 1
    assert res.landmark_error < 1e-9 and np.allclose(res.sphere[idx], Q, atol=1e-12)


def test_angle_scheme_ignores_a_spin_about_z():
    # The paper's reason for gamma = 0 (its Fig. 4): spinning the individual's net about z only
    # shifts delta-phi by a constant, which the spline reproduces exactly. Exactly so only
    # off the poles: a vertex on a pole has no azimuth (the scheme's singularity), so the
    # icosphere is tilted off them; landmarks stay away so that no delta-phi wraps round.
    S, F = sp.icosphere(3)
    S = S @ Rotation.from_euler("x", 0.1).as_matrix().T
    idx = np.random.default_rng(2).choice(np.flatnonzero(np.abs(S[:, 2]) < 0.7), 9, replace=False)
    Q = smooth_warp(S[idx], 0.1)
    Rz = Rotation.from_euler("z", 0.7).as_matrix()
    a = sp.register_landmarks(S, F, idx, Q, "bstps", scheme="angles")
    b = sp.register_landmarks(S @ Rz.T, F, idx, Q, "bstps", scheme="angles")
    assert np.allclose(a.sphere, b.sphere, atol=1e-12)
    c = sp.register_landmarks(S, F, idx, Q, "hstps", scheme="angles", spin="zero")
    assert c.landmark_error < 1e-9


def test_real_maps_fsaverage5_white_onto_pial(shared_data):
    # Two real maps of one hemisphere (Praun-Hoppe for white, FreeSurfer for pial) with the
    # project's 22 shared-numbering landmarks: the paper's angle scheme folds with BSTPS,
    # R-HSTPS (default scheme) does not, and lands every landmark.
    lm = Path(__file__).resolve().parents[2] / "data" / "landmarks" / "fsaverage5_lh_landmarks.json"
    idx = np.array(json.loads(lm.read_text())["fsaverage5_lh"])

    def sphere(name):
        S, F = sp.load_mesh(shared_data / "spheres" / f"{name}.ply")
        return unit(np.asarray(S, float)), np.asarray(F)
    S_ind, F = sphere("fsaverage5_white_lh_sphere_praunhoppe")
    S_tpl, _ = sphere("fsaverage5_sphere_lh")
    assert paper_method(S_ind, F, idx, S_tpl[idx], "bstps", scheme="angles").costs["flipped"] > 0
    res = sp.register_landmarks(S_ind, F, idx, S_tpl[idx])
    assert res.costs["flipped"] == 0 and res.landmark_error < 1e-9 and res.costs["adc_worst"] < 5
