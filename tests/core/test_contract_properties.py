"""Property tests of the public API boundary (Hypothesis): arrays of any shape, dtype and value,
any option value. The property, for every call: it returns a result that passes its own
certificate (shapes, finiteness, unit vectors, a bijective map, a certified registration), or
it raises SpharmError (MeshError, RegistrationFoldError and Cancelled aside, nothing else:
no TypeError, RuntimeError, MemoryError, crash or bare ValueError)."""
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import spharm_tools.core as sp
from spharm_tools import _native, _validate

SETTINGS = settings(max_examples=60, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])

ICO1 = sp.icosphere(1)
ICO2 = sp.icosphere(2)

# Values of any kind a caller might pass where a number or array is expected.
scalars = st.one_of(
    st.integers(-2**70, 2**70), st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(), st.none(), st.text(max_size=4), st.sampled_from([np.int64(3), np.float32(2.5),
                                                                   np.uint8(7), np.bool_(True)]),
    st.lists(st.integers(0, 3), max_size=3))
dtypes = st.sampled_from([np.float64, np.float32, np.int32, np.int64, np.uint8, np.bool_,
                          np.complex128, np.float16])


def arrays(max_rows=40, cols=None):
    """Arrays of any dtype and (mostly) small shape, values anywhere (NaN, Inf, huge)."""
    shape = st.tuples(st.integers(0, max_rows), st.sampled_from([3, 3, 3, 2, 4])
                      if cols is None else st.just(cols))
    shapes = st.one_of(shape, hnp.array_shapes(min_dims=0, max_dims=3, max_side=5))
    return st.one_of(
        hnp.arrays(np.float64, shape, elements=st.floats(-10, 10)),
        hnp.arrays(dtypes, shapes),
        st.builds(lambda n: np.random.default_rng(n).normal(size=(n % 50, 3)), st.integers(0, 200)),
    )


def contract(call, check):
    """Runs call(); a result must pass check(result); an exception must be a SpharmError."""
    try:
        out = call()
    except (sp.SpharmError, sp.Cancelled):
        return "refused"
    check(out)
    return "ok"


def finite(*arrays_):
    return all(np.all(np.isfinite(a)) for a in arrays_)


def unit_rows(S):
    return np.allclose(np.linalg.norm(S, axis=1), 1, atol=1e-9)


def small(v, limit):
    """Not an integer in [limit, 2^31): sizes the core accepts but that take long to build."""
    return not (isinstance(v, (int, np.integer)) and not isinstance(v, bool) and limit <= v < 2**31)


@SETTINGS
@given(level=scalars.filter(lambda v: small(v, 7)))
def test_icosphere(level):
    def check(out):
        V, F = out
        assert unit_rows(V) and len(F) == 20 * 4 ** int(level) and F.min() >= 0 and F.max() < len(V)
    contract(lambda: sp.icosphere(level), check)


@SETTINGS
@given(nt=scalars.filter(lambda v: small(v, 400)), npp=scalars.filter(lambda v: small(v, 400)))
def test_latlong_grid(nt, npp):
    def check(out):
        V, F = out
        assert unit_rows(V) and len(V) == (int(nt) - 2) * int(npp) + 2
        assert sp.parameterization_quality(V, F, V)["bijective"]
    contract(lambda: sp.latlong_grid(nt, npp), check)


@SETTINGS
@given(L=st.one_of(st.integers(-3, 12), scalars), theta=arrays(20, 1), phi=arrays(20, 1))
def test_sph_harm(L, theta, phi):
    def check(Y):
        n = np.asarray(theta).size
        assert Y.shape == (n, (int(L) + 1) ** 2) and finite(Y)
    contract(lambda: sp.sph_harm(L, theta, phi), check)


expand_options = st.dictionaries(
    st.sampled_from(_validate.option_names(_native.ExpandOptions) + ["bogus"]),
    st.one_of(scalars, st.sampled_from(["auto", "lsf", "irf", "cg"]), st.integers(0, 50)),
    max_size=3)


@SETTINGS
@given(V=arrays(), S=st.one_of(arrays(), st.just(ICO2[0])), L=st.one_of(st.integers(-1, 9), scalars),
       options=expand_options)
def test_expand(V, S, L, options):
    def check(C):
        assert C.shape == ((int(L) + 1) ** 2, 3) and C.dtype == np.complex128 and finite(C)
    if isinstance(S, np.ndarray) and S.shape == ICO2[0].shape and isinstance(V, np.ndarray) and V.shape != S.shape:
        V = np.resize(V, S.shape) if V.size else V
    contract(lambda: sp.expand(V, S, L, **options), check)


@SETTINGS
@given(C=st.one_of(arrays(50), st.builds(lambda L: np.ones(((L + 1) ** 2, 3), complex), st.integers(0, 6))),
       S2=arrays(), degree=st.one_of(st.none(), st.integers(-2, 8), scalars))
def test_reconstruct(C, S2, degree):
    def check(R):
        assert R.shape == (np.asarray(S2).shape[0], 3) and finite(R)
    contract(lambda: sp.reconstruct(C, S2, degree), check)


@SETTINGS
@given(V=arrays(), F=st.one_of(arrays(60), st.just(ICO1[1])))
def test_check_mesh(V, F):
    def check(r):
        assert r["genus"] == 0 and r["euler_characteristic"] == 2 and r["components"] == 1
    contract(lambda: sp.check_mesh(V, F), check)


@SETTINGS
@given(F=st.one_of(arrays(60), st.just(ICO1[1])), A=st.one_of(arrays(), st.just(ICO1[0])),
       B=st.one_of(arrays(), st.just(ICO1[0] * 2)))
def test_distortion_costs(A, B, F):
    def check(c):
        assert all(c[k] >= 1 - 1e-12 for k in ("adc_avg", "adc_worst", "ldc_avg", "ldc_worst"))
        assert c["flipped"] >= 0 and (c["flipped"] == 0) == np.isfinite(c["adc_worst"])
    contract(lambda: sp.distortion_costs(A, B, F), check)


param_options = st.dictionaries(
    st.sampled_from(_validate.option_names(_native.ParameterizeOptions) + ["bogus"]),
    st.one_of(scalars, st.integers(0, 4), st.floats(0.5, 3), st.sampled_from(["equal_area", "low_stretch", "symmetric", "stretch"])),
    max_size=3)


@settings(SETTINGS, max_examples=30)
@given(scale=st.sampled_from([1.0, 1e-3, 1e6, 1e300, -1.0]), stretch=st.floats(0.2, 5),
       options=param_options)
def test_parameterize(scale, stretch, options):
    V = ICO1[0] * [stretch, 1, 1] * scale
    F = ICO1[1]

    def check(S):
        assert sp.parameterization_quality(V, F, S)["bijective"]
    contract(lambda: sp.parameterize(V, F, **options), check)


reg_options = st.dictionaries(
    st.sampled_from(_validate.option_names(_native.RegisterOptions) + ["bogus"]),
    st.one_of(scalars, st.integers(0, 6), st.sampled_from(["bstps", "hstps", "r-bstps", "r-hstps",
                                                           "tangent", "chord", "angles", "fit", "zero"])),
    max_size=3)


@settings(SETTINGS, max_examples=15)
@given(seed=st.integers(0, 10**6), n=st.integers(0, 8), spread=st.floats(0, 1.5), options=reg_options)
def test_register_landmarks(seed, n, spread, options):
    S, F = ICO2
    rng = np.random.default_rng(seed)
    idx = rng.choice(len(S), n, replace=False)
    Q = S[idx] + spread * rng.normal(size=(n, 3))
    Q /= np.maximum(np.linalg.norm(Q, axis=1, keepdims=True), 1e-300)
    options.pop("max_steps", None)  # large step counts are covered (and cancelled) elsewhere
    options.pop("max_level", None)

    def check(r):
        q = sp.parameterization_quality(S, F, r.sphere)
        assert r.certified and q["bijective"] and r.landmark_error < 1e-6
    contract(lambda: sp.register_landmarks(S, F, idx, Q, **options), check)


@SETTINGS
@given(V=arrays(), idx=st.lists(st.integers(-3, 45), max_size=6), scale=scalars)
def test_align_landmarks(V, idx, scale):
    def check(out):
        Vn, T = out
        assert T.shape == (4, 4) and finite(Vn, T)
    A = np.asarray(V)[[i for i in idx if 0 <= i < len(V)]] if np.ndim(V) == 2 and len(V) else V
    contract(lambda: sp.align_landmarks(V, A, A, scale=bool(scale)), check)


def test_the_properties_reach_both_outcomes():
    # Guards against a strategy that only ever produces refusals (a property that cannot fail).
    outcomes = {contract(lambda: sp.icosphere(v), lambda out: None) for v in (2, np.int64(1), 11, "x")}
    assert outcomes == {"ok", "refused"}
    with pytest.raises(AssertionError):
        contract(lambda: sp.icosphere(1), lambda out: (_ for _ in ()).throw(AssertionError()))
