"""Out-of-core statistics (issue 25): generalised Procrustes and PCA of shape_model.py and
the permutation tests of inference.py on points read a block at a time, never all at once,
with the same results (to rounding) as the in-memory functions.

    X = Points(study.points_dask())          # or Points(array); study.pca(..., memory=)
    aligned = align(X, "similarity")         # aligned.transforms, aligned.mean()
    res = pca(X, k=20)                       # a shape_model.ShapePCA
    test = inference.group_test(X, labels, "a", "b", covariates=age)   # (or glm.glm)

`Points` wraps a dask array (n, P, 3) chunked by subjects (Study.points_dask) or an array.
The first pass over it reads the source once, block by block (the next block is read while
this one is used), and copies it into a temporary zarr array (uncompressed, in scratch=, by
default the system's temporary folder; removed with the Points) chunked by subject blocks
and by point chunks, so that every later pass, by subjects (Procrustes, randomised PCA) or by
points (the tests, Gram PCA), reads only that copy (without it each point chunk would cost
a pass of the store; the passes' costs: bench/results/streaming.md).

  * Procrustes (`align`): shape_model._gpa's algorithm, initialisation and stopping
    rule, one pass per iteration (the first also the copy), one more for the final
    rotations; keeps per subject the transform (rotation, scale, translation), applied to
    each block or point chunk as it is read.
  * PCA (`pca`): method "gram", exact: the n x n Gram matrix D D^T accumulated over point
    chunks (syrk), its k leading eigenpairs in place (scipy's syevr), the modes U^T D / S a
    second pass over point chunks; or "randomized": block subspace iteration on D^T D over
    subject blocks, one pass an iteration, l = k + max(k, OVERSAMPLE) vectors, until every
    kept Ritz pair's residual |D^T u - s v| is below tol s_1 (a SpharmError after max_iter
    passes: modes in a flat part of the spectrum do not separate). The default
    (method=None) is "gram" when gram_bytes fits half the budget, else "randomized".
    Gram's cost grows as n^2 P + n^3 and its matrix as n^2, so for tens of thousands of
    subjects the default budget takes the randomised method (compute per pass 4 n 3P l
    flops plus one read of the copy); the methods measured: bench/results/streaming.md.
  * Tests (inference.group_test, glm.glm with a Points): inference._linear_test itself,
    two passes over point chunks; all arithmetic is per point but the whitening's floor
    (the first pass's largest eigenvalue) and the maxima over the surface (combined by max
    over the chunks); every chunk is scored by the same relabelings (the same SeedSequence
    specs, drawn again per chunk), so p, p_fwe, statistic and effect equal the in-memory
    test's. TFCE (whole-surface per relabeling) is refused out of core.

Memory (bytes of arrays allocated; n subjects, P points, B_source subjects per block of
the source (Study: points_dask's 256), B subjects per block read, p points per chunk,
k modes, l as above):
  the source's blocks (first pass)      3 * 24 B_source P (the one in use, the one read
                                        ahead and its pieces as Study._stack joins them)
  blocks (Procrustes, randomised PCA)   BLOCK_COPIES * 24 B P <= memory / 2, with B
                                        from `chunk_subjects` (at most B_source)
  point chunks (tests, Gram PCA)        CHUNK_COPIES * 24 n p <= memory / 2, and a
                                        permutation task's temporaries CHUNK_BYTES p / P
                                        <= memory / 4, p from `chunk_points`
  Gram PCA, besides                     gram_bytes = 8 n^2 + 8 (n + 3P) k <= memory / 2
  randomised PCA, besides               8 l (n + 9 P) (Q, D^T Y, Y, the Ritz vectors)
  per subject and per point             13 x 8 n (transforms), about 100 x 8 P (results)
so that the statistics hold about memory (the budget: memory=, MEMORY_BUDGET by default)
plus the source's blocks and the results (the modes: 24 k P). The process' resident size
adds the interpreter and packages and what the allocator keeps (glibc keeps freed blocks
below 32 MB in its heaps); the peaks measured: bench/results/streaming.md.
The copy needs 24 n P bytes of disk in scratch (4.9 GB for 20,000 x 10,242); a process
killed by a signal leaves it there (a folder spharm-points-*).
`out_of_core` says when a study's statistics run here: when IN_MEMORY_COPIES times its
points exceed the budget.
"""
import shutil
import tempfile
import weakref
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from ..errors import SpharmError
from ..rigid import kabsch
from .inference import CHUNK_BYTES
from .shape_model import (PROCRUSTES_MODES, PointSource, SHAPE_PROCRUSTES, ShapePCA, _centred,
                          _choice, _frame, _gram_svd, _pca_k, _pca_result, _points, _right_vectors,
                          _rotated_sum, _settled, _weights)

MEMORY_BUDGET = 2 << 30
# Copies of a block or a point chunk alive at once (the one read ahead, the raw and aligned
# points, residuals and their whitened, contiguous forms; the peaks they give are measured
# in the module docstring).
BLOCK_COPIES = 6
CHUNK_COPIES = 8
# The in-memory functions' peak over the points' size (points, aligned, centred or residual
# and whitened copies, temporaries; measured: bench/results/streaming.md).
IN_MEMORY_COPIES = 8
OVERSAMPLE = 10
RANDOMIZED_TOL = 1e-10
RANDOMIZED_MAX_ITER = 100
METHODS = ("gram", "randomized")


def out_of_core(shape, memory=None):
    """Whether points of shape (n, P, 3) go out of core under the budget memory (bytes,
    None: MEMORY_BUDGET): when IN_MEMORY_COPIES times their float64 size exceeds it."""
    n, P = shape[0], shape[1]
    return IN_MEMORY_COPIES * 24 * n * P > _budget(memory)


def _budget(memory):
    memory = MEMORY_BUDGET if memory is None else memory
    if isinstance(memory, bool) or not isinstance(memory, (int, np.integer)) or memory < 1:
        raise SpharmError(f"memory must be a positive number of bytes, got {memory!r}")
    return int(memory)


def chunk_points(n, P, memory=None):
    """Points per chunk for n subjects: CHUNK_COPIES chunks in half the budget, and a
    permutation task's temporaries on a chunk (inference.CHUNK_BYTES for all P points) in
    a quarter (at least 1 point)."""
    memory = _budget(memory)
    return int(max(1, min(P, memory // 2 // (CHUNK_COPIES * 24 * max(n, 1)),
                          P * (memory // 4) // CHUNK_BYTES)))


def chunk_subjects(P, memory=None):
    """Subjects per block of P points: BLOCK_COPIES blocks in half the budget (at least 1)."""
    return int(max(1, _budget(memory) // 2 // (BLOCK_COPIES * 24 * P)))


def gram_bytes(n, P, k):
    """The Gram PCA's memory besides its point chunk: G (n x n) and U, the modes."""
    return 8 * (n * n + (n + 3 * P) * k)


def _prefetched(reads):
    """The results of the zero-argument callables `reads`, in order, each read while the
    one before is used (one thread: at most two results alive)."""
    reads = iter(reads)
    first = next(reads, None)
    if first is None:
        return
    with ThreadPoolExecutor(1) as pool:
        ahead = pool.submit(first)
        for read in reads:
            current, ahead = ahead.result(), pool.submit(read)
            yield current
        yield ahead.result()


class Points(PointSource):
    """Corresponding points (n, P, 3) read out of core (module docstring): X a dask array
    chunked by subjects (Study.points_dask()) or an array (then blocks of about
    64 MB). rows: the subjects used (indices into X, increasing; None: all). memory: the
    budget (bytes) that sets the point chunk (unless point_chunk is given). scratch: the
    folder of the temporary copy (None: the system's). reads counts the source blocks read.
    """
    resident = False

    def __init__(self, X, *, rows=None, memory=None, point_chunk=None, scratch=None):
        import dask.array as da  # dask is optional: only out-of-core statistics need it
        if not isinstance(X, da.Array):
            X = np.asarray(X)
            if X.ndim == 3:
                X = da.from_array(X, chunks=(max(1, (64 << 20) // max(1, 24 * X.shape[1])),
                                             X.shape[1], 3))
        if X.ndim != 3 or X.shape[2] != 3:
            raise SpharmError(f"points must be (n subjects, P points, 3), got shape {X.shape}")
        self._X = da.rechunk(X, (X.chunks[0], X.shape[1], 3)) if len(X.chunks[1]) > 1 else X
        self._rows = np.arange(X.shape[0]) if rows is None else np.asarray(rows, dtype=np.intp)
        n, P = len(self._rows), X.shape[1]
        if n < 1 or P < 1:
            raise SpharmError(f"the points hold no subjects or no points (shape {(n, P, 3)})")
        self.shape = (n, P, 3)
        self.memory = _budget(memory)
        self.point_chunk = int(point_chunk) if point_chunk else chunk_points(n, P, self.memory)
        self._scratch = scratch
        self._copy = None
        self._complete = False
        self.reads = 0

    def subset(self, keep):
        return Points(self._X, rows=self._rows[np.asarray(keep, dtype=bool)],
                      memory=self.memory, point_chunk=self.point_chunk, scratch=self._scratch)

    def aligned(self, procrustes, weights=None):
        return align(self, procrustes, weights=weights)

    def _read(self, s, e, sel):
        self.reads += 1
        Y = self._X[s:e].compute(scheduler="synchronous")
        return Y if len(sel) == e - s else Y[sel - s]

    def _source_blocks(self):
        """(i, subjects i.. of the used rows) per source block holding any, checked."""
        edges = np.cumsum((0,) + self._X.chunks[0])
        spans = [(s, e, self._rows[(self._rows >= s) & (self._rows < e)])
                 for s, e in zip(edges[:-1], edges[1:])]
        spans = [span for span in spans if len(span[2])]
        i = 0
        for (s, e, sel), Y in zip(spans, _prefetched(
                [lambda s=s, e=e, sel=sel: self._read(s, e, sel) for s, e, sel in spans])):
            yield i, _points(Y, "points", offset=i)
            i += len(sel)

    def _open_copy(self):
        import zarr  # zarr is optional (studies only)
        n, P, _ = self.shape
        folder = tempfile.mkdtemp(prefix="spharm-points-", dir=self._scratch)
        weakref.finalize(self, shutil.rmtree, folder, True)
        need = 24 * n * P
        free = shutil.disk_usage(folder).free
        if free < need:
            raise SpharmError(f"the out-of-core copy of the points needs {need / 2**30:.1f} GiB "
                              f"in {folder}, which has {free / 2**30:.1f} GiB free: pass "
                              "scratch= a folder on a larger disk")
        block = max(1, min(n, self._X.chunks[0][0], chunk_subjects(P, self.memory)))
        self._copy = zarr.create_array(store=f"{folder}/points.zarr", shape=self.shape,
                                       chunks=(block, self.point_chunk, 3), dtype="float64",
                                       compressors=None, fill_value=0.0)

    def blocks(self):
        """(i, points (B, P, 3) of subjects i..i+B), over all subjects in order: from the
        source (into the copy) the first time, from the copy after; B: chunk_subjects, at
        most the source's blocks."""
        if self._complete:
            B, n = self._copy.chunks[0], self.shape[0]
            starts = range(0, n, B)
            yield from zip(starts, _prefetched(
                [lambda i=i: self._copy[i:i + B] for i in starts]))
            return
        self._open_copy()
        B = self._copy.chunks[0]
        for i, Y in self._source_blocks():
            for j in range(0, len(Y), B):
                self._copy[i + j:i + j + len(Y[j:j + B])] = Y[j:j + B]
                yield i + j, Y[j:j + B]
        self._complete = True

    def point_chunks(self):
        """(a, b, points (n, b - a, 3) of points a..b) over all points, from the copy."""
        if not self._complete:
            for _ in self.blocks():
                pass
        P, p = self.shape[1], self.point_chunk
        starts = range(0, P, p)
        yield from ((a, min(P, a + p), Xc) for a, Xc in zip(starts, _prefetched(
            [lambda a=a: self._copy[:, a:a + p] for a in starts])))


class Aligned(PointSource):
    """Points after generalised Procrustes: the source `points`, the transforms (rotation
    (n, 3, 3), scale (n,), translation (n, 3); None for mode "none"), applied to each
    block or chunk read, aligned = scale R x + translation; mean() the aligned mean."""
    resident = False

    def __init__(self, points, transforms, mean, procrustes):
        self.points, self.transforms, self._mean = points, transforms, mean
        self.shape, self.procrustes = points.shape, procrustes

    def mean(self):
        return self._mean

    def _apply(self, Y, rows):
        if self.transforms is None:
            return Y
        T = self.transforms
        A = T["scale"][rows, None, None] * np.swapaxes(T["rotation"][rows], 1, 2)
        return np.matmul(Y, A) + T["translation"][rows, None, :]

    def blocks(self):
        for i, Y in self.points.blocks():
            yield i, self._apply(Y, slice(i, i + len(Y)))

    def chunks(self):
        for a, b, Xc in self.points.point_chunks():
            yield a, b, self._apply(Xc, slice(None))


def _source(points):
    if isinstance(points, (Points, Aligned)):
        return points
    return Points(points)


def align(points, mode=SHAPE_PROCRUSTES, *, weights=None, tol=1e-12, max_iter=100):
    """Generalised Procrustes of `points` (a Points, or what Points takes) by shape_model's
    algorithm (see shape_model.procrustes: the same initialisation, stopping rule and frame),
    one pass over subject blocks per iteration. Returns an `Aligned` (its transforms and
    mean; chunks() and blocks() give the aligned points)."""
    X = _source(points)
    _choice(mode, PROCRUSTES_MODES, "procrustes")
    n, P, _ = X.shape
    w = _weights(weights, P)
    w = np.ones(P) if w is None else w
    tau = np.ones(P)
    raw = np.zeros((P, 3))
    if mode == "none":
        for _, Y in X.blocks():
            raw += Y.sum(axis=0)
        return Aligned(X, None, raw / n, mode)
    t, size, scale = np.empty((n, 3)), np.empty(n), np.empty(n)
    mean = None
    for it in range(max_iter):
        total = np.zeros((P, 3))
        for i, Y in X.blocks():
            tb, sb, cb, Yc = _centred(Y, mode, w, tau, i)
            if it == 0:
                t[i:i + len(Y)], size[i:i + len(Y)], scale[i:i + len(Y)] = tb, sb, cb
                raw += Y.sum(axis=0)
                mean = Yc[0] if mean is None else mean
            total += _rotated_sum(Yc, mean, w)
        new = total / n
        settled = _settled(new, mean, w, tol)
        mean = new
        if settled:
            break
    R, aligned = np.empty((n, 3, 3)), np.zeros((P, 3))
    for i, Y in X.blocks():
        Yc = _centred(Y, mode, w, tau, i)[3]
        R[i:i + len(Y)] = kabsch(Yc, mean, w)
        aligned += np.matmul(Yc, R[i:i + len(Y)]).sum(axis=0)
    _, _, transforms, mean = _frame(R, aligned / n, raw / n, t, scale, size, mode, w, tau)
    return Aligned(X, transforms, mean, mode)


def pca(points, k=None, procrustes=SHAPE_PROCRUSTES, *, weights=None, method=None,
        memory=None, seed=0, tol=RANDOMIZED_TOL, max_iter=RANDOMIZED_MAX_ITER):
    """shape_model.pca out of core: `points` a Points (or what Points takes, or an Aligned,
    then procrustes is not applied again). method "gram" (exact), "randomized" or None
    (gram when gram_bytes fits half the budget memory; module docstring). k: the modes kept
    (None: all, min(n - 1, 3P), when their (k, P, 3) fit half the budget). seed: the randomised start.
    tol, max_iter: the randomised iteration's stopping rule. Returns a shape_model.ShapePCA."""
    X = _source(points)
    n, P, _ = X.shape
    budget = _budget(memory if memory is not None else getattr(X, "memory", None))
    every = k is None
    k = _pca_k(n, P, k)
    if every and 24 * k * P > budget // 2:
        raise SpharmError(f"k=None asks for all {k} modes, {24 * k * P / 2**30:.1f} GiB, more "
                          f"than half the memory budget ({budget / 2**30:.1f} GiB): pass k (at "
                          f"most {max(1, budget // 2 // (24 * P))}) or a larger memory=")
    if method is None:
        method = "gram" if gram_bytes(n, P, k) <= budget // 2 else "randomized"
    _choice(method, METHODS, "method")
    w = _weights(weights, P)
    A = X if isinstance(X, Aligned) else align(X, procrustes, weights=w)
    sw = np.sqrt(np.ones(P) if w is None else w)
    mean = A.mean()

    def centred(Y, cols):
        """Rows of D (B, 3 len(cols)) of the aligned points Y at the points cols."""
        return ((Y - mean[cols]) * sw[cols, None]).reshape(len(Y), -1)

    if method == "gram":
        U, S, Vt, total = _gram(A, k, centred)
    else:
        U, S, Vt, total = _randomized(A, k, centred, seed, tol, max_iter)
    modes, variance, explained, scores = _pca_result(U, S, Vt, total, sw)
    return ShapePCA(mean, modes, variance, explained, scores, A.procrustes, "points", w)


def _gram(A, k, centred):
    """U, S, Vt, total of D by its Gram matrix, accumulated over point chunks."""
    from scipy.linalg.blas import dsyrk  # scipy is optional (pyproject's formats extra): imported on use
    n, P, _ = A.shape
    G = np.zeros((n, n), order="F")
    for a, b, Xc in A.chunks():
        D = centred(Xc, slice(a, b))
        G = dsyrk(1.0, D.T, beta=1.0, c=G, trans=1, lower=1, overwrite_c=1)
    G += np.tril(G, -1).T                   # syrk fills the lower triangle
    total = float(np.trace(G))
    U, S = _gram_svd(G, k, in_place=True)
    del G
    Vt = np.empty((k, 3 * P))
    for a, b, Xc in A.chunks():
        Vt[:, 3 * a:3 * b] = _right_vectors(U, S, centred(Xc, slice(a, b)))
    return U, S, Vt, total


def _randomized(A, k, centred, seed, tol, max_iter):
    """U, S, Vt, total of D by block subspace iteration over subject blocks: each pass
    gives Y = D Q and Z = D^T Y for the orthonormal Q (3P, l); Rayleigh-Ritz on Y."""
    n, P, _ = A.shape
    l = min(n, 3 * P, k + max(k, OVERSAMPLE))
    Q = np.linalg.qr(np.random.default_rng(seed).standard_normal((3 * P, l)))[0]
    total = 0.0
    every = slice(None)
    for it in range(max_iter):
        Y, Z = np.empty((n, l)), np.zeros((3 * P, l))
        for i, Xb in A.blocks():
            D = centred(Xb, every)
            Y[i:i + len(D)] = D @ Q
            Z += D.T @ Y[i:i + len(D)]
            if it == 0:
                total += float(np.vdot(D, D))
        U, S, Wt = np.linalg.svd(Y, full_matrices=False)
        V = Q @ Wt.T                                       # Ritz vectors: D V = U S
        residual = np.linalg.norm(Z @ Wt.T / np.where(S > 0, S, np.inf) - V * S, axis=0)
        if residual[:k].max() <= tol * S[0]:
            return U[:, :k], S[:k], V[:, :k].T, total
        Q = np.linalg.qr(Z)[0]
    raise SpharmError(f"randomized PCA: {k} modes did not converge in {max_iter} passes (largest "
                      f"residual {residual[:k].max() / S[0]:.1e} of s_1, tol {tol:g}): the variances "
                      f"after mode {k} are too close to those before it; ask fewer modes, a larger "
                      "max_iter or tol, or method='gram' (exact; memory gram_bytes)")
