"""Threshold-free cluster enhancement (Smith & Nichols 2009) on a triangle mesh's graph.

For a map h >= 0 on the vertices, the score of vertex p is the integral

    TFCE(p) = int_0^{h_p} e(p, t)^E t^H dt

where e(p, t) is the area of the connected component of {v : h_v >= t} (vertices joined by
the mesh's edges) that holds p; E = 1, H = 2 by default, the surface setting of PALM
(-tfce2D). A vertex's area is a third of the areas of its triangles on the given surface
(the mean shape), so clusters are measured on the surface, not on the sampling sphere.

The integral is computed exactly, not by a sum over threshold steps: between two
consecutive values of h the components do not change, so each contributes
e^E (t_hi^(H+1) - t_lo^(H+1)) / (H + 1). One sweep over the vertices from the highest value
down joins components with a union-find; each component keeps the level it was last
settled at and adds its pending integral to all its members at once (a value on its root,
the members' totals being the sums along their path to the root) whenever it grows or
merges. That is O(P log P) per map. The loop is compiled with numba when it is installed
and runs as plain Python (the same code, slower) when it is not.

A signed map (the t along the normal) is enhanced by sign: the positive part's clusters
and the negative part's separately, TFCE(h+) - TFCE(h-).
"""
import numpy as np

from ..errors import SpharmError

DEFAULTS = {"E": 1.0, "H": 2.0}

try:
    from numba import njit
except ImportError:  # pragma: no cover - the same code, uncompiled
    def njit(*args, **kwargs):
        return args[0] if args and callable(args[0]) else (lambda f: f)


def options(tfce):
    """TFCE's options from tfce=True or a dict with keys of DEFAULTS; checked."""
    given = {} if tfce is True else tfce
    if not isinstance(given, dict) or set(given) - set(DEFAULTS):
        raise SpharmError(f"tfce must be False, True or a dict with keys {sorted(DEFAULTS)}, "
                          f"got {tfce!r}")
    out = {k: float(given.get(k, v)) for k, v in DEFAULTS.items()}
    if not (out["E"] > 0 and out["H"] >= 0):
        raise SpharmError(f"TFCE needs E > 0 and H >= 0, got {out}")
    return out


def vertex_areas(V, F):
    """(P,) a third of the area of each vertex's triangles on the surface (V, F)."""
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F)
    a = 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
    return np.bincount(F.ravel(), weights=np.repeat(a / 3.0, 3), minlength=len(V))


def mesh_graph(V, F, P=None):
    """(indptr, indices, areas): the mesh's vertex adjacency in CSR form (each edge of a
    triangle joins its two vertices) and the vertex areas on the surface V."""
    import scipy.sparse  # scipy is optional (pyproject's formats extra): imported on use

    F = np.asarray(F, dtype=np.int64)
    P = len(V) if P is None else P
    if F.ndim != 2 or F.shape[1] != 3 or F.min() < 0 or F.max() >= P:
        raise SpharmError(f"faces must be (F, 3) indices of the {P} points, got shape "
                          f"{F.shape}")
    i = np.concatenate([F[:, 0], F[:, 1], F[:, 2]])
    j = np.concatenate([F[:, 1], F[:, 2], F[:, 0]])
    A = scipy.sparse.coo_matrix((np.ones(len(i)), (i, j)), shape=(P, P)).tocsr()
    A = ((A + A.T) > 0).tocsr()
    A.sort_indices()
    return (A.indptr.astype(np.int64), A.indices.astype(np.int64), vertex_areas(V, F))


@njit(cache=True)
def _root(parent, x):
    while parent[x] != x:
        x = parent[x]
    return x


@njit(cache=True)
def _settle(acc, area, last, r, t, E, H1):
    """Add to root r's members the integral of area^E t^H from t up to its last level."""
    acc[r] += area[r] ** E * (last[r] ** H1 - t ** H1) / H1
    last[r] = t


@njit(cache=True)
def _tfce_rows(values, indptr, indices, areas, E, H):
    """TFCE (B, P) of the non-negative maps values (B, P) (module docstring)."""
    B, P = values.shape
    out = np.zeros((B, P))
    H1 = H + 1.0
    parent = np.empty(P, np.int64)
    size = np.empty(P, np.int64)
    acc = np.empty(P)
    area = np.empty(P)
    last = np.empty(P)
    for b in range(B):
        h = values[b]
        order = np.argsort(-h, kind="mergesort")
        parent[:] = -1
        n_on = 0
        for k in range(P):
            v = order[k]
            t = h[v]
            if not t > 0.0:
                break
            n_on += 1
            parent[v] = v
            size[v] = 1
            acc[v] = 0.0
            area[v] = areas[v]
            last[v] = t
            for e in range(indptr[v], indptr[v + 1]):
                u = indices[e]
                if parent[u] < 0:
                    continue
                ru = _root(parent, u)
                rv = _root(parent, v)
                if ru == rv:
                    continue
                _settle(acc, area, last, ru, t, E, H1)
                _settle(acc, area, last, rv, t, E, H1)
                if size[ru] < size[rv]:
                    ru, rv = rv, ru
                parent[rv] = ru                 # rv's members keep their totals
                acc[rv] -= acc[ru]
                size[ru] += size[rv]
                area[ru] += area[rv]
        for k in range(n_on):
            v = order[k]
            if parent[v] == v:
                _settle(acc, area, last, v, 0.0, E, H1)
        for k in range(n_on):
            v = order[k]
            total = 0.0
            x = v
            while True:
                total += acc[x]
                if parent[x] == x:
                    break
                x = parent[x]
            out[b, v] = total
    return out


def tfce_map(values, graph, sign=None, E=DEFAULTS["E"], H=DEFAULTS["H"]):
    """TFCE scores (B, P) of maps values (B, P) >= 0 on graph = mesh_graph(...). sign (B, P)
    or None: the maps' signs; then the positive and the negative parts are enhanced
    separately and the result is signed."""
    indptr, indices, areas = graph
    h = np.ascontiguousarray(np.atleast_2d(values), dtype=np.float64)
    if not np.isfinite(h).all() or (h < 0).any():
        raise SpharmError("TFCE needs finite non-negative values (a magnitude and a sign)")
    if sign is None:
        return _tfce_rows(h, indptr, indices, areas, float(E), float(H))
    sign = np.atleast_2d(sign)
    pos = _tfce_rows(np.where(sign > 0, h, 0.0), indptr, indices, areas, float(E), float(H))
    neg = _tfce_rows(np.where(sign < 0, h, 0.0), indptr, indices, areas, float(E), float(H))
    return pos - neg


def tfce(values, V, F, E=DEFAULTS["E"], H=DEFAULTS["H"]):
    """TFCE scores (P,) of a per-vertex map (P,) on the surface (V, F): values >= 0 as
    they are, a signed map by sign (module docstring)."""
    v = np.asarray(values, dtype=np.float64)
    graph = mesh_graph(V, F, len(v))
    signed = (v < 0).any()
    return tfce_map(np.abs(v)[None], graph, np.sign(v)[None] if signed else None, E, H)[0]
