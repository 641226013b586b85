"""Out-of-core statistics (population/streaming.py) against the in-memory ones
(shape_model.py, inference.py) on a small study read in blocks of 5 subjects and chunks of
23 points."""
import numpy as np
import pytest

import spharm_tools.core as sp
from spharm_tools.errors import SpharmError
from spharm_tools.population import glm as lm, inference, shape_model, streaming as sm
from study_stub import ArrayStudy

da = pytest.importorskip("dask.array")

BLOCK, CHUNK = 5, 23


@pytest.fixture(scope="module")
def cohort():
    """24 subjects of 162 points: a bent ellipsoid with smooth variation, a bump in group
    b, each subject rotated, scaled and moved at random; an age covariate."""
    V, F = (np.asarray(a) for a in sp.icosphere(2))
    rng = np.random.default_rng(7)
    n = 24
    base = V * np.array([2.0, 1.0, 0.7]) + 0.2 * V[:, :1] ** 2
    X = base + 0.05 * rng.normal(size=(n, 1, 3)) * V[None] + 0.01 * rng.normal(size=(n, len(V), 3))
    labels = np.array(["a", "b", "c"] * (n // 3))
    X[labels == "b"] += 0.04 * np.exp(-8 * ((V - V[0]) ** 2).sum(1))[:, None] * V
    age = rng.normal(60, 5, n)
    X += 0.002 * (age - 60)[:, None, None] * V
    R = np.linalg.qr(rng.normal(size=(n, 3, 3)))[0]
    R *= np.linalg.det(R)[:, None, None]
    X = np.einsum("nij,npj->npi", R, X) * rng.uniform(0.9, 1.1, (n, 1, 1)) + rng.normal(size=(n, 1, 3))
    return X, F, labels, age


class CountingStudy(ArrayStudy):
    """A study that gives its points only as a dask array of blocks of BLOCK subjects, and
    counts the blocks read; points() (all subjects at once) fails."""

    def __init__(self, X, table, F=None):
        super().__init__(X, table, F)
        self.reads = 0

    def points(self):
        raise AssertionError("the out-of-core path must not read all points at once")

    def points_dask(self):
        import dask

        def read(i):
            self.reads += 1
            return self._X[i:i + BLOCK]
        P = self._X.shape[1]
        return da.concatenate([da.from_delayed(dask.delayed(read)(i), shape=self._X[i:i + BLOCK].shape,
                                               dtype=np.float64) for i in range(0, len(self._X), BLOCK)])


def streamed(X):
    return sm.Points(da.from_array(X, chunks=(BLOCK, X.shape[1], 3)), point_chunk=CHUNK)


def close(a, b, tol=1e-9):
    np.testing.assert_allclose(a, b, rtol=tol, atol=tol * max(np.abs(b).max(), 1e-300))


@pytest.mark.parametrize("mode", shape_model.PROCRUSTES_MODES)
def test_procrustes_transforms_and_mean(cohort, mode):
    X = cohort[0]
    Y, T = shape_model.procrustes(X, mode, return_transforms=True)
    A = sm.align(streamed(X), mode)
    close(A.mean(), Y.mean(axis=0))
    if mode == "none":
        assert A.transforms is None
    else:
        for key in T:
            close(A.transforms[key], T[key])
    chunks = list(A.chunks())
    assert len(chunks) == -(-X.shape[1] // CHUNK)
    close(np.concatenate([c for _, _, c in chunks], axis=1), Y)
    close(np.concatenate([b for _, b in A.blocks()]), Y)


@pytest.mark.parametrize("method,tol", [("gram", 1e-9),
                                        pytest.param("randomized", 1e-7, marks=pytest.mark.slow)])  # 2-3 s
@pytest.mark.parametrize("mode", ["similarity", "rigid"])
def test_pca(cohort, method, tol, mode):
    X = cohort[0]
    w = np.random.default_rng(1).uniform(0.5, 1.5, X.shape[1])
    for weights in (None, w):
        ref = shape_model.pca(X, 6, mode, weights=weights)
        res = sm.pca(streamed(X), 6, mode, weights=weights, method=method)
        assert res.procrustes == mode and res.space == "points"
        close(res.mean, ref.mean)
        close(res.variance, ref.variance, tol)
        close(res.explained, ref.explained, tol)
        close(np.abs(res.scores), np.abs(ref.scores), tol)
        sign = np.sign((res.modes * ref.modes).sum(axis=(1, 2)))
        close(res.modes * sign[:, None, None], ref.modes, tol)


@pytest.mark.slow  # a pipeline study or many passes: the full suite runs it
def test_pca_all_modes_and_method_choice(cohort):
    X = cohort[0]
    ref = shape_model.pca(X)
    res = sm.pca(streamed(X))                       # k=None: all n - 1, Gram (it fits)
    close(res.variance[:10], ref.variance[:10])
    assert len(res.variance) == len(X) - 1
    n, P, _ = X.shape
    small = sm.gram_bytes(n, P, 3) * 2 - 1          # half of it is less than the Gram's
    res = sm.pca(sm.Points(X, memory=small, point_chunk=CHUNK), 3)   # randomised
    close(res.variance, ref.variance[:3], 1e-7)
    with pytest.raises(SpharmError, match="all 23 modes.*pass k"):
        sm.pca(sm.Points(X, memory=small, point_chunk=CHUNK))
    with pytest.raises(SpharmError, match="method"):
        sm.pca(streamed(X), 3, method="lanczos")
    with pytest.raises(SpharmError, match="did not converge in 2 passes"):
        sm.pca(streamed(X), 10, method="randomized", max_iter=2)


FIELDS = ("statistic", "p", "p_fwe", "p_fdr", "effect", "effect_size", "max_null")


def same_test(res, ref):
    for f in FIELDS:
        close(getattr(res, f), getattr(ref, f))
    assert (res.n_perm, res.exact, res.dof, res.covariates) == (ref.n_perm, ref.exact, ref.dof,
                                                                 ref.covariates)


@pytest.mark.parametrize("options", [
    dict(statistic="hotelling", covariates="age"),
    dict(statistic="hotelling", covariates="age", procrustes="similarity", shrinkage=0.1),
    dict(statistic="normal_t", faces=True),
    pytest.param(dict(statistic="hotelling", procrustes="none", n_perm=20000),  # exact: C(16, 8) = 12870
                 marks=pytest.mark.slow),  # 2.5 s
])
def test_group_test(cohort, options):
    X, F, labels, age = cohort
    kw = dict(options)
    kw["covariates"] = age if kw.get("covariates") else None
    kw["faces"] = F if kw.get("faces") else None
    kw.setdefault("n_perm", 400)
    ref = inference.group_test(X, labels, "a", "b", seed=3, **kw)
    res = inference.group_test(streamed(X), labels, "a", "b", seed=3, **kw)
    same_test(res, ref)
    assert ref.exact == (kw["n_perm"] == 20000)
    if kw["statistic"] == "normal_t":
        close(res.normals, ref.normals)


def test_glm(cohort):
    X, _, _, age = cohort
    ref = lm.glm(X, age, n_perm=300, seed=2, name="age")
    same_test(lm.glm(streamed(X), age, n_perm=300, seed=2, name="age"), ref)


@pytest.mark.slow  # a pipeline study or many passes: the full suite runs it
def test_study_goes_out_of_core_and_reads_the_store_once(cohort):
    X, F, labels, age = cohort
    table = {"group": labels, "age": age, "id": np.arange(len(X)).astype(str)}
    memory = ArrayStudy(X, table, F)
    study = CountingStudy(X, table, F)
    blocks = -(-len(X) // BLOCK)
    # on request, and by the budget (a budget below the points' size)
    res = study.pca(5, out_of_core=True)
    assert study.reads == blocks                  # one pass; the others read the copy
    close(res.variance, memory.pca(5).variance)
    close(study.pca(5, memory=200_000).variance, memory.pca(5).variance)
    close(study.mean(out_of_core=True), memory.mean())
    study.reads = 0
    res = study.group_test("group", "a", "b", n_perm=300, covariates=("age",), memory=200_000)
    assert study.reads == blocks
    same_test(res, memory.group_test("group", "a", "b", n_perm=300, covariates=("age",)))
    same_test(study.glm("age", statistic="normal_t", n_perm=200, out_of_core=True),
              memory.glm("age", statistic="normal_t", n_perm=200))
    # the default budget keeps this study in memory (points() is then read)
    with pytest.raises(AssertionError, match="all points at once"):
        study.pca(5)
    assert not sm.out_of_core(X.shape) and sm.out_of_core(X.shape, memory=200_000)
    with pytest.raises(SpharmError, match="TFCE.*out of core"):
        study.group_test("group", "a", "b", tfce=True, out_of_core=True)
    with pytest.raises(SpharmError, match="points_dask"):
        memory.pca(3, out_of_core=True)


def test_point_chunks_fit_the_budget():
    for n, P, memory in ((20000, 10242, sm.MEMORY_BUDGET), (2000, 642, 1 << 20), (10, 5, 1 << 40)):
        p = sm.chunk_points(n, P, memory)
        fits = lambda p: (sm.CHUNK_COPIES * 24 * n * p <= memory // 2
                          and inference.CHUNK_BYTES * p <= P * (memory // 4))
        assert 1 <= p <= P
        assert p == 1 or fits(p)
        assert p == P or not fits(p + 1)


def test_bad_blocks_are_reported_with_their_rows(cohort):
    X = cohort[0].copy()
    X[13, 4, 1] = np.nan
    with pytest.raises(SpharmError, match=r"subject rows \[13\]"):
        sm.align(streamed(X), "rigid")
    with pytest.raises(SpharmError, match="memory"):
        sm.Points(X, memory=0)


def test_group_test_on_a_client(cohort):
    distributed = pytest.importorskip("distributed")
    X, _, labels, age = cohort
    ref = inference.group_test(X, labels, "a", "b", n_perm=200, covariates=age, seed=9)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        res = inference.group_test(streamed(X), labels, "a", "b", n_perm=200, covariates=age,
                                   seed=9, client=client)
    same_test(res, ref)


@pytest.mark.slow  # a pipeline study or many passes: the full suite runs it
def test_a_study_from_the_pipeline_out_of_core(tmp_path):
    """Study.points_dask of a real store (the pipeline's): the statistics out of core equal
    those in memory, and the copy is removed with its Points."""
    import gc
    from tiny_cohort import SETTINGS, make
    cohort = make(tmp_path / "cohort", 10)
    sp.run_cohort(cohort.manifest, tmp_path / "study", workers=0, progress=False, **SETTINGS)
    study = sp.Study(tmp_path / "study")
    small = 300_000                                   # blocks of a few subjects, chunks of a few points
    close(study.pca(4, out_of_core=True, memory=small).variance, study.pca(4).variance)
    for statistic in inference.STATISTICS:
        same_test(study.group_test("group", "a", "b", statistic, n_perm=200, covariates=("age",),
                                   out_of_core=True, memory=small),
                  study.group_test("group", "a", "b", statistic, n_perm=200, covariates=("age",)))
    X = sm.Points(study.points_dask(), scratch=tmp_path, memory=small)
    sm.align(X, "rigid")
    assert len(list(tmp_path.glob("spharm-points-*"))) == 1
    del X
    gc.collect()
    assert not list(tmp_path.glob("spharm-points-*"))
