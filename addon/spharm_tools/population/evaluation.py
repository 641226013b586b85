"""How good a correspondence is: the shape model's compactness, generalization and
specificity, point to point (as ShapeWorks' ShapeEvaluation computes them) and point to
surface (so that points sliding along the surface earn nothing).

    shape_model_quality(points, faces, k_max=None) -> dict of (k_max,) arrays

points (n, P, 3): corresponding points of n shapes; faces (M, 3): a triangulation of the
point indices (a study's sampling mesh), so that shape i's points triangulate its surface.
Before anything, the shapes are aligned by similarity Procrustes (shape_model.procrustes)
and each is scaled to unit RMS radius (sqrt(mean_p |x_p - centroid|^2) = 1), so that every
distance is a fraction of the shape's size. The model: PCA of the aligned shapes as 3P
vectors. Index k - 1 of each array is the model with k modes, k = 1..k_max:

  compactness     the cumulative explained variance, sum_{j<=k} lambda_j / sum_j lambda_j
  generalization  leave-one-out: PCA of the other n - 1 shapes; the left-out shape y is
                  reconstructed from k modes, y' = mu + U_k U_k^T (y - mu); the mean over
                  points of |y'_p - y_p|, averaged over the n shapes
  specificity     n_samples random shapes of the k-mode model of all n shapes,
                  mu + U_k b with b_j ~ N(0, lambda_j) (each mode's largest component
                  positive; the draws from numpy's default_rng(seed), one (n_samples, k)
                  standard normal array per k = 1..k_max in turn); each against the training shape
                  nearest in the L2 norm of the 3P vector: the mean over points of
                  |sample_p - nearest_p|, averaged over the samples
  generalization_surface, specificity_surface
                  the same reconstructions and samples, measured by the mean distance of
                  their points to the surface of the left-out shape (generalization) or of
                  the nearest training shape (specificity, the least over the `candidates`
                  shapes nearest in L2): the surface is the shape's points triangulated by
                  faces. A point that slid along the surface is at distance 0 from it.

Lower generalization and specificity, and higher compactness at small k, are better.
Compactness (and both point-to-point measures) reward points that slide: a
miscorrespondence that moves points along the surface lowers the variance without
changing the shape, which is why the point-to-surface measures are the fair comparison
between correspondences.
"""
import numpy as np

from ..errors import SpharmError
from .shape_model import _pca, _points, procrustes
from .synthetic import TriangleSurface

N_SAMPLES = 200
CANDIDATES = 3
K_MAX = 10        # the default k_max: this many modes, at most n - 2 (leave-one-out)


def unit_rms(points):
    """Similarity Procrustes of points (n, P, 3), then each shape centred and scaled to
    unit RMS radius."""
    Y = procrustes(points, "similarity")
    Y = Y - Y.mean(axis=1, keepdims=True)
    return Y / np.sqrt(np.mean(np.sum(Y ** 2, axis=2), axis=1))[:, None, None]


def _model(Z, P):
    """Mean (D,), modes (D, r) and variances (r,) of the rows of Z (m, D = 3P): shape_model._pca
    (unweighted; each mode's largest component positive, so that the random shapes of the
    specificity are reproducible)."""
    mean, modes, variance, _, _ = _pca(Z.reshape(len(Z), P, 3), None, np.ones(P))
    return mean.ravel(), modes.reshape(len(modes), -1).T, variance


def _faces(faces, P):
    F = np.asarray(faces)
    if F.ndim != 2 or F.shape[1] != 3 or not np.issubdtype(F.dtype, np.integer) \
            or len(F) == 0 or F.min() < 0 or F.max() >= P:
        raise SpharmError(f"faces must be an (M, 3) integer array of point indices 0..{P - 1} "
                          f"(the sampling mesh's faces), got shape {F.shape} of {F.dtype}")
    return F


def shape_model_quality(points, faces, k_max=None, *, n_samples=N_SAMPLES, candidates=CANDIDATES,
                        seed=0):
    """Compactness, generalization and specificity of the shape model of points (n, P, 3)
    whose faces (M, 3) triangulate every shape (module docstring). k_max: modes 1..k_max
    (default min(K_MAX, n - 2); at most n - 2, the modes a leave-one-out model has).
    n_samples (N_SAMPLES), seed: the specificity's random shapes; candidates (CANDIDATES):
    nearest training shapes (in L2) whose surfaces specificity_surface measures.
    Returns a dict of (k_max,) float arrays: compactness, generalization, specificity,
    generalization_surface, specificity_surface (index 0: one mode)."""
    X = _points(points, "points")
    n, P, _ = X.shape
    F = _faces(faces, P)
    if n < 3:
        raise SpharmError(f"shape_model_quality needs at least 3 shapes (leave-one-out keeps 2), got {n}")
    if k_max is None:
        k_max = min(K_MAX, n - 2)
    if isinstance(k_max, bool) or not isinstance(k_max, (int, np.integer)) or not 1 <= k_max <= n - 2:
        raise SpharmError(f"k_max must be an integer in 1..{n - 2} (n - 2 for {n} shapes), got {k_max!r}")
    k_max = int(k_max)
    Y = unit_rms(X)
    Z = Y.reshape(n, -1)
    surfaces = [TriangleSurface(y, F) for y in Y]
    mean_dist = lambda A, B: float(np.mean(np.linalg.norm((A - B).reshape(-1, 3), axis=1)))

    mu, U, lam = _model(Z, P)
    total = lam.sum()
    cum = np.cumsum(np.pad(lam, (0, max(0, k_max - len(lam)))))[:k_max]
    compactness = cum / total if total > 0 else np.ones(k_max)

    gen, gen_s = np.zeros(k_max), np.zeros(k_max)
    for i in range(n):
        m, Ui, _ = _model(np.delete(Z, i, axis=0), P)
        b = Ui[:, :k_max].T @ (Z[i] - m)
        for k in range(1, k_max + 1):
            rec = m + Ui[:, :k] @ b[:k]
            gen[k - 1] += mean_dist(rec, Z[i])
            gen_s[k - 1] += float(np.mean(surfaces[i].closest(rec.reshape(P, 3))[2]))
    gen, gen_s = gen / n, gen_s / n

    rng = np.random.default_rng(seed)
    spec, spec_s = np.zeros(k_max), np.zeros(k_max)
    c = min(candidates, n)
    for k in range(1, k_max + 1):
        b = rng.standard_normal((n_samples, k)) * np.sqrt(lam[:k])
        samples = mu + b @ U[:, :k].T
        d2 = ((samples[:, None, :] - Z[None]) ** 2).sum(axis=2)      # (samples, n)
        near = np.argsort(d2, axis=1)[:, :c]
        for s, idx in zip(samples, near):
            spec[k - 1] += mean_dist(s, Z[idx[0]])
            spec_s[k - 1] += min(float(np.mean(surfaces[j].closest(s.reshape(P, 3))[2])) for j in idx)
    spec, spec_s = spec / n_samples, spec_s / n_samples
    return dict(compactness=compactness, generalization=gen, specificity=spec,
                generalization_surface=gen_s, specificity_surface=spec_s)
