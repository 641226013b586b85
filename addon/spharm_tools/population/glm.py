"""The general linear model per point: shape against a numeric regressor (age, a score, a
dose) with covariates, tested exactly as `inference.group_test` tests a grouping (the same
engine: Freedman-Lane permutations, max-statistic FWE, Benjamini-Hochberg FDR, optional
TFCE), and the fitted shapes at chosen values of a regressor (`regress`).

Model per sampling point p: y_ip = mu_p + x_i beta_p + z_i Gamma_p + e_ip, y the 3-D point
(statistic="hotelling") or its displacement along the mean's normal ("normal_t"), x the
regressor, z the covariates. The effect is beta_p (P, 3), the displacement per unit of x;
the standardised effect is sqrt(beta^T Sigma^-1 beta) per standard deviation of x. A
two-level grouping is the case x = the indicator of one group, which is `group_test`.
"""
import numpy as np

from ..errors import SpharmError
from .inference import (CHUNK_BYTES, N_PERM, TEST_PROCRUSTES, TEST_SHRINKAGE, _check_options,
                        _design, _linear_test, _table_column)
from .shape_model import _align, _points


def glm(X, regressor, statistic="hotelling", n_perm=N_PERM, covariates=None, seed=0,
        normals=None, client=None, *, faces=None, covariate_names=None, name="regressor",
        procrustes=TEST_PROCRUSTES, shrinkage=TEST_SHRINKAGE,
        chunk_bytes=CHUNK_BYTES, tfce=False):
    """Per-point test of the numeric regressor (n,) on the points X (n, P, 3), with
    covariates (None, (n,) or (n, m)) regressed out; options as `inference.group_test`
    (random permutations always: no exact enumeration for a numeric regressor). name: the
    regressor's name in the result. Returns a `inference.GroupTest`."""
    X = _points(X)
    n = X.shape[0]
    _check_options(statistic, procrustes, shrinkage, n_perm)
    x = np.asarray(regressor)
    try:
        x = x.astype(np.float64)
    except (TypeError, ValueError):
        raise SpharmError(f"the regressor {name!r} must be numeric; a grouping is tested with "
                          "group_test (or Study.glm of a column of two values)") from None
    if x.shape != (n,):
        raise SpharmError(f"the regressor {name!r} must hold one number per subject ({n}), "
                          f"got shape {x.shape}")
    bad = ~np.isfinite(x)
    if bad.any():
        raise SpharmError(f"the regressor {name!r} is missing or not finite in subject rows "
                          f"{np.flatnonzero(bad)[:10].tolist()}")
    Zc, names = _design(covariates, n, covariate_names, np.ones(n, bool))
    return _linear_test(X, x, Zc, names, statistic, n_perm, seed, normals, client, faces,
                        procrustes, shrinkage, chunk_bytes, regressor=name, tfce=tfce)


def regress(X, columns, column, at, procrustes=TEST_PROCRUSTES):
    """The fitted shapes (len(at), P, 3) of the least-squares model X ~ 1 + columns (an
    (n, k) matrix whose column `column` is the regressor swept) at the values `at` of that
    regressor, the other columns held at their means. X (n, P, 3) is aligned first."""
    X = _align(_points(X), procrustes, None)[0]
    n, P, _ = X.shape
    D = np.column_stack([np.ones(n), np.asarray(columns, dtype=np.float64).reshape(n, -1)])
    at = np.atleast_1d(np.asarray(at, dtype=np.float64))
    if at.ndim != 1 or not np.isfinite(at).all() or len(at) == 0:
        raise SpharmError(f"at must be one or more finite values, got {at!r}")
    if np.linalg.matrix_rank(D) < D.shape[1]:
        raise SpharmError("the regressor and covariates are collinear (with each other or "
                          "the intercept); drop one")
    B = np.linalg.lstsq(D, X.reshape(n, -1), rcond=None)[0]       # (1 + k, 3P)
    rows = np.tile(D.mean(axis=0), (len(at), 1))
    rows[:, 1 + column] = at
    return (rows @ B).reshape(len(at), P, 3)


def numeric_column(table, column, n):
    """The table's column as (n,) float, or None when it is not numeric."""
    values = _table_column(table, column, n)
    try:
        return values.astype(np.float64)
    except (TypeError, ValueError):
        return None


def levels(values):
    """The distinct values of a column, sorted (as strings)."""
    return sorted(set(np.asarray(values).astype(str).tolist()))
