"""Generated cohorts with a known correspondence (tests and benchmarks).

make_cohort(V, F, folder, n, ...) writes n deformed copies of the mesh (V, F): subject i is
    X_i = R_i (x + a * f_i(x) n(x)) + t_i      for every vertex x of the base mesh,
with f_i a smooth random scalar field (a few low-frequency sinusoids of the position, in
units of the shape's RMS radius), n(x) a smooth unit normal field (the base mesh's vertex
normals averaged over the nearest vertices, defined everywhere), R_i a random rotation,
t_i a random shift, and its vertices (and faces) in a random order. The true correspondent
of a base point x in subject i, in the base frame, is x + a f_i(x) n(x) (deformation(i, x)).
The displacement is along the normal because a tangential one slides points along the
surface without changing its shape: no shape-based correspondence can (or should) see it.
For the same reason f_i has no pose in it: it is projected (area-weighted least squares on
the base mesh) off the six fields n . e and ((x - c) x n) . e that a small translation or
rotation produces along the normal. Left in, that part of the "deformation" is a pose
change that rigid alignment removes, and the points it slides along the surface would count
as correspondence error that no shape-based method can avoid (pose_free=False keeps it).
"""
import functools
from pathlib import Path

import numpy as np

from ..correspondence import _kabsch
from ..mesh_io import save_mesh
from ..reconstruction import reconstruct, vertex_normals
from ..sampling import icosphere


def random_rotation(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


class Cohort:
    """What make_cohort wrote: manifest path, ids, and the truth (fields, rotations)."""

    def __init__(self, V, F, manifest, ids, params, rotations, shifts, amplitude):
        from scipy.spatial import cKDTree
        self.V, self.F, self.manifest, self.ids = V, F, manifest, ids
        e1, e2 = V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]
        fn = np.cross(e1, e2)                     # area-weighted face normals
        vn = np.zeros_like(V)
        for k in range(3):
            np.add.at(vn, F[:, k], fn)
        self._normals = vn / np.linalg.norm(vn, axis=1, keepdims=True)
        area = np.zeros(len(V))                   # vertex areas: a third of each face's
        np.add.at(area, F.ravel(), np.repeat(np.linalg.norm(fn, axis=1) / 6, 3))
        self._sqrt_area = np.sqrt(area)
        self._tree = cKDTree(V)
        self.params, self.rotations, self.shifts, self.amplitude = params, rotations, shifts, amplitude
        self.center = V.mean(axis=0)
        self.scale = float(np.sqrt(((V - self.center) ** 2).sum(axis=1).mean()))

    def normal(self, X, k=8):
        """The smooth unit normal field at base-frame points X (k, 3): inverse-distance
        average of the nearest base vertices' normals."""
        d, j = self._tree.query(np.asarray(X), k=k)
        w = 1 / np.maximum(d, 1e-12 * self.scale)
        n = np.einsum("pk,pkc->pc", w, self._normals[j])
        return n / np.linalg.norm(n, axis=1, keepdims=True)

    def _pose_fields(self, X, n):
        """(k, 6): the normal components of unit translations and rotations at X."""
        return np.hstack([n, np.cross((np.asarray(X) - self.center) / self.scale, n)])

    def field(self, i, X):
        """f_i(X) n(X) (k, 3): the unit-amplitude displacement of subject i at base-frame
        points X."""
        W, ph, A, pose = self.params[i]
        n = self.normal(X)
        f = self._waves(X, W, ph, A) - self._pose_fields(X, n) @ pose
        return (f * self.scale)[:, None] * n

    def _waves(self, X, W, ph, A):
        """The raw scalar field sin(Z W^T + ph) A at X, Z = (X - c) / scale."""
        return np.sin((np.asarray(X) - self.center) / self.scale @ W.T + ph) @ A

    @functools.cached_property
    def _pose_basis(self):
        """The pose fields at the base vertices, area-weighted (the same for every subject)."""
        return self._pose_fields(self.V, self.normal(self.V)) * self._sqrt_area[:, None]

    def pose_part(self, W, ph, A):
        """The six coefficients of the pose fields in the raw field (_waves), by
        area-weighted least squares on the base mesh."""
        f = self._waves(self.V, W, ph, A) * self._sqrt_area
        return np.linalg.lstsq(self._pose_basis, f, rcond=None)[0]

    def deformation(self, i, X):
        """The true correspondents, in the base frame, of base-frame points X in subject i."""
        return np.asarray(X) + self.amplitude[i] * self.field(i, X)


def make_cohort(V, F, folder, n, *, amplitude=0.15, waves=3, frequency=1.5, seed=0,
                groups=("a", "b"), shuffle=True, fmt=".ply", pose_free=True):
    """Write n subjects (subject i has amplitude[i] = amplitude, subject 0 included) and a
    manifest.csv (id, mesh, group, age) into folder. Returns a Cohort."""
    rng = np.random.default_rng(seed)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    V = np.asarray(V, float)
    F = np.asarray(F)
    ids, params, rots, shifts, amps = [], [], [], [], []
    lines = ["id,mesh,group,age"]
    coh = Cohort(V, F, folder / "manifest.csv", ids, params, rots, shifts, amps)
    for i in range(n):
        W = rng.normal(size=(waves, 3)) * frequency
        ph = rng.uniform(0, 2 * np.pi, waves)
        A = rng.normal(size=waves) / np.sqrt(waves)
        params.append((W, ph, A, coh.pose_part(W, ph, A) if pose_free else np.zeros(6)))
        amps.append(float(amplitude))
        R = random_rotation(rng)
        t = rng.normal(size=3) * coh.scale
        rots.append(R)
        shifts.append(t)
        X = coh.deformation(i, V) @ R.T + t
        Fi = F
        if shuffle:
            perm = rng.permutation(len(V))
            inv = np.empty_like(perm)
            inv[perm] = np.arange(len(V))
            X, Fi = X[perm], inv[F][rng.permutation(len(F))]
        sid = f"s{i:02d}"
        save_mesh(folder / f"{sid}{fmt}", X, Fi)
        ids.append(sid)
        lines.append(f"{sid},{sid}{fmt},{groups[i % len(groups)]},{20 + i}")
    (folder / "manifest.csv").write_text("\n".join(lines) + "\n")
    return coh


def _closest_on_triangles(P, A, B, C):
    """Closest points to P (..., 3) on the triangles (A, B, C) (..., 3): barycentric
    coordinates (..., 3) and squared distances (...). Inside the triangle it is the plane's
    foot; outside, the nearest of the three edges' clamped projections."""
    def on_edge(X, Y):
        d = Y - X
        t = np.clip(np.einsum("...i,...i", P - X, d) / np.maximum(np.einsum("...i,...i", d, d), 1e-300), 0, 1)
        return t, np.sum((X + t[..., None] * d - P) ** 2, axis=-1)
    e0, e1, w = B - A, C - A, P - A
    d00, d01, d11 = (np.einsum("...i,...i", a, b) for a, b in ((e0, e0), (e0, e1), (e1, e1)))
    d20, d21 = np.einsum("...i,...i", w, e0), np.einsum("...i,...i", w, e1)
    den = np.maximum(d00 * d11 - d01 * d01, 1e-300)
    v, u = (d11 * d20 - d01 * d21) / den, (d00 * d21 - d01 * d20) / den
    bary = np.stack([1 - v - u, v, u], axis=-1)
    dist = np.sum((A + v[..., None] * e0 + u[..., None] * e1 - P) ** 2, axis=-1)
    inside = (v >= 0) & (u >= 0) & (v + u <= 1)
    dist = np.where(inside, dist, np.inf)
    for (i, j), (X, Y) in zip(((0, 1), (1, 2), (2, 0)), ((A, B), (B, C), (C, A))):
        t, d = on_edge(X, Y)
        b = np.zeros(bary.shape)
        b[..., i], b[..., j] = 1 - t, t
        better = d < dist
        bary = np.where(better[..., None], b, bary)
        dist = np.where(better, d, dist)
    return bary, dist


class TriangleSurface:
    """Closest points on the triangle mesh (V, F), searched among the k faces with the
    nearest centroids (a k-d tree on the centroids, built once for many queries)."""

    def __init__(self, V, F, k=12):
        from scipy.spatial import cKDTree
        self.T = np.asarray(V, float)[F]                    # (M, 3 corners, 3)
        self.k = min(k, len(F))
        self.tree = cKDTree(self.T.mean(axis=1))

    def closest(self, P):
        """(faces (N,), barycentric coordinates (N, 3), distances (N,)) for P (N, 3)."""
        P = np.asarray(P, float)
        _, cand = self.tree.query(P, k=self.k)
        T = self.T[cand]                                    # (N, k, 3 corners, 3)
        bary, d2 = _closest_on_triangles(P[:, None, :], T[:, :, 0], T[:, :, 1], T[:, :, 2])
        best = np.argmin(d2, axis=1)
        rows = np.arange(len(P))
        return cand[rows, best], bary[rows, best], np.sqrt(d2[rows, best])


def closest_points(P, V, F, k=12):
    """Closest points to P (N, 3) on the triangle mesh (V, F): TriangleSurface(V, F, k).closest(P)."""
    return TriangleSurface(V, F, k).closest(P)


def _on_mesh(X, F, faces, bary):
    """The mesh points of vertex positions X (N, 3) given by faces (P,) and barycentric
    coordinates (P, 3) (the same points on any mesh with the faces F)."""
    return np.einsum("pk,pkc->pc", bary, X[F[faces]])


def correspondence_error(cohort, i, points, template_points):
    """How well correspondence points of subject i recover the known correspondence.

    points (P, 3): subject i's correspondence points; template_points (P, 3): the template's
    points at the same sample index, in the base frame (the template being the base mesh).
    Each template point is placed on the base mesh (its nearest point x); its true
    correspondent is the same mesh point on subject i's deformed mesh. The subject's points,
    rigidly fitted onto the true correspondents, are placed on that deformed mesh in turn and
    read back as base-mesh points x'. Returns RMS values of: |x' - x| (the sliding error:
    the correspondence itself), the subject points' distance off its deformed mesh (the
    surface fit: truncation of the expansion, not correspondence), and the deformation
    |truth - x| (the scale both are judged by)."""
    V, F = cohort.V, cohort.F
    Vd = cohort.deformation(i, V)
    fY, bY, _ = closest_points(template_points, V, F)
    x, truth = _on_mesh(V, F, fY, bY), _on_mesh(Vd, F, fY, bY)
    P = np.asarray(points, float)
    Ro, t = _kabsch(P, truth, np.ones(len(P)))
    fP, bP, off = closest_points(P @ Ro.T + t, Vd, F)
    rms = lambda d: float(np.sqrt(np.mean(d ** 2)))
    return (rms(np.linalg.norm(_on_mesh(V, F, fP, bP) - x, axis=1)), rms(off),
            rms(np.linalg.norm(truth - x, axis=1)))


# ------------------------------------------------------------------ planted bump (issue 11)
def ellipsoid(S, bend=0.0):
    """The base shape at unit vectors S (P, 3): the ellipsoid of semi-axes 2, 1.3, 0.9, and
    with bend > 0 bent along its long axis (y += bend x^2, z += bend (0.6 x^2 - 0.3 y^2)).
    The plain ellipsoid has three 180-degree symmetries: aligned to a template without the
    bump, a subject's bump may land in any of four places (bench/results/planted_bump.md).
    The bend leaves it none, as anatomy has none."""
    X = np.asarray(S, float) * np.array([2.0, 1.3, 0.9])
    if bend:
        x2 = S[:, 0] ** 2
        X = X + bend * np.stack([np.zeros(len(S)), x2, 0.6 * x2 - 0.3 * S[:, 1] ** 2], axis=1)
    return X


def smooth_fields(S, rng, n, scale, degree=3):
    """n random smooth vector fields (n, P, 3) at unit vectors S: each coordinate a random
    polynomial of degree <= `degree` (1, 2 or 3) in x, y, z (3, 8 or 12 terms, coefficients
    N(0, scale^2))."""
    x, y, z = np.asarray(S, float).T
    basis = np.stack([x, y, z, x * y, y * z, z * x, x * x - y * y, 3 * z * z - 1,
                      x * y * z, x ** 3, y ** 3, z ** 3], axis=1)[:, :{1: 3, 2: 8, 3: 12}[degree]]
    coef = rng.normal(scale=scale, size=(n, basis.shape[1], 3))
    return np.einsum("pj,njd->npd", basis, coef)


def cap_angle(S, centre):
    """Angle (P,) between unit vectors S and the unit vector centre."""
    return np.arccos(np.clip(np.asarray(S) @ centre, -1, 1))


def bump(S, centre, radius, profile="plateau"):
    """Height (P,) of the bump at unit vectors S. profile "plateau": 1 inside the cap
    `radius` around centre, cosine taper to 0 at 1.3 radius; "gaussian": a Gaussian cap of
    standard deviation `radius` (in angle), 1 at the centre."""
    if profile == "gaussian":
        return np.exp(-0.5 * (cap_angle(S, centre) / radius) ** 2)
    x = np.clip((cap_angle(S, centre) - radius) / (0.3 * radius), 0, 1)
    return 0.5 * (1 + np.cos(np.pi * x))


# How far from the centre a bump's points count as far (a multiple of its radius): beyond
# the plateau's taper (1.3 radii), and beyond 3 standard deviations of a Gaussian (1% of
# its height), so that nothing planted is left there to find.
FAR = {"plateau": 2.0, "gaussian": 3.0}
# The planted region: where the bump reaches this share of its peak (half its height).
PLANTED_LEVEL = 0.5


BUMP_CENTRE = np.array([0.3, 0.5, 0.8]) / np.linalg.norm([0.3, 0.5, 0.8])


class PlantedCohort:
    """What planted_bump_cohort wrote: manifest, the icosphere (V, F) the subjects were
    generated on, each subject's generated vertices X (V's order), vertex order (new
    vertex i is generated vertex order[i]), group, and the bump's centre, radius and
    profile (see `bump`)."""

    def __init__(self, manifest, V, F, X, orders, rotations, groups, centre, radius, profile="plateau"):
        self.manifest, self.V, self.F, self.X, self.orders = manifest, V, F, X, orders
        self.rotations, self.groups = rotations, np.asarray(groups)
        self.centre, self.radius, self.profile = centre, radius, profile

    def truth(self, study, template_index=0):
        """For the sampling points of a study whose template is subject template_index:
        the distance of each template point to the template's mesh (P,), the generating
        sphere point of its nearest vertex (P, 3) and every subject's true correspondent
        there (n, P, 3)."""
        from scipy.spatial import cKDTree
        frame = study.template()
        order = self.orders[template_index]
        mesh = self.X[template_index][order] @ self.rotations[template_index].T
        mesh = (mesh - np.asarray(frame["frame_center"])) @ np.asarray(frame["frame_rotation"]).T
        d, k = cKDTree(mesh).query(study.template_points())
        j = order[k]
        return d, self.V[j], np.stack([X[j] for X in self.X])

    def regions(self, where, level=PLANTED_LEVEL):
        """Masks at generating sphere points where: the planted region (bump >= level of its
        peak) and the points far from the bump (over FAR[profile] radii)."""
        return (bump(where, self.centre, self.radius, self.profile) >= level,
                cap_angle(where, self.centre) > FAR[self.profile] * self.radius)

    def score(self, where, significant, level=PLANTED_LEVEL):
        """(points significant, Dice with the planted region, points significant far from
        the bump) for the boolean mask significant at generating sphere points where."""
        planted, far = self.regions(where, level)
        return int(significant.sum()), dice(significant, planted), int(np.sum(significant & far))


def dice(a, b):
    """Dice overlap of two boolean masks (0 when both are empty)."""
    return 2 * np.sum(a & b) / max(np.sum(a) + np.sum(b), 1)


def spread_vertices(V, n):
    """n vertex indices of V spread over it (farthest-point order from vertex 0)."""
    idx = [0]
    d = np.linalg.norm(V - V[0], axis=1)
    for _ in range(n - 1):
        idx.append(int(np.argmax(d)))
        d = np.minimum(d, np.linalg.norm(V - V[idx[-1]], axis=1))
    return np.array(idx)


def planted_bump_cohort(folder, n_per_group, *, noise=0.04, bend=0.5, height=0.3,
                        radius=0.35, level=4, seed=16, landmarks=0, base_coefficients=None,
                        profile="plateau", field_degree=3):
    """Two groups of n_per_group subjects on the icosphere of the given level: the base
    shape (ellipsoid(bend)) plus smooth_fields(noise), group b also the bump of `height`
    along the base's normals (cap of `radius` around BUMP_CENTRE); each subject rotated at
    random and its vertices shuffled. Writes s00.ply... and cohort.csv (id, mesh, group)
    into folder; returns a PlantedCohort. landmarks > 0: that many generating vertices
    spread over the shape (spread_vertices) are every subject's landmarks, carried through
    the shuffle (s00.json..., the manifest's landmarks column; PlantedCohort.landmarks).
    base_coefficients: SPHARM coefficients of another base shape (a hippocampus, say), synthesised at the
    icosphere's vertices and scaled to the bent ellipsoid's RMS radius, so that noise, height
    and radius keep their meaning (PlantedCohort.base holds the base shape used).
    profile: the bump's profile ("plateau" or "gaussian", `radius` then its standard
    deviation); field_degree: the degree of the smooth fields (1, 2 or 3, see
    smooth_fields). The issue-22 cohorts: a hippocampus base, profile="gaussian",
    radius=0.25, field_degree=2 (linear and quadratic fields)."""
    from scipy.spatial.transform import Rotation
    rng = np.random.default_rng(seed)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    V, F = (np.asarray(a) for a in icosphere(level))
    base = ellipsoid(V, bend)
    if base_coefficients is not None:
        other = reconstruct(np.asarray(base_coefficients), V)
        other = other - other.mean(axis=0)
        base = other * _rms_radius(base) / _rms_radius(other)
    normals = vertex_normals(base, F)
    import json
    lm = spread_vertices(V, landmarks) if landmarks else np.zeros(0, int)
    rows, Xs, orders, rotations, groups = ["id,mesh,group" + (",landmarks" if landmarks else "")], [], [], [], []
    for i in range(2 * n_per_group):
        grp = "a" if i < n_per_group else "b"
        X = base + smooth_fields(V, rng, 1, noise, field_degree)[0]
        if grp == "b":
            X = X + height * bump(V, BUMP_CENTRE, radius, profile)[:, None] * normals
        order = rng.permutation(len(V))
        R = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
        save_mesh(str(folder / f"s{i:02d}.ply"), X[order] @ R.T,
                     np.argsort(order)[F].astype(np.int32))
        row = f"s{i:02d},s{i:02d}.ply,{grp}"
        if landmarks:
            new = np.argsort(order)[lm]
            (folder / f"s{i:02d}.json").write_text(json.dumps(
                {f"LM_{k + 1:02d}": int(v) for k, v in enumerate(new)}))
            row += f",s{i:02d}.json"
        rows.append(row)
        Xs.append(X)
        orders.append(order)
        rotations.append(R)
        groups.append(grp)
    manifest = folder / "cohort.csv"
    manifest.write_text("\n".join(rows) + "\n")
    coh = PlantedCohort(manifest, V, F, Xs, orders, rotations, groups, BUMP_CENTRE, radius, profile)
    coh.landmarks, coh.base = lm, base
    return coh


def _rms_radius(X):
    return float(np.sqrt(np.mean(np.sum((X - X.mean(axis=0)) ** 2, axis=1))))
