"""A study's analyses by name: an `Analyses` is built from a study's point source (an object
giving points(), coefficients(registered=True), table() and sampling) and runs on it the
functions of shape_model.py, inference.py, glm.py, classify.py and mixed.py (those modules
build on shape_model.py and inference.py; this one sits above them all, so each dependency
points one way). A study holds one (Study.analyses) and gives its methods by name, each a
thin delegation made by `delegate`: study.pca(...) is study.analyses.pca(...)."""
import functools

import numpy as np

from ..errors import SpharmError
from ..reconstruction import reconstruct
from . import classify as cl
from . import glm as lm
from . import mixed as mx
from . import streaming as sm
from .inference import N_PERM, TEST_PROCRUSTES, TEST_SHRINKAGE, _table_column, group_test
from .shape_model import (SHAPE_PROCRUSTES, SPACES, ShapePCA, _align, _choice, mean_shape, pca,
                          pca_coefficients)


def _covariate_matrix(table, covariates, n):
    """Covariates named by table columns -> (n, m) float and names; a column that is not
    numeric is coded by indicators of its levels (the first level, sorted, is the base)."""
    if isinstance(covariates, str):
        covariates = (covariates,)
    blocks, names = [], []
    for name in covariates:
        values = _table_column(table, name, n)
        try:
            blocks.append(values.astype(np.float64).reshape(n, 1))
            names.append(name)
        except (TypeError, ValueError):
            levels = sorted(set(values.astype(str).tolist()))
            for level in levels[1:]:
                blocks.append((values.astype(str) == level).astype(np.float64).reshape(n, 1))
                names.append(f"{name}={level}")
    if not blocks:
        return None, ()
    return np.hstack(blocks), tuple(names)


class Analyses:
    """Statistics of a study, read from `source`: an object with ``points()`` (n, P, 3),
    ``coefficients(registered=True)`` (n, (L+1)^2, 3), ``table()`` (dict of (n,) arrays,
    rows in the order of points()) and ``sampling`` ((Vs, Fs): the unit-sphere sampling mesh
    the points are reconstructed on); with ``points_dask()`` (the points as a dask array
    chunked by subjects) mean, pca, group_test and glm also run out of core (streaming.py):
    memory= the budget in bytes (None: streaming.MEMORY_BUDGET), out_of_core= None to go
    out of core when the points exceed it (streaming.out_of_core), True or False to choose;
    the results are the same either way (to rounding), the memory each needs is in
    streaming's docstring. procrustes, shrinkage: the tests' alignment and Hotelling's
    covariance shrinkage where a call gives none (test_procrustes(), test_shrinkage())."""

    def __init__(self, source, procrustes=TEST_PROCRUSTES, shrinkage=TEST_SHRINKAGE):
        self.source = source
        self._procrustes, self._shrinkage = procrustes, shrinkage

    def _streamed(self, out_of_core, memory):
        """The points as a streaming.Points when the statistics run out of core, else None."""
        if out_of_core is False:
            return None
        try:
            X = self.source.points_dask() if hasattr(self.source, "points_dask") else None
        except ImportError:                        # dask is not installed
            X = None
        if X is None:
            if out_of_core:
                raise SpharmError("out-of-core statistics read the points block by block "
                                  "(points_dask, with dask installed); this study has none")
            return None
        if out_of_core or sm.out_of_core(X.shape, memory):
            return sm.Points(X, memory=memory)
        return None

    def mean(self, procrustes=SHAPE_PROCRUSTES, *, memory=None, out_of_core=None):
        """The mean shape (P, 3) on the sampling mesh, after generalised Procrustes."""
        X = self._streamed(out_of_core, memory)
        if X is not None:
            return sm.align(X, procrustes).mean()
        return mean_shape(self.source.points(), procrustes)

    def pca(self, k=None, procrustes=SHAPE_PROCRUSTES, space="points", *, memory=None,
            out_of_core=None, method=None):
        """`ShapePCA` of the study. space="points": on the correspondence points;
        "coefficients": on the registered coefficients (`pca_coefficients`), with mean and
        modes then evaluated on the sampling mesh, modes scaled to unit norm there and
        variance and scores rescaled to match (the complex coefficient mean and modes are
        kept in coefficient_mean and coefficient_modes). Out of core (points only; see
        `Analyses`) by streaming.pca: method "gram", "randomized" or None (its choice), and
        k=None there only when all the modes fit half the budget."""
        _choice(space, SPACES, "space")
        if space == "points":
            X = self._streamed(out_of_core, memory)
            if X is not None:
                return sm.pca(X, k, procrustes, method=method)
            return pca(self.source.points(), k, procrustes)
        res = pca_coefficients(self.source.coefficients(registered=True), k, procrustes)
        Vs = np.asarray(self.source.sampling[0], dtype=np.float64)
        modes = np.stack([reconstruct(M, Vs) for M in res.coefficient_modes])
        norm = np.sqrt((modes ** 2).sum(axis=(1, 2)))
        k_ = len(norm)
        flip = np.sign(modes.reshape(k_, -1)[np.arange(k_),
                                             np.abs(modes.reshape(k_, -1)).argmax(axis=1)])
        flip[flip == 0] = 1.0
        scale = flip / norm
        return ShapePCA(reconstruct(res.coefficient_mean, Vs), modes * scale[:, None, None],
                        res.variance * norm ** 2, res.explained, res.scores / scale,
                        procrustes, "coefficients", None, res.coefficient_mean,
                        res.coefficient_modes * flip[:, None, None])

    def test_procrustes(self):
        """The alignment group_test uses when none is given: TEST_PROCRUSTES, unless the
        analyses were built with another (for points already in one frame)."""
        return self._procrustes

    def test_shrinkage(self):
        """Hotelling's covariance shrinkage group_test uses when none is given:
        TEST_SHRINKAGE, unless the analyses were built with another (for registered
        points)."""
        return self._shrinkage

    def group_test(self, column, a, b, statistic="hotelling", n_perm=N_PERM, covariates=(),
                   seed=0, client=None, *, procrustes=None, shrinkage=None, tfce=False,
                   memory=None, out_of_core=None):
        """`group_test` of groups a and b of the table's `column`, per sampling point;
        covariates name numeric table columns (others are coded by level indicators); for
        statistic="normal_t" the normals are those of the aligned mean on the sampling mesh;
        tfce: TFCE on the sampling mesh (see `group_test`; in memory only).
        procrustes: None for `test_procrustes()`; shrinkage: None for `test_shrinkage()`.
        memory, out_of_core: see `Analyses`."""
        X, table, Z, names, faces, procrustes, shrinkage = self._test_inputs(
            covariates, statistic, tfce, procrustes, shrinkage, memory, out_of_core)
        labels = _table_column(table, column, len(X))
        return group_test(X, labels, a, b, statistic, n_perm, Z, seed, None, client,
                          faces=faces, covariate_names=names, procrustes=procrustes,
                          shrinkage=shrinkage, tfce=tfce)

    def _test_inputs(self, covariates, statistic, tfce, procrustes, shrinkage, memory=None,
                     out_of_core=False):
        """Points (a streaming.Points out of core), table, covariate matrix and names, faces
        (when the test needs them) and the study's alignment and shrinkage where None is
        given."""
        if procrustes is None:
            procrustes = self.test_procrustes()
        if shrinkage is None:
            shrinkage = self.test_shrinkage()
        X = self._streamed(out_of_core, memory)
        X = self.source.points() if X is None else X
        table = self.source.table()
        Z, names = _covariate_matrix(table, covariates, len(X))
        faces = self.source.sampling[1] if statistic == "normal_t" or tfce is not False else None
        return X, table, Z, names, faces, procrustes, shrinkage

    def glm(self, test, covariates=(), statistic="hotelling", n_perm=N_PERM, seed=0,
            tfce=False, client=None, *, procrustes=None, shrinkage=None, memory=None,
            out_of_core=None):
        """The per-point test of the table's column `test` with the covariates regressed
        out: a numeric column by its slope (`glm.glm`), a column of two values by the group
        difference (`group_test` with a = the second value sorted, b = the first, so the
        effect is the same as the slope of the second value's indicator). Other options as
        `group_test`. Returns a `GroupTest`."""
        X, table, Z, names, faces, procrustes, shrinkage = self._test_inputs(
            covariates, statistic, tfce, procrustes, shrinkage, memory, out_of_core)
        x = lm.numeric_column(table, test, len(X))
        if x is None:
            values = lm.levels(table[test])
            if len(values) != 2:
                raise SpharmError(f"column {test!r} is not numeric and holds {len(values)} "
                                  f"values ({', '.join(map(repr, values[:8]))}); glm tests a "
                                  "numeric column or one of two values: compare two of them "
                                  "with group_test(column, a, b)")
            return group_test(X, table[test].astype(str), values[1], values[0], statistic,
                              n_perm, Z, seed, None, client, faces=faces, covariate_names=names,
                              procrustes=procrustes, shrinkage=shrinkage, tfce=tfce)
        return lm.glm(X, x, statistic, n_perm, Z, seed, None, client, faces=faces,
                      covariate_names=names, name=test, procrustes=procrustes,
                      shrinkage=shrinkage, tfce=tfce)

    def classify(self, column, a, b, method="lda", features="points", cv="loo", n_perm=1000,
                 seed=0, *, procrustes=None):
        """Cross-validated classification of groups a and b of the table's `column` from
        shape (`classify.classify`: method "lda", "svm", "svm_rbf" or "logistic"; features
        "points", "coefficients" (registered) or "pca:k"; cv "loo" or k folds), with its
        permutation p-value. The points are aligned by `test_procrustes()` unless
        procrustes is given. Returns a `classify.Classification`."""
        X = _align(self.source.points(),
                   self.test_procrustes() if procrustes is None else procrustes, None)[0]
        table = self.source.table()
        labels = _table_column(table, column, len(X))
        ids = table.get("id")
        if features == "coefficients":
            C = self.source.coefficients(registered=True)
            F = np.concatenate([C.real, C.imag], axis=1)
            return cl.classify(F, labels, a, b, method, features, cv, n_perm, seed, points=X,
                               ids=ids)
        return cl.classify(X, labels, a, b, method, features, cv, n_perm, seed, ids=ids)

    def mixed(self, test, subject="subject", covariates=(), statistic="hotelling",
              n_perm=N_PERM, seed=0, *, procrustes=None):
        """The repeated-measures test (`mixed.mixed`: a random intercept per subject, REML,
        permutations within subjects or between them) of the numeric column `test` (e.g.
        time), the table's rows being scans grouped by the column `subject`; covariates
        and procrustes as `group_test`. Returns a `GroupTest`."""
        X, table, Z, names, faces, procrustes, _ = self._test_inputs(
            covariates, statistic, False, procrustes, 0.0)
        x = lm.numeric_column(table, test, len(X))
        if x is None:
            raise SpharmError(f"column {test!r} is not numeric: the mixed model tests a "
                              "number (time, age at scan)")
        subjects = _table_column(table, subject, len(X))
        return mx.mixed(X, x, subjects, statistic, n_perm, Z, seed, faces=faces,
                        covariate_names=names, name=test, procrustes=procrustes)

    def regress(self, column, at, covariates=(), *, procrustes=None):
        """The fitted shapes (len(at), P, 3) on the sampling mesh at the values `at` of the
        numeric column, the covariates (coded as in `group_test`) held at their means, in
        the study's frame (aligned by `test_procrustes()` unless procrustes is given)."""
        X = self.source.points()
        table = self.source.table()
        x = lm.numeric_column(table, column, len(X))
        if x is None:
            raise SpharmError(f"column {column!r} is not numeric: regress sweeps a number "
                              "(age, a score); for groups see group_test")
        Z, _ = _covariate_matrix(table, covariates, len(X))
        cols = x[:, None] if Z is None else np.column_stack([x, Z])
        bad = ~np.isfinite(cols).all(axis=1)
        if bad.any():
            raise SpharmError(f"{column!r} or the covariates are missing in subject rows "
                              f"{np.flatnonzero(bad)[:10].tolist()}")
        return lm.regress(X, cols, 0, at, self.test_procrustes() if procrustes is None
                          else procrustes)


def delegate(name):
    """The method `name` of `Analyses` as a method of a class holding an Analyses in
    self.analyses (Study): a call of self.analyses.<name> with the same arguments, the
    same signature and docstring (functools.wraps) and the same result."""
    method = getattr(Analyses, name)

    @functools.wraps(method)
    def call(self, *args, **kwargs):
        return getattr(self.analyses, name)(*args, **kwargs)
    return call
