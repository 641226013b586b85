"""Any triangle mesh onto the sphere: a genus-0 proxy, its map, and the map carried back to the
mesh's own vertices (open, in parts, non-manifold, with handles, or too large to map directly).

    proxy = genus0_proxy(V, F)                  # a closed genus-0 surface near (V, F)
    S = transfer_map(V, F, proxy.V, proxy.F, S_proxy)
    S, proxy = sphere_map(V, F, proxy="auto")   # the one call: certified map or proxy + transfer

genus0_proxy:
  1. inside/outside on a voxel grid by the generalized winding number of (V, F) (libigl's fast
     winding number: robust to holes and overlapping parts; faces oriented alike first where
     their orientation conflicts, by libigl's BFS orientation; |w| > 1/2 is inside);
  2. parts apart from the largest joined to it by straight voxel bridges between their
     nearest points; the voxel topology fix of segmentation.genus0_volume (largest part
     kept, cavities filled, handles cut where the fewest voxels change);
  3. its voxel-face surface, Taubin-smoothed (the topology cannot change), decimated to the
     target size by libigl's edge-collapse decimation (which keeps a closed manifold closed
     and its genus), and checked by check_mesh.
transfer_map: each original vertex takes the map at its closest point on the proxy (libigl's
  AABB point-mesh distance), interpolated barycentrically and normalised. The map is then a
  map of the original's own vertices: the expansion, the registration and the morph act on
  them, so UVs, vertex groups, modifiers and materials stay. It is not certified bijective on
  the original (which may have no such map); the report counts the faces it folds.
"""
import logging
from dataclasses import dataclass, field

import numpy as np

from . import _validate
from . import segmentation as _seg
from .errors import Cancelled, MeshError, SpharmError
from .mesh_check import mesh_facts
from .parameterization import parameterize

log = logging.getLogger("spharm_tools")

PROXY_MODES = ("auto", "always", "never")
DEFAULT_PROXY = "auto"  # sphere_map's, the add-on's and batch.py's
# Each option's default lives here.
DEFAULTS = dict(
    resolution=128,       # voxels along the longest side of the bounding box
    min_vertices=2000,    # target_vertices=None: the original's vertex count, clamped to these
    max_vertices=20000,
    smooth=10,            # Taubin passes on the voxel surface
    large=200_000,        # sphere_map(proxy="auto") maps a proxy above this many vertices
)


@dataclass
class Proxy:
    """Result of genus0_proxy: V (n, 3) float64, F (m, 3) int32 (passes check_mesh), report
    (dict, see genus0_proxy), S (n, 3) the proxy's sphere map once sphere_map has made it."""
    V: np.ndarray
    F: np.ndarray
    report: dict = field(default_factory=dict)
    S: np.ndarray = None
    # each original vertex's closest proxy face and barycentric coordinates there (the
    # distances' by-product, which sphere_map's transfer reuses)
    closest: tuple = field(default=None, repr=False)
    # the original faces turned to orient them alike (None: none turned)
    turned: np.ndarray = field(default=None, repr=False)


def _igl():
    try:
        import igl
    except ImportError:
        raise SpharmError("the genus-0 proxy needs the libigl Python package: "
                          "pip install libigl (scripts/install_deps.sh installs it)") from None
    return igl


def _positions(P):
    return [[float(x) for x in p] for p in P]


def _step(progress, fraction):
    if progress is not None and progress(fraction) is False:
        raise Cancelled("cancelled")


def _positive_int(v, name):
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
        raise SpharmError(f"{name} must be a positive integer, got {v!r}")
    return int(v)


def genus0_proxy(V, F, resolution=None, target_vertices=None, progress=None):
    """A closed genus-0 surface near any triangle mesh (V, F) (see the module docstring).

    Inputs (not modified):
      V, F  (N, 3) vertex positions, (M, 3) triangle indices: any mesh with some volume
            (open, in parts, non-manifold, duplicated vertices, handles, either orientation)
      resolution  voxels along the bounding box's longest side (default {resolution}); parts
            thinner than about two voxels are lost, so raise it for thin shapes
      target_vertices  the proxy's vertex count after decimation (default: the original's,
            clamped to {min_vertices}..{max_vertices})
      progress  optional callable(fraction) -> bool; False cancels (Cancelled)
    Returns a Proxy: .V, .F (passes check_mesh) and .report, a dict:
      holes_closed    boundary loops of the original (after welding coincident vertices)
      parts_joined    parts of the original that the proxy joins to the first (0: one part)
      parts_dropped   positions (centroids) of parts apart from the kept volume, left out
      handles_cut     world positions of the handles cut, one a handle
      bridges         world positions of the bridges that join parts apart from the largest
      non_manifold_edges, duplicate_vertices   of the original
      distance_mean, distance_p95, distance_max   original vertices to the proxy, world units
      voxel_size, resolution, vertices, faces
    Raises SpharmError / MeshError for an empty or bad mesh, a mesh enclosing no volume at
    this resolution, or handles the voxel fix cannot cut (with their positions).
    """
    igl = _igl()
    V = _validate.points(V, "V")
    F = _validate.faces(F, len(V))
    res = DEFAULTS["resolution"] if resolution is None else _positive_int(resolution, "resolution")
    if res < 8:
        raise SpharmError(f"resolution {res} is too coarse for a surface: use 8 or more voxels")
    n_target = (int(np.clip(len(V), DEFAULTS["min_vertices"], DEFAULTS["max_vertices"]))
                if target_vertices is None else _positive_int(target_vertices, "target_vertices"))
    if n_target < 4:
        raise SpharmError(f"target_vertices {n_target} is below a tetrahedron's 4")
    # Coincident vertices weld for the counts (a seam is not a hole); the winding number
    # does not care.
    Vw, inv = _weld(V)
    Fw = inv[F].astype(np.int32)
    facts = mesh_facts(Vw, Fw)["facts"]
    _step(progress, 0.0)

    lo, hi = V.min(axis=0), V.max(axis=0)
    ext = hi - lo
    if not ext.max() > 0:
        raise MeshError("the mesh has no extent: all its vertices coincide", defect="degenerate_faces")
    h = ext.max() / res
    n = np.maximum(np.ceil(ext / h).astype(int) + 1, 1)
    origin = lo + (ext - (n - 1) * h) / 2  # voxel (i, j, k) is centred at origin + h (i, j, k)
    axes = [origin[a] + h * np.arange(n[a]) for a in range(3)]
    Q = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    if facts["orientation_conflicts"]:
        Fo = _oriented(igl, Vw, Fw)
        turned = _turned(Fw, Fo)
    else:
        Fo, turned = Fw.astype(np.int64), None
    w = igl.fast_winding_number(Vw, Fo, Q)
    del Q
    inside = (np.abs(w) > 0.5).reshape(tuple(n))
    del w
    if not inside.any():
        raise MeshError(f"the mesh encloses no volume at resolution {res} (voxel {h:.4g}): a "
                        "sheet or a wire has no inside; give it thickness (Solidify) or raise "
                        "the resolution", defect="open_boundary")
    _step(progress, 0.3)

    P = np.pad(inside, 2)
    P, bridges = _bridge_parts(P)
    P, g, sites = _seg.genus0_volume(P)
    if g > 0:
        P, g, more = _cut_wide_handles(P, g)
        sites += more
    if g > 0:
        raise MeshError(f"the proxy keeps {g} handle(s) that the voxel fix cannot cut at "
                        f"resolution {res}; try another resolution", defect="genus")
    Vp, Fp = _seg.voxel_surface(P)
    Vp = (Vp - 2.5) * h + origin  # corner lattice of P -> world (see segmentation)
    _step(progress, 0.5)
    Vp = _seg.taubin_smooth(Vp, Fp, DEFAULTS["smooth"])
    if len(Vp) > n_target:
        Vp, Fp = _decimate(igl, Vp, Fp, n_target)
    _step(progress, 0.8)
    r = mesh_facts(Vp, Fp)
    if r["defect"] != "none":  # never handed on: the proxy's one promise is check_mesh
        raise RuntimeError(f"the genus-0 proxy failed its own check ({r['message']}): try "
                           "another resolution or target_vertices")

    d2, I, B = _closest(igl, V, Vp, Fp)
    d = np.sqrt(d2)
    joined, dropped = _parts(V, F, d, P, origin, h)
    report = dict(
        holes_closed=int(facts["boundary_loops"]),
        parts_joined=joined,
        parts_dropped=dropped,
        handles_cut=_positions(origin + h * (np.array(sites).reshape(-1, 3) - 2)),
        bridges=_positions(origin + h * (np.array(bridges).reshape(-1, 3) - 2)),
        non_manifold_edges=int(facts["non_manifold_edges"]),
        duplicate_vertices=int(len(V) - len(Vw)),
        distance_mean=float(d.mean()), distance_p95=float(np.percentile(d, 95)),
        distance_max=float(d.max()),
        voxel_size=float(h), resolution=res, vertices=len(Vp), faces=len(Fp),
    )
    _step(progress, 1.0)
    return Proxy(np.ascontiguousarray(Vp), np.ascontiguousarray(Fp, dtype=np.int32), report,
                 closest=(I, B), turned=turned)


genus0_proxy.__doc__ = genus0_proxy.__doc__.format(**DEFAULTS)


def _bridge_parts(P, min_voxels=8):
    """Join each 6-connected part of P (of at least min_voxels; smaller specks are left to
    the largest-part rule) to the largest by a straight bridge, 3 voxels thick, between their
    nearest voxels (one distance transform from the largest part). A bridge from each part
    to the same part makes a tree: no handle. Returns (P, bridge midpoints in voxel index)."""
    from scipy import ndimage  # scipy is optional (pyproject's formats extra): imported on use
    lab, n = ndimage.label(P, structure=_seg._struct(6))
    if n <= 1:
        return P, []
    sizes = np.bincount(lab.ravel())[1:]
    big = int(np.argmax(sizes)) + 1
    d, near = ndimage.distance_transform_edt(lab != big, return_indices=True)
    flat = d.ravel()
    line = np.zeros_like(P)
    mids = []
    for c in range(1, n + 1):
        if c == big or sizes[c - 1] < min_voxels:
            continue
        vox = np.flatnonzero(lab.ravel() == c)
        a = np.array(np.unravel_index(vox[np.argmin(flat[vox])], P.shape))
        b = near[(slice(None),) + tuple(a)]
        t = np.linspace(0, 1, int(np.ceil(2 * np.linalg.norm(b - a))) + 2)[:, None]
        pts = np.rint(a + t * (b - a)).astype(int)
        line[tuple(pts.T)] = True
        mids.append((a + b) / 2)
    line = ndimage.binary_dilation(line, structure=_seg._struct(26))
    return P | line, mids


def _ball_closing(M, t):
    """M closed by a ball of radius t voxels (Euclidean distance transforms), on a grid padded
    so that the dilation is not clipped."""
    from scipy import ndimage  # scipy is optional (pyproject's formats extra): imported on use
    pad = int(np.ceil(t)) + 1
    dil = ndimage.distance_transform_edt(~np.pad(M, pad)) <= t
    return (ndimage.distance_transform_edt(dil) > t)[tuple(slice(pad, -pad) for _ in range(3))]


def _ball_opening(M, t):
    from scipy import ndimage  # scipy is optional (pyproject's formats extra): imported on use
    return ndimage.distance_transform_edt(~(ndimage.distance_transform_edt(M) > t)) <= t


def _cut_wide_handles(P, g, max_share=0.25):
    """Handles wider than segmentation's one-voxel fix: the 26-connected clusters that a ball
    opening clears or a ball closing fills, for radii 2, 4, 8, ... voxels, smallest radius
    and then smallest cluster first, each kept if it lowers the genus (segmentation's
    screen) and changes at most max_share of the volume. Returns (P, genus, sites)."""
    sites = []
    t = 2
    while g > 0 and t <= max(P.shape):
        limit = max_share * P.sum()
        cands = [(c, sl, True) for c, sl in _seg._clusters(_ball_closing(P, t) & ~P)]
        cands += [(c, sl, False) for c, sl in _seg._clusters(P & ~_ball_opening(P, t))]
        fixed = False
        for change, sl, fill in sorted(cands, key=lambda c: int(c[0].sum())):
            if change.sum() > limit:
                break
            r = _seg._try(P, g, sl, change, fill)
            if r is not None:
                sites += [np.argwhere(r[0] != P).mean(axis=0)] * (g - r[1])
                P, g = r
                fixed = True
                break
        if not fixed:
            t *= 2
    return P, g, sites


def _oriented(igl, V, F):
    """F with each orientable patch's faces turned alike (libigl's BFS orientation) and each
    patch turned outward (positive signed volume), so that patches do not cancel in the
    winding number."""
    Fo, patch = igl.bfs_orient(np.asarray(F, dtype=np.int64))
    vol = np.einsum("ij,ij->i", V[Fo[:, 0]], np.cross(V[Fo[:, 1]], V[Fo[:, 2]]))
    inward = np.bincount(patch, weights=vol) < 0
    Fo[inward[patch]] = Fo[inward[patch]][:, ::-1]
    return np.ascontiguousarray(Fo)


def _turned(F, Fo):
    """Which faces of Fo run the other way round from the same face of F."""
    k = np.argmax(Fo == F[:, [0]], axis=1)  # where F's first vertex sits in Fo's row
    return Fo[np.arange(len(F)), (k + 1) % 3] != F[:, 1]


def _weld(V):
    """(unique rows of V, each row's index among them): exact duplicates merged (a lexsort of
    the columns, quicker than np.unique's row sort on millions of rows)."""
    order = np.lexsort(V.T[::-1])
    Vs = V[order]
    new = np.r_[True, np.any(Vs[1:] != Vs[:-1], axis=1)]
    inv = np.empty(len(V), np.int64)
    inv[order] = np.cumsum(new) - 1
    return Vs[new], inv


def _closest(igl, V, pV, pF):
    """Squared distances of the points V to the mesh (pV, pF), the closest face of each and
    the barycentric coordinates of the closest point in it (libigl's AABB tree)."""
    pF = np.asarray(pF, dtype=np.int64)
    d2, I, C = igl.point_mesh_squared_distance(V, pV, pF)
    T = pF[I]
    return d2, I, igl.barycentric_coordinates(C, pV[T[:, 0]], pV[T[:, 1]], pV[T[:, 2]])


def _interpolate(pF, pS, I, B):
    S = np.einsum("nk,nkj->nj", B, pS[np.asarray(pF)[I]])
    return S / np.linalg.norm(S, axis=1, keepdims=True)


def _decimate(igl, V, F, n_target):
    """Edge collapses down to n_target vertices (2 n - 4 faces on a closed genus-0 surface)."""
    U, G, _, _ = igl.decimate(np.asfortranarray(V), np.asfortranarray(F, dtype=np.int32),
                                 max_m=2 * n_target - 4)
    return np.asarray(U, dtype=np.float64), np.asarray(G, dtype=np.int32)


def _parts(V, F, d, P, origin, h):
    """(parts joined, positions of the parts dropped): the parts are the original's connected
    components by shared vertices (Blender's linked parts); one is kept when one of its
    vertices lies in the kept volume or within a voxel of the proxy."""
    from scipy.sparse import coo_matrix  # scipy is optional (pyproject's formats extra): imported on use
    from scipy.sparse.csgraph import connected_components

    n = len(V)
    E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]]])
    _, comp = connected_components(coo_matrix((np.ones(len(E)), (E[:, 0], E[:, 1])), shape=(n, n)),
                                   directed=False)
    ijk = np.clip(np.rint((V - origin) / h).astype(int) + 2, 0, np.array(P.shape) - 1)
    kept = P[tuple(ijk.T)] | (d <= h)
    used = np.zeros(n, bool)
    used[F.ravel()] = True
    parts = np.unique(comp[used])
    keep = np.zeros(comp.max() + 1, bool)
    np.logical_or.at(keep, comp, kept)
    dropped = [V[comp == c].mean(axis=0) for c in parts if not keep[c]]
    return max(int(keep[parts].sum()) - 1, 0), _positions(dropped)


def transfer_map(V, F, proxy_V, proxy_F, proxy_S):
    """The sphere map of the mesh (V, F) from a map of its proxy: each vertex of V takes the
    proxy's map at its closest point on the proxy (barycentric interpolation), normalised.

    Inputs (not modified): V (N, 3), F (M, 3) the original; proxy_V (n, 3), proxy_F (m, 3),
    proxy_S (n, 3) the proxy and its sphere map (unit vectors).
    Returns S (N, 3) float64 unit vectors, one per original vertex.
    """
    igl = _igl()
    V = _validate.points(V, "V")
    _validate.faces(F, len(V))
    pV = _validate.points(proxy_V, "proxy_V")
    pF = _validate.faces(proxy_F, len(pV), "proxy_F").astype(np.int64)
    pS = _validate.unit_vectors(proxy_S, "proxy_S")
    if pS.shape != pV.shape:
        raise SpharmError(f"proxy_S has shape {pS.shape}, proxy_V has {pV.shape}: they must correspond")
    _, I, B = _closest(igl, V, pV, pF)
    return _interpolate(pF, pS, I, B)


def folded_faces(F, S):
    """Faces of F whose sphere triangle on S turns against the orientation most faces have
    (the triple product's sign), and faces collapsed to a point or a line: (folded, collapsed)."""
    S = np.asarray(S, dtype=np.float64)
    F = np.asarray(F)
    t = np.einsum("ij,ij->i", S[F[:, 0]], np.cross(S[F[:, 1]], S[F[:, 2]]))
    major = 1.0 if (t > 0).sum() >= (t < 0).sum() else -1.0
    return int((t * major < 0).sum()), int((t == 0).sum())


def sphere_map(V, F, proxy=DEFAULT_PROXY, progress=None, *, resolution=None, target_vertices=None,
               **options):
    """A sphere map of any mesh (V, F), one unit vector per vertex.

    proxy  "auto": the certified map of parameterize when (V, F) passes check_mesh and has at
             most {large} vertices, else "always"'s;
           "always": the map of a genus0_proxy (resolution, target_vertices), transferred;
           "never": parameterize alone (a mesh that fails check_mesh raises MeshError).
    options go to parameterize (method, length_weight, ...); progress(fraction) -> bool
    cancels when it returns False.
    Returns (S, proxy): proxy None for the certified map, else the Proxy used, its map in
    proxy.S and in its report: reason (why a proxy), transfer_folded and transfer_collapsed
    (original faces the transferred map folds or collapses). The choice is logged on the
    "spharm_tools" logger.
    """
    if proxy not in PROXY_MODES:
        raise SpharmError(f"unknown proxy {proxy!r}: choose one of {', '.join(PROXY_MODES)}")
    if proxy == "never":
        return parameterize(V, F, progress=progress, **options), None
    if proxy == "auto":
        V = _validate.points(V, "V")
        F = _validate.faces(F, len(V))
        if len(V) > DEFAULTS["large"]:
            reason = f"{len(V)} vertices, above {DEFAULTS['large']}: a decimated proxy is mapped"
        else:
            try:  # parameterize checks the mesh first (natively, once) and names any defect
                S = parameterize(V, F, progress=progress, **options)
                log.info("sphere_map: clean genus-0 mesh of %d vertices: certified map", len(V))
                return S, None
            except MeshError as e:
                reason = str(e)
    if proxy == "always":
        reason = "proxy='always'"
    part = (lambda a, b: None) if progress is None else \
        (lambda a, b: lambda f: progress(a + (b - a) * f))
    p = genus0_proxy(V, F, resolution, target_vertices, progress=part(0.0, 0.3))
    p.S = parameterize(p.V, p.F, progress=part(0.3, 1.0), **options)
    S = _interpolate(p.F, p.S, *p.closest)  # transfer_map, on the closest points already found
    F = _validate.faces(F, len(S))
    if p.turned is not None:  # judged on the faces oriented alike
        F = np.where(p.turned[:, None], F[:, ::-1], F)
    folded, collapsed = folded_faces(F, S)
    p.report.update(reason=reason, transfer_folded=folded, transfer_collapsed=collapsed)
    log.info("sphere_map: %s; proxy of %d vertices (distance mean %.4g, max %.4g), map "
             "transferred to %d vertices (%d faces folded)", reason, len(p.V),
             p.report["distance_mean"], p.report["distance_max"], len(S), folded)
    return S, p


sphere_map.__doc__ = sphere_map.__doc__.format(**DEFAULTS)
