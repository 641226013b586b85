"""Classification of two groups from shape, with scikit-learn's classifiers, cross-
validation and permutation test (no classifier of our own).

Features ("points": the correspondence points, 3P numbers; "coefficients": the registered
SPHARM coefficients' real and imaginary parts; "pca:k": the first k principal components
of the points, fitted inside each training fold). Methods:
  * "lda": Fisher's linear discriminant with Ledoit-Wolf shrinkage of the covariance
    (sklearn LinearDiscriminantAnalysis, solver "lsqr", shrinkage "auto"), after a PCA of
    the training fold that keeps all its components (a rotation onto the span of the
    training data: with far more numbers than subjects the covariance could not be
    inverted, or even stored, in feature space); with "pca:k", after that PCA;
  * "svm": a linear support vector machine (sklearn SVC, kernel "linear"), its C tuned by
    an inner stratified cross-validation on each training fold (nested);
  * "svm_rbf": SVC with a Gaussian kernel, C and gamma tuned the same way;
  * "logistic": L2-penalised logistic regression, C tuned the same way.
Cross-validation: cv="loo" (leave one out) or an integer k (stratified k-fold, shuffled by
seed). The accuracy is that of the out-of-fold predictions; its p-value is the permutation
test of sklearn.model_selection.permutation_test_score (labels permuted n_perm times, the
whole cross-validation rerun, p = (1 + #{accuracy >= observed}) / (1 + n_perm)). The
per-subject scores are the out-of-fold decision values (positive: group a). The direction
of a linear method is its weight vector on the points (unit norm, (P, 3)) fitted on all
subjects, and direction_sd the standard deviation of the subjects' projections on it.
"""
from dataclasses import dataclass, field

import numpy as np

from ..errors import SpharmError

METHODS = ("lda", "svm", "svm_rbf", "logistic")
LINEAR = ("lda", "svm", "logistic")
N_PERM = 1000
INNER_FOLDS = 3                       # the nested cross-validation's folds
C_GRID = (0.01, 0.1, 1.0, 10.0, 100.0)
GAMMA_GRID = ("scale", 0.1, 1.0)      # multiples of 1 / (n_features var) after scaling


@dataclass(frozen=True)
class Classification:
    """Result of `classify`: accuracy (out-of-fold), p_value (permutation), scores (n,)
    out-of-fold decision values (positive: group a), predicted (n,) labels, direction (P, 3)
    unit norm or None (non-linear method), direction_sd, null (n_perm,) the permuted
    accuracies; settings method, features, cv, a, b, n_a, n_b, n_perm, seed; ids (n,) the
    subjects classified, in the order of scores."""
    accuracy: float
    p_value: float
    scores: np.ndarray
    predicted: np.ndarray
    direction: np.ndarray
    direction_sd: float
    null: np.ndarray = field(repr=False)
    method: str = "lda"
    features: str = "points"
    cv: object = "loo"
    a: object = None
    b: object = None
    n_a: int = 0
    n_b: int = 0
    n_perm: int = 0
    seed: int = 0
    ids: np.ndarray = field(default=None, repr=False)

    @property
    def chance(self):
        """The accuracy of always answering the larger group."""
        return max(self.n_a, self.n_b) / (self.n_a + self.n_b)


def _sklearn():
    try:
        import sklearn  # noqa: F401
    except ImportError:
        raise SpharmError("classification needs scikit-learn: pip install 'scikit-learn>=1.3' "
                          "(for Debian's Blender: bash scripts/install_deps.sh)") from None


def _pca_k(features):
    if features in ("points", "coefficients"):
        return None
    if isinstance(features, str) and features.startswith("pca:"):
        try:
            k = int(features[4:])
        except ValueError:
            k = 0
        if k >= 1:
            return k
    raise SpharmError(f"features must be 'points', 'coefficients' or 'pca:k' (k >= 1), "
                      f"got {features!r}")


def _splitter(cv, seed, y):
    from sklearn.model_selection import LeaveOneOut, StratifiedKFold

    if cv == "loo":
        return LeaveOneOut()
    if isinstance(cv, (int, np.integer)) and not isinstance(cv, bool) and cv >= 2:
        smallest = int(np.bincount(y).min())
        if cv > smallest:
            raise SpharmError(f"{cv}-fold cross-validation needs at least {cv} subjects in "
                              f"each group, the smaller has {smallest}; use fewer folds or "
                              "cv='loo'")
        return StratifiedKFold(int(cv), shuffle=True, random_state=seed)
    raise SpharmError(f"cv must be 'loo' or a number of folds (>= 2), got {cv!r}")


def estimator(method, k, n_train, seed, n_features):
    """The scikit-learn estimator of a method (module docstring); k: PCA components or
    None; n_train: the subjects of the smallest training fold (LDA's PCA keeps the span of
    the training data, n_train - 1 components, when there are at least as many features)."""
    from sklearn.decomposition import PCA
    from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
    from sklearn.linear_model import LogisticRegression
    from sklearn.model_selection import GridSearchCV, StratifiedKFold
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler
    from sklearn.svm import SVC

    inner = StratifiedKFold(INNER_FOLDS, shuffle=True, random_state=seed)
    steps = [PCA(n_components=k)] if k is not None else []
    if method == "lda":
        if k is None and n_features >= n_train:
            steps = [PCA(n_components=n_train - 1)]
        return make_pipeline(*steps, LinearDiscriminantAnalysis(solver="lsqr", shrinkage="auto"))
    if method == "svm":
        model = GridSearchCV(SVC(kernel="linear"), {"C": list(C_GRID)}, cv=inner)
    elif method == "svm_rbf":
        model = GridSearchCV(SVC(kernel="rbf"), {"C": list(C_GRID), "gamma": list(GAMMA_GRID)},
                             cv=inner)
        steps.append(StandardScaler())
    else:
        model = GridSearchCV(LogisticRegression(max_iter=5000), {"C": list(C_GRID)}, cv=inner)
    return make_pipeline(*steps, model)


def _weights(fitted):
    """The linear weight vector (n_features,) of a fitted pipeline (positive: class 1)."""
    steps = [s for _, s in fitted.steps]
    last = steps[-1]
    w = (last.best_estimator_ if hasattr(last, "best_estimator_") else last).coef_[0]
    for s in reversed(steps[:-1]):            # PCA: back to feature space
        w = w @ s.components_
    return np.asarray(w, dtype=np.float64)


def classify(F, labels, a, b, method="lda", features="points", cv="loo", n_perm=N_PERM,
             seed=0, *, points=None, ids=None):
    """Cross-validated two-group classification of the feature rows F (n, ...) (module
    docstring). labels (n,); a, b the groups (others left out); features names what F is
    ("pca:k" fits k components inside each fold). points (n, P, 3): the subjects' points
    when F are not the points themselves (coefficients): the direction is then the points'
    least-squares map onto the decision values of the model fitted on all subjects.
    Returns a `Classification`."""
    _sklearn()
    from sklearn.model_selection import cross_val_predict, permutation_test_score

    if method not in METHODS:
        raise SpharmError(f"method must be one of {', '.join(map(repr, METHODS))}, got {method!r}")
    k = _pca_k(features)
    if not isinstance(n_perm, (int, np.integer)) or isinstance(n_perm, bool) or n_perm < 0:
        raise SpharmError(f"n_perm must be a non-negative integer, got {n_perm!r}")
    labels = np.asarray(labels).astype(str)
    F = np.asarray(F)
    if len(labels) != len(F):
        raise SpharmError(f"labels ({len(labels)}) and features ({len(F)}) differ in subjects")
    if str(a) == str(b):
        raise SpharmError(f"groups a and b must differ, both are {a!r}")
    keep = (labels == str(a)) | (labels == str(b))
    y = (labels[keep] == str(a)).astype(int)
    n_a, n_b = int(y.sum()), int(len(y) - y.sum())
    if min(n_a, n_b) < 2:
        raise SpharmError(f"classification needs at least 2 subjects in each group; "
                          f"{a!r} has {n_a}, {b!r} has {n_b} (values present: "
                          f"{', '.join(sorted(set(labels.tolist())))})")
    Xf = F[keep].reshape(int(keep.sum()), -1).astype(np.float64)
    if not np.isfinite(Xf).all():
        raise SpharmError("the features hold non-finite numbers")
    splitter = _splitter(cv, seed, y)
    train = [tr for tr, _ in splitter.split(Xf, y)]
    n_train = min(len(tr) for tr in train)
    if k is not None and k >= n_train:
        raise SpharmError(f"features {features!r}: a training fold holds {n_train} subjects, "
                          f"so at most {n_train - 1} components")
    if method != "lda" and min(np.bincount(y[tr]).min() for tr in train) < INNER_FOLDS:
        raise SpharmError(f"method {method!r} tunes its parameters by {INNER_FOLDS}-fold "
                          f"cross-validation inside each training fold, which needs at least "
                          f"{INNER_FOLDS} subjects of each group there; use method='lda'")
    est = estimator(method, k, n_train, seed, Xf.shape[1])
    scores = cross_val_predict(est, Xf, y, cv=splitter, method="decision_function")
    predicted = (scores > 0).astype(int)
    accuracy = float((predicted == y).mean())
    if n_perm:
        _, null, p_value = permutation_test_score(est, Xf, y, cv=splitter, n_permutations=n_perm,
                                                  random_state=seed, scoring="accuracy")
    else:
        null, p_value = np.zeros(0), float("nan")
    direction, sd = None, float("nan")
    if method in LINEAR:
        fitted = estimator(method, k, len(y), seed, Xf.shape[1]).fit(Xf, y)
        w = _weights(fitted)
        if points is None:
            W = w.reshape(-1, 3)
            Pts = Xf.reshape(len(y), -1, 3)
        else:
            # F are not the points: the points' direction that moves the decision value
            # the most, the least-squares map from the centred points to the decision values.
            Pts = np.asarray(points, dtype=np.float64)[keep]
            Dc = (Pts - Pts.mean(0)).reshape(len(y), -1)
            W = np.linalg.lstsq(Dc, (Xf - Xf.mean(0)) @ w, rcond=None)[0].reshape(-1, 3)
        norm = np.linalg.norm(W)
        direction = W / norm if norm > 0 else W
        sd = float(np.std(np.tensordot(Pts, direction, axes=([1, 2], [0, 1])), ddof=1))
    classes = np.where(predicted == 1, str(a), str(b))
    return Classification(accuracy, float(p_value), scores, classes, direction, sd,
                          np.asarray(null), method, str(features), cv, a, b, n_a, n_b,
                          int(n_perm), seed, None if ids is None else np.asarray(ids)[keep])
