"""Binary segmentations to closed genus-0 surfaces, ready for sp.parameterize.

Digital topology: the object is taken 6-connected (voxels touching by a face) and the
background 18-connected (by a face or an edge), the pair SPHARM-MAT and SPHARM-PDM use.
segmentation_to_mesh:
  1. keeps the largest 6-connected component of the mask;
  2. fills its cavities (18-connected background pieces that do not reach the outside);
  3. removes handles with the fewest voxel changes it finds: first single voxels where two
     voxels meet only along an edge (where 6/18 tunnels pass), filled or cleared; then
     26-connected clusters of the voxels a morphological opening would clear or a closing
     would fill (6-neighbourhood cross, then 3x3x3 cube), smallest first. A change is tried
     only where it raises the Euler characteristic locally (euler_characteristic) and kept
     only if the cleaned object has a lower genus. What cannot be fixed that way is refused
     (MeshError, defect "genus") with the handle count and where they are;
  4. builds the voxel-face surface: every face between an object voxel and a background
     voxel becomes two triangles facing outward. Where two object voxels meet only along an
     edge, each keeps its own copy of the edge (object 6-connectivity); where surface sheets
     meet only at a corner, each sheet gets its own copy of the corner; where two voxels'
     sheets rejoin at both ends of such an edge, each side of it gets a midpoint of its own.
     The result is a closed 2-manifold whose genus is the object's; coincident vertex copies
     are possible at those places;
  5. optionally smooths it (Taubin's lambda/mu filter moves vertices only, so the topology
     cannot change).
Voxel (i, j, k) spans [i - 1/2, i + 1/2] x ... in index space; `affine` (4x4, voxel index to
world, as nibabel's) maps the corners to world coordinates.
"""
import functools

import numpy as np

from .errors import MeshError, SpharmError

# Default Taubin filter weights (lambda > 0 shrinks, mu < -lambda inflates back).
_TAUBIN = (0.5, -0.53)


def _ndimage():
    from scipy import ndimage
    return ndimage


def _struct(conn):
    """3x3x3 neighbourhood of 6, 18 or 26 connectivity."""
    return _ndimage().generate_binary_structure(3, {6: 1, 18: 2, 26: 3}[conn])


def largest_component(mask):
    """The largest 6-connected component of a boolean 3-D array (ties: the first in scan order)."""
    lab, n = _ndimage().label(mask, structure=_struct(6))
    if n == 0:
        return np.zeros_like(mask, dtype=bool)
    sizes = np.bincount(lab.ravel())[1:]
    return lab == 1 + int(np.argmax(sizes))


def fill_cavities(mask):
    """Fill the 18-connected background pieces of a (padded) mask that do not touch its border."""
    lab, n = _ndimage().label(~mask, structure=_struct(18))
    border = np.unique(np.concatenate([lab[0].ravel(), lab[-1].ravel(), lab[:, 0].ravel(),
                                       lab[:, -1].ravel(), lab[:, :, 0].ravel(), lab[:, :, -1].ravel()]))
    keep = np.zeros(n + 1, bool)
    keep[border] = True
    return mask | ~keep[lab]


# The 6 face directions: axis, sign. For each, the 4 corner offsets (in corner-lattice units,
# corner c is the low corner of voxel c) of the face of voxel p toward p + sign * e_axis, listed
# counter-clockwise seen from outside (so triangles face outward).
def _face_corners():
    out = []
    for ax in range(3):
        u, v = (ax + 1) % 3, (ax + 2) % 3
        for sign in (1, -1):
            base = np.zeros(3, int)
            base[ax] = 1 if sign > 0 else 0
            eu, ev = np.eye(3, dtype=int)[u], np.eye(3, dtype=int)[v]
            quad = [base, base + eu, base + eu + ev, base + ev]
            if sign < 0:
                quad = quad[::-1]
            out.append((ax, sign, np.array(quad)))
    return out


_FACES = _face_corners()


def _voxel_quads(M):
    """Boundary faces of a padded boolean volume: (n, 4) corner indices (corner lattice of
    shape M.shape + 1, C order) in outward order, and each face's object voxel (flat index)."""
    shape_c = np.array(M.shape) + 1
    quads, owners = [], []
    for ax, sign, quad in _FACES:
        nb = np.roll(M, -sign, axis=ax)
        P = np.argwhere(M & ~nb)  # padding keeps the roll from wrapping into the object
        if len(P) == 0:
            continue
        C = P[:, None, :] + quad[None]
        quads.append(np.ravel_multi_index(C.reshape(-1, 3).T, shape_c).reshape(-1, 4))
        owners.append(np.ravel_multi_index(P.T, M.shape))
    if not quads:
        return np.empty((0, 4), np.int64), np.empty(0, np.int64)
    return np.concatenate(quads), np.concatenate(owners)


def _split_corners(Q, owner):
    """Vertex copies for the quads Q: one per cycle of faces around a corner, after pairing the
    faces at every edge (at an edge shared by 4 faces, the two faces of the same voxel pair).
    Returns (n, 4) vertex ids, each vertex id's corner index, and (n, 4) booleans marking the
    quad sides that need a midpoint (see _triangles)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = len(Q)
    q = np.repeat(np.arange(n), 4)
    k = np.tile(np.arange(4), n)
    u, v = Q[q, k], Q[q, (k + 1) % 4]
    lo, hi = np.minimum(u, v), np.maximum(u, v)
    # Sort half-edges by undirected edge, then by owner voxel, then by direction, so that at a
    # 4-face edge the two half-edges of one voxel are adjacent and opposite.
    order = np.lexsort((u > v, owner[q], hi, lo))
    lo_s, hi_s = lo[order], hi[order]
    start = np.flatnonzero(np.r_[True, (lo_s[1:] != lo_s[:-1]) | (hi_s[1:] != hi_s[:-1])])
    count = np.diff(np.r_[start, len(order)])
    if not np.all((count == 2) | (count == 4)):
        raise AssertionError("voxel surface edge used by an odd number of faces")  # cannot happen
    first = np.concatenate([order[start[count == 2]], order[start[count == 4]],
                            order[start[count == 4] + 2]])
    second = np.concatenate([order[start[count == 2] + 1], order[start[count == 4] + 1],
                             order[start[count == 4] + 3]])
    # Half-edge h runs corner k -> k+1 of quad q; its partner g runs the other way, so corner k
    # of h meets corner k+1 of g, and corner k+1 of h meets corner k of g.
    inc = lambda h, dk: q[h] * 4 + (k[h] + dk) % 4  # noqa: E731 - incidence id
    a = np.concatenate([inc(first, 0), inc(first, 1)])
    b = np.concatenate([inc(second, 1), inc(second, 0)])
    G = coo_matrix((np.ones(len(a)), (a, b)), shape=(4 * n, 4 * n))
    _, comp = connected_components(G, directed=False)
    ids = comp.reshape(n, 4)
    corner = np.empty(comp.max() + 1, np.int64)
    corner[comp] = Q.ravel()
    # At a 4-face edge whose two voxels' sheets join again at both ends, the two edge copies
    # would link the same two vertices: mark those quad sides for a midpoint of their own.
    f4, s4 = order[start[count == 4]], order[start[count == 4] + 2]
    # (f4 and s4 are the two voxels' half-edges running the same way, low to high corner)
    same = (ids[q[f4], k[f4]] == ids[q[s4], k[s4]]) & \
        (ids[q[f4], (k[f4] + 1) % 4] == ids[q[s4], (k[s4] + 1) % 4])
    # One midpoint per voxel's pair of faces: sides (f4, its partner) share one, (s4, ...) another.
    split = np.full((n, 4), -1, np.int64)
    ns = int(same.sum())
    for j, h in enumerate((f4[same], order[start[count == 4] + 1][same], s4[same],
                           order[start[count == 4] + 3][same])):
        split[q[h], k[h]] = np.arange(ns) + (ns if j >= 2 else 0)
    return ids, corner, split


def _triangles(ids, split, V):
    """Two outward triangles per quad; a quad with a side marked in `split` (a midpoint id) is
    fanned from a new centre vertex through the midpoints of its marked sides."""
    plain = (split < 0).all(axis=1)
    F = [ids[plain][:, [0, 1, 2]], ids[plain][:, [0, 2, 3]]]
    nv = len(V)
    nmid = int(split.max()) + 1
    mids = np.zeros((nmid, 3))
    rows = np.flatnonzero(~plain)
    centres = np.empty((len(rows), 3))
    for r, qi in enumerate(rows):
        ring = []
        for j in range(4):
            a, b = ids[qi, j], ids[qi, (j + 1) % 4]
            ring.append(a)
            if split[qi, j] >= 0:
                mids[split[qi, j]] = (V[a] + V[b]) / 2
                ring.append(nv + split[qi, j])
        centres[r] = V[ids[qi]].mean(axis=0)
        c = nv + nmid + r
        F.append(np.array([[c, ring[i], ring[(i + 1) % len(ring)]] for i in range(len(ring))]))
    if len(rows):
        V = np.concatenate([V, mids, centres])
    return V, np.concatenate(F)


def voxel_surface(M):
    """The voxel-face surface of a boolean volume padded with background, in corner-lattice
    coordinates (corner c = low corner of voxel c). Returns (V float64 (N, 3), F int32 (M, 3))."""
    Q, owner = _voxel_quads(M)
    if len(Q) == 0:
        return np.empty((0, 3)), np.empty((0, 3), np.int32)
    ids, corner, split = _split_corners(Q, owner)
    V = np.stack(np.unravel_index(corner, np.array(M.shape) + 1), axis=1).astype(np.float64)
    V, F = _triangles(ids, split, V)
    return V, F.astype(np.int32)


_OFFSETS = [(dx, dy, dz) for dx in (0, 1) for dy in (0, 1) for dz in (0, 1)]


@functools.lru_cache(maxsize=1)
def _copies_table():
    """Vertex copies that voxel_surface makes at a corner, for each of the 256 occupancy
    patterns of the 8 voxels around it (bit b: voxel offset _OFFSETS[b] from corner - 1).
    Counted here on the corner's own faces, by the same rule (at each of the corner's 6
    edges the faces pair up, by voxel where 4 meet; each cycle of paired faces is a copy), so
    that the Euler characteristic of the surface is a sum over corners (see genus)."""
    table = np.zeros(256, np.int64)
    for cfg in range(256):
        occ = {d: bool(cfg >> b & 1) for b, d in enumerate(_OFFSETS)}
        faces = {}  # (voxel d, axis): owner voxel, for the boundary faces among the 12
        for d in _OFFSETS:
            for ax in range(3):
                if d[ax] == 0:
                    e = tuple(d[i] + (i == ax) for i in range(3))
                    if occ[d] != occ[e]:
                        faces[(d, ax)] = d if occ[d] else e
        parent = {f: f for f in faces}

        def root(f):
            while parent[f] != f:
                f = parent[f]
            return f
        for u in range(3):
            for sgn in (0, 1):  # the corner's edge along axis u, toward voxels with d[u] = sgn
                around = [f for f in faces if f[1] != u and f[0][u] == sgn]
                if len(around) == 2:
                    pairs = [around]
                else:  # 4 faces: each voxel's two faces go together
                    by = {}
                    for f in around:
                        by.setdefault(faces[f], []).append(f)
                    pairs = list(by.values())
                for f, g in pairs:
                    parent[root(f)] = root(g)
        table[cfg] = len({root(f) for f in faces})
    return table


def euler_characteristic(M):
    """chi = V - E + F of the voxel-face surface of M: (vertex copies) - (quads), since each
    quad is two triangles and each edge is shared by two of them (E = 3 F / 2 = 3 quads).
    Local: changing voxels changes chi only at the corners and faces that touch them."""
    P = np.pad(M, 1)
    n = np.array(M.shape) + 1
    cfg = np.zeros(tuple(n), np.uint8)
    for b, (dx, dy, dz) in enumerate(_OFFSETS):
        cfg |= P[dx:dx + n[0], dy:dy + n[1], dz:dz + n[2]].astype(np.uint8) << b
    n_quads = sum(int((P != np.roll(P, 1, axis=ax)).sum()) for ax in range(3))
    return int(_copies_table()[cfg].sum()) - n_quads


def genus(M):
    """Genus of the surface of a one-component, cavity-free volume M (0 for a ball)."""
    return (2 - euler_characteristic(M)) // 2


def _clean(M):
    return fill_cavities(largest_component(M))


def _clusters(D):
    """26-connected clusters of D as (mask of the cluster within its box, box slices)."""
    lab, n = _ndimage().label(D, structure=_struct(26))
    return [(lab[sl] == i + 1, sl) for i, sl in enumerate(_ndimage().find_objects(lab))]


def _grow(sl, shape, r):
    return tuple(slice(max(s.start - r, 0), min(s.stop + r, n)) for s, n in zip(sl, shape))


def _critical_voxels(M):
    """Voxels of the 2x2 squares where two voxels meet only along an edge (two diagonal
    object voxels, the other two background, or the reverse): where 6/18 tunnels pass."""
    out = np.zeros_like(M)
    for ax in range(3):
        u, v = [i for i in range(3) if i != ax]
        a = M
        b = np.roll(M, -1, axis=u)
        c = np.roll(M, -1, axis=v)
        d = np.roll(b, -1, axis=v)
        crit = (a == d) & (b == c) & (a != b)
        for du in (0, 1):
            for dv in (0, 1):
                out |= np.roll(np.roll(crit, du, axis=u), dv, axis=v)
    return out


def _try(M, g, sl, change, fill):
    """M with `change` (a mask over box sl) filled or cleared, cleaned, if that lowers the
    genus; else None. The local chi count screens out changes that cannot help."""
    box = _grow(sl, M.shape, 2)
    inner = tuple(slice(a.start - b.start, a.stop - b.start) for a, b in zip(sl, box))
    local = M[box].copy()
    local[inner] = local[inner] | change if fill else local[inner] & ~change
    if euler_characteristic(local) <= euler_characteristic(M[box]):
        return None
    trial = M.copy()
    trial[sl] = trial[sl] | change if fill else trial[sl] & ~change
    trial = _clean(trial)
    tg = genus(trial)
    return (trial, tg) if 0 <= tg < g else None


def _fix_handles(M, g):
    """Lower the genus with the fewest voxel changes found: first single voxels at edge-only
    contacts (filling or clearing one), then 26-connected clusters of the voxels a
    morphological opening would clear or a closing would fill (6-cross, then 3x3x3 cube),
    smallest first. Returns (M, genus, changed voxel count, sites): sites holds, for each
    genus lowered, the mean voxel index of the change that lowered it."""
    nd = _ndimage()
    changed = 0
    sites = []
    one = np.ones((1, 1, 1), bool)

    def singles(M):
        for p in np.argwhere(_critical_voxels(M)):
            yield one, tuple(slice(i, i + 1) for i in p), not M[tuple(p)]

    def clusters(M, s):
        cands = [(c, sl, False) for c, sl in _clusters(M & ~nd.binary_opening(M, s))]
        cands += [(c, sl, True) for c, sl in _clusters(nd.binary_closing(M, s) & ~M)]
        return sorted(cands, key=lambda t: int(t[0].sum()))

    for source in (singles, lambda M: clusters(M, _struct(6)), lambda M: clusters(M, _struct(26))):
        progress = True
        while g > 0 and progress:
            progress = False
            for change, sl, fill in source(M):
                r = _try(M, g, sl, change, fill)
                if r is not None:
                    diff = np.argwhere(r[0] != M)
                    changed += len(diff)
                    sites += [diff.mean(axis=0)] * (g - r[1])
                    (M, g), progress = r, True
                    break
    return M, g, changed, sites


def _handle_sites(V, F):
    """Points near each handle: the midpoints of the edges left over by a tree-cotree
    decomposition (2 per handle), one per handle (the first of each pair is kept)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import minimum_spanning_tree

    E_all = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    E, inv = np.unique(E_all, axis=0, return_inverse=True)
    inv = inv.ravel()
    nV, nE, nF = len(V), len(E), len(F)
    # Spanning tree of the vertex graph (edge weights 1 + edge id keep the tree unique).
    T = minimum_spanning_tree(coo_matrix((1.0 + np.arange(nE), (E[:, 0], E[:, 1])),
                                         shape=(nV, nV))).tocoo()
    tree = np.zeros(nE, bool)
    tree[(T.data - 1).astype(np.int64)] = True
    # Spanning tree of the dual graph (faces) across the edges not in the primal tree.
    fe = inv.reshape(3, nF).T.ravel()  # edge id of each face side
    order = np.argsort(fe, kind="stable")
    ef = np.repeat(np.arange(nF), 3)[order].reshape(nE, 2)  # the two faces of each edge
    dual = ~tree
    DT = minimum_spanning_tree(coo_matrix((1.0 + np.flatnonzero(dual), (ef[dual, 0], ef[dual, 1])),
                                          shape=(nF, nF))).tocoo()
    cotree = np.zeros(nE, bool)
    cotree[(DT.data - 1).astype(np.int64)] = True
    left = np.flatnonzero(~tree & ~cotree)
    mid = V[E[left]].mean(axis=1)
    return mid[::2]


def genus0_volume(P):
    """Steps 1-3 of the module docstring on a boolean volume P padded with 2 background
    voxels all round. Returns (P fixed, its genus (0 unless handles were left), sites): sites
    the voxel indices (of P) of the handles cut, one a genus lowered."""
    P = _clean(P)
    g = genus(P)
    sites = []
    if g > 0:
        P, g, _, sites = _fix_handles(P, g)
    return P, g, sites


def segmentation_to_mesh(mask, affine=None, smooth=0):
    """A closed genus-0 triangle surface of a binary segmentation (see the module docstring).

    Inputs:
      mask    3-D array; nonzero is inside (not modified)
      affine  4x4 voxel-index-to-world matrix (nibabel's convention: voxel centres at integer
              indices); None is the identity
      smooth  number of Taubin smoothing passes (0: the voxel-face surface itself)
    Returns (V, F): float64 (N, 3) world coordinates, int32 (M, 3) outward triangles; the
      surface passes check_mesh.
    Raises SpharmError for an empty mask or a bad argument, MeshError (defect "genus") for
      handles that the voxel fix could not remove, naming how many and where (world
      coordinates).
    """
    M = np.asarray(mask)
    if M.ndim != 3:
        raise SpharmError(f"mask must be a 3-D array, got shape {M.shape}")
    A = np.eye(4) if affine is None else np.asarray(affine, dtype=np.float64)
    if A.shape != (4, 4) or not np.isfinite(A).all():
        raise SpharmError(f"affine must be a finite 4x4 matrix, got shape {A.shape}")
    if isinstance(smooth, bool) or not isinstance(smooth, (int, np.integer)) or smooth < 0:
        raise SpharmError(f"smooth must be a number of passes >= 0, got {smooth!r}")
    P = np.pad(M != 0, 2)  # room for the closing and a background border all round
    if not P.any():
        raise SpharmError("the segmentation is empty: no voxel of the chosen label")
    P, g, _ = genus0_volume(P)
    V, F = voxel_surface(P)
    # corner lattice -> voxel index space (corner c sits at c - 1/2, minus the padding of 2)
    V = V - 2.5
    if g > 0:
        sites = _handle_sites(V, F) @ A[:3, :3].T + A[:3, 3]
        where = "; ".join("(" + ", ".join(f"{x:.4g}" for x in s) + ")" for s in sites[:10])
        raise MeshError(f"the segmentation keeps {g} handle(s) that the voxel fix (single "
                        f"voxels, one-voxel opening or closing) cannot remove, near (world "
                        f"coordinates) {where}; edit the segmentation there (cut the handle or "
                        f"fill the tunnel) and try again",
                        defect="genus", elements=[])
    if smooth:
        V = taubin_smooth(V, F, smooth)
    V = V @ A[:3, :3].T + A[:3, 3]
    if np.linalg.det(A[:3, :3]) < 0:  # a mirroring affine turns the faces inward
        F = F[:, ::-1]
    return np.ascontiguousarray(V), np.ascontiguousarray(F, dtype=np.int32)


def taubin_smooth(V, F, passes, weights=_TAUBIN):
    """Taubin's lambda/mu smoothing with uniform umbrella weights; connectivity unchanged."""
    from scipy.sparse import coo_matrix, diags
    E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    E = np.unique(np.sort(E, axis=1), axis=0)
    n = len(V)
    W = coo_matrix((np.ones(2 * len(E)), (np.r_[E[:, 0], E[:, 1]], np.r_[E[:, 1], E[:, 0]])),
                   shape=(n, n)).tocsr()
    W = diags(1.0 / np.asarray(W.sum(axis=1)).ravel()) @ W
    X = np.array(V, dtype=np.float64)
    for _ in range(passes):
        for w in weights:
            X = X + w * (W @ X - X)
    return X
