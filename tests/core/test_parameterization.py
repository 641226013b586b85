"""Spherical parameterization: bijectivity certificate (checked here independently with
numpy), quality against the shipped reference spheres, generated shapes, initial maps,
cancellation, determinism and refusal of unusable input."""
import numpy as np
import pytest

import spharm_tools.core as sp
from spharm_tools import _native
from spharm_tools.errors import Cancelled, SpharmError

def load(data, sub, name):
    return sp.load_mesh(data / sub / f"{name}.ply")


@pytest.fixture(scope="module")
def mapped(shared_data):
    """get(name) -> (V, F, our map) of a shared mesh, parameterized once per module."""
    cache = {}

    def get(name):
        if name not in cache:
            V, F = load(shared_data, "meshes", name)
            cache[name] = V, F, sp.parameterize(V, F)
        return cache[name]
    return get


def signed_sphere_areas(S, F):
    """Oracle: signed areas of the spherical triangles (Van Oosterom-Strackee formula)."""
    S = S / np.linalg.norm(S, axis=1, keepdims=True)
    a, b, c = S[F[:, 0]], S[F[:, 1]], S[F[:, 2]]
    num = np.einsum("ij,ij->i", a, np.cross(b, c))
    den = 1 + np.einsum("ij,ij->i", a, b) + np.einsum("ij,ij->i", b, c) + np.einsum("ij,ij->i", c, a)
    return 2 * np.arctan2(num, den)


def surface_orientation(V, F):
    vol = np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6
    return 1.0 if vol > 0 else -1.0


def assert_bijective(V, F, S):
    """Unit vectors, every face oriented like the surface, areas summing to 4 pi."""
    assert S.shape == V.shape and np.isfinite(S).all()
    np.testing.assert_allclose(np.linalg.norm(S, axis=1), 1, atol=1e-12)
    sa = surface_orientation(V, F) * signed_sphere_areas(S, F)
    assert (sa > 0).all(), f"{int((sa <= 0).sum())} folded faces"
    assert abs(sa.sum() - 4 * np.pi) < 1e-8
    q = sp.parameterization_quality(V, F, S)
    assert q["bijective"] and q["flipped"] == 0
    assert q["area_sum"] == pytest.approx(4 * np.pi, rel=1e-10)
    return q


# Reference spheres shipped with the data, by surface (same faces and vertex order).
REFERENCES = {
    "spot_2930": ["spot_2930_sphere_praunhoppe"],
    "fsaverage5_white_lh": ["fsaverage5_sphere_lh", "fsaverage5_white_lh_sphere_praunhoppe"],
}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(REFERENCES))
def test_beats_reference_spheres(name, shared_data, mapped):
    V, F, S = mapped(name)
    q = assert_bijective(V, F, S)
    for ref in REFERENCES[name]:
        Sr, Fr = load(shared_data, "spheres", ref)
        assert np.array_equal(Fr, F)
        qr = sp.parameterization_quality(V, F, Sr)
        assert q["adc_avg"] < qr["adc_avg"], (ref, q, qr)
        assert q["adc_worst"] < qr["adc_worst"], (ref, q, qr)
    # Length distortion stays moderate while area is equalised.
    assert q["ldc_avg"] < 2.0


@pytest.mark.slow
@pytest.mark.parametrize("name", ["triceratops_2832", "cow_2904", "screwdriver_3k", "hand_1197"])
def test_hard_meshes_are_bijective(name, shared_data):
    """Slivers under 0.001 degrees, coincident vertices, sharp CAD edges, thin fingers."""
    V, F = load(shared_data, "meshes", name)
    q = assert_bijective(V, F, sp.parameterize(V, F))
    assert q["adc_avg"] < 1.5


def test_inward_faces_give_a_map_oriented_like_the_surface(shared_data):
    V, F = load(shared_data, "meshes", "spot_2930")
    Fi = F[:, ::-1].copy()  # the same surface, faces inward (like horse_48k)
    S = sp.parameterize(V, Fi)
    assert_bijective(V, Fi, S)
    assert (signed_sphere_areas(S, Fi) < 0).all()


def ellipsoid(level=4, axes=(1.0, 2.0, 4.0)):
    V, F = sp.icosphere(level)
    return V * np.asarray(axes), F


def test_sphere_maps_to_itself_up_to_rotation():
    """An icosphere is its own equal-area map: the result is a rotation of it."""
    V, F = sp.icosphere(3)
    S = sp.parameterize(V, F)
    q = assert_bijective(V, F, S)
    assert q["adc_avg"] < 1.01 and q["ldc_avg"] < 1.02
    # Best rotation (Kabsch) takes V onto S.
    U, _, Wt = np.linalg.svd(S.T @ V)
    R = U @ np.diag([1, 1, np.linalg.det(U @ Wt)]) @ Wt
    assert np.abs(V @ R.T - S).max() < 0.05


def test_elongated_ellipsoid_is_near_equal_area():
    V, F = ellipsoid()
    q = assert_bijective(V, F, sp.parameterize(V, F))
    assert q["adc_avg"] < 1.1 and q["adc_worst"] < 2.5


def test_low_stretch_trades_area_for_length():
    V, F = ellipsoid(3, (1.0, 1.0, 5.0))
    qa = assert_bijective(V, F, sp.parameterize(V, F))
    ql = assert_bijective(V, F, sp.parameterize(V, F, method="low_stretch"))
    assert qa["adc_avg"] < ql["adc_avg"]
    assert ql["ldc_avg"] < qa["ldc_avg"]


def l2_stretch(V, F, S):
    """Sander et al.'s L2 stretch of the sphere-to-surface map (chord triangles to surface
    triangles, both scaled to total area 1): sqrt(sum_T A_T (G^2 + g^2) / 2), A_T the surface
    area fraction, G and g the singular values of the map's Jacobian on T."""
    def frames(X):
        e1, e2 = X[F[:, 1]] - X[F[:, 0]], X[F[:, 2]] - X[F[:, 0]]
        return e1, e2, 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1)
    q1, q2, A = frames(V)
    p1, p2, B = frames(S)
    q1, q2, p1, p2 = q1 / np.sqrt(A.sum()), q2 / np.sqrt(A.sum()), p1 / np.sqrt(B.sum()), p2 / np.sqrt(B.sum())
    u = p1 / np.linalg.norm(p1, axis=1, keepdims=True)
    w = p2 - np.sum(p2 * u, 1)[:, None] * u
    v = w / np.linalg.norm(w, axis=1, keepdims=True)
    P = np.stack([np.stack([np.sum(p1 * u, 1), np.sum(p2 * u, 1)], 1),
                  np.stack([np.zeros(len(F)), np.sum(p2 * v, 1)], 1)], 1)  # (M, 2, 2) sphere edges
    J = np.stack([q1, q2], 2) @ np.linalg.inv(P)  # (M, 3, 2): sphere -> surface
    return np.sqrt(np.sum(A / A.sum() * np.sum(J ** 2, axis=(1, 2)) / 2))


def test_length_term_names_are_the_native_ones():
    from spharm_tools.parameterization import LENGTH_TERMS
    o = _native.ParameterizeOptions()
    assert o.length_term == LENGTH_TERMS[0]
    for name in LENGTH_TERMS:
        o.length_term = name
        assert o.length_term == name


@pytest.mark.slow
def test_stretch_length_term_squeezes_less():
    # The stretch term prices only surface lengths squeezed on the sphere (the symmetric one
    # also prices stretched ones, so at about twice its weight it weighs the same at equal
    # area): on a needle, whose ends the map squeezes, its map has the lower L2 stretch.
    V, F = ellipsoid(3, (1.0, 1.0, 10.0))
    Ss = sp.parameterize(V, F, method="low_stretch")
    St = sp.parameterize(V, F, method="low_stretch", length_term="stretch", length_weight=2.0)
    assert_bijective(V, F, Ss)
    assert_bijective(V, F, St)
    assert l2_stretch(V, F, St) < 0.97 * l2_stretch(V, F, Ss)
    with pytest.raises(SpharmError, match="symmetric or stretch"):
        sp.parameterize(V, F, length_term="sander")


@pytest.mark.slow
def test_initial_sphere_is_only_improved(shared_data):
    V, F = load(shared_data, "meshes", "fsaverage5_white_lh")
    S0, _ = load(shared_data, "spheres", "fsaverage5_sphere_lh")  # FreeSurfer's, radius 100
    q0 = sp.parameterization_quality(V, F, S0)
    assert q0["bijective"]
    S0_copy = S0.copy()
    S = sp.parameterize(V, F, initial=S0)
    assert np.array_equal(S0, S0_copy)  # the caller's array is untouched
    q = assert_bijective(V, F, S)
    assert q["adc_avg"] < q0["adc_avg"] and q["adc_worst"] < q0["adc_worst"]


def test_initial_sphere_that_folds_is_refused():
    V, F = ellipsoid(2)
    S0 = V / np.linalg.norm(V, axis=1, keepdims=True)
    S0[[0, 1]] = S0[[1, 0]]  # two vertices swapped: faces fold
    q = sp.parameterization_quality(V, F, S0)
    assert not q["bijective"] and q["flipped"] > 0 and q["adc_worst"] == np.inf
    with pytest.raises(SpharmError, match="not bijective"):
        sp.parameterize(V, F, initial=S0)


def test_progress_and_cancellation():
    V, F = ellipsoid(3)
    seen = []
    sp.parameterize(V, F, progress=lambda f: seen.append(f) or True)
    assert seen and seen[-1] == 1.0 and all(0 <= f <= 1 for f in seen)
    assert all(b >= a for a, b in zip(seen, seen[1:]))
    calls = []

    def stop(f):
        calls.append(f)
        return len(calls) < 3

    with pytest.raises(Cancelled):
        sp.parameterize(V, F, progress=stop)
    assert len(calls) == 3


def test_deterministic():
    V, F = ellipsoid(3, (1.0, 1.5, 3.0))
    assert np.array_equal(sp.parameterize(V, F), sp.parameterize(V, F))


def torus(n=12, m=8):
    u, v = np.meshgrid(np.arange(n) * 2 * np.pi / n, np.arange(m) * 2 * np.pi / m, indexing="ij")
    V = np.stack([(2 + np.cos(v)) * np.cos(u), (2 + np.cos(v)) * np.sin(u), np.sin(v)], -1).reshape(-1, 3)
    idx = lambda i, j: (i % n) * m + (j % m)
    F = [[idx(i, j), idx(i + 1, j), idx(i + 1, j + 1)] for i in range(n) for j in range(m)]
    F += [[idx(i, j), idx(i + 1, j + 1), idx(i, j + 1)] for i in range(n) for j in range(m)]
    return V, np.array(F, np.int32)


def test_garbage_is_refused():
    V, F = ellipsoid(1)
    with pytest.raises(SpharmError):
        sp.parameterize(V[:, :2], F)
    with pytest.raises(SpharmError):
        sp.parameterize(V, F + len(V))
    Vn = V.copy()
    Vn[3, 1] = np.nan
    with pytest.raises(SpharmError):
        sp.parameterize(Vn, F)
    with pytest.raises(SpharmError, match="unknown parameterization method 'conformal'"):
        sp.parameterize(V, F, method="conformal")
    with pytest.raises(SpharmError, match="unknown option"):
        sp.parameterize(V, F, sweeps=3)
    with pytest.raises(SpharmError):
        sp.parameterize(V, F[:-1])  # open: one face missing
    with pytest.raises(SpharmError):
        sp.parameterize(*torus())


def test_native_core_refuses_bad_meshes_by_itself():
    """Without the Python-side mesh check, the core raises SpharmError, never crashes."""
    def call(V, F):
        V = np.ascontiguousarray(V, float)
        F = np.ascontiguousarray(F, np.int32)
        return _native.parameterize(V, F, _native.ParameterizeOptions(), np.zeros((0, 3)), None)

    V, F = ellipsoid(1)
    bad = {
        "torus": torus(),
        "open": (V, F[:-1]),
        "flipped face": (V, np.vstack([F[:1, ::-1], F[1:]])),
        "repeated vertex": (V, np.vstack([[[0, 0, 1]], F[1:]])),
        "out of range": (V, F + 1),
        "unreferenced vertex": (np.vstack([V, [[9.0, 9.0, 9.0]]]), F),
        "two components": (np.vstack([V, V + 5]), np.vstack([F, F + len(V)])),
        "nan": (np.where(np.arange(len(V))[:, None] == 2, np.nan, V), F),
    }
    for what, (Vb, Fb) in bad.items():
        try:
            call(Vb, Fb)
        except SpharmError:
            continue
        pytest.fail(f"{what}: accepted")


@pytest.mark.parametrize("name", ["neg_cow_pinch_2903", "neg_eight_genus2", "neg_blobby_shuffled",
                                  "neg_blobby_3cc"])
def test_shared_invalid_meshes_are_refused(name, shared_data):
    V, F = load(shared_data, "invalid", name)
    with pytest.raises(SpharmError):
        sp.parameterize(V, F)


def test_good_for_spharm_low_degree(shared_data, mapped):
    """E_a after expansion at degrees 10 and 20 on our map is close to (or better than) the
    Praun-Hoppe map's (the paper's source of maps) on the same surface."""
    V, F, S = mapped("spot_2930")
    Sr, _ = load(shared_data, "spheres", "spot_2930_sphere_praunhoppe")
    Sr = Sr / np.linalg.norm(Sr, axis=1, keepdims=True)
    for L in (10, 20):
        ours = sp.reconstruction_error(V, sp.reconstruct(sp.expand(V, S, L), S))[1]
        ref = sp.reconstruction_error(V, sp.reconstruct(sp.expand(V, Sr, L), Sr))[1]
        assert ours < 1.15 * ref, (L, ours, ref)


@pytest.mark.slow
def test_every_degree_the_points_support_is_fitted_on_a_certified_map(shared_data, mapped):
    """Issue 15: lsf used to refuse degree 53 on spot_2930's certified map (2930 points for
    2916 coefficients) as a "rank-deficient sampling". The Gram matrix there is too
    ill-conditioned for an exact solve; the stable regularised fit must come back instead,
    fit the points at least as well as degree 40 does, and only degree 54 (more coefficients
    than points) is refused, naming the highest degree that works."""
    V, F, S = mapped("spot_2930")
    err40 = sp.reconstruction_error(V, sp.reconstruct(sp.expand(V, S, 40, "lsf"), S))[1]
    for method in ("lsf", "auto"):
        C, info = sp.expand(V, S, 53, method, return_info=True)
        assert np.isfinite(C).all()
        assert info["method"] == "lsf" and info["regularization"] > 0, info
        err53 = sp.reconstruction_error(V, sp.reconstruct(C, S))[1]
        assert err53 < err40, (method, err53, err40)
    with pytest.raises(SpharmError, match="use degree <= 53"):
        sp.expand(V, S, 54, "lsf")
