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
"""
from pathlib import Path

import numpy as np

from .pipeline import sp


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
        self.V, self.manifest, self.ids = V, manifest, ids
        e1, e2 = V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]
        fn = np.cross(e1, e2)                     # area-weighted face normals
        vn = np.zeros_like(V)
        for k in range(3):
            np.add.at(vn, F[:, k], fn)
        self._normals = vn / np.linalg.norm(vn, axis=1, keepdims=True)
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

    def field(self, i, X):
        """f_i(X) n(X) (k, 3): the unit-amplitude displacement of subject i at base-frame
        points X."""
        W, ph, A = self.params[i]
        Z = (np.asarray(X) - self.center) / self.scale
        return (np.sin(Z @ W.T + ph) @ A * self.scale)[:, None] * self.normal(X)

    def deformation(self, i, X):
        """The true correspondents, in the base frame, of base-frame points X in subject i."""
        return np.asarray(X) + self.amplitude[i] * self.field(i, X)


def make_cohort(V, F, folder, n, *, amplitude=0.15, waves=3, frequency=1.5, seed=0,
                groups=("a", "b"), shuffle=True, fmt=".ply"):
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
        params.append((W, ph, A))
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
        sp.save_mesh(folder / f"{sid}{fmt}", X, Fi)
        ids.append(sid)
        lines.append(f"{sid},{sid}{fmt},{groups[i % len(groups)]},{20 + i}")
    (folder / "manifest.csv").write_text("\n".join(lines) + "\n")
    return coh


def procrustes_rms(X, Y):
    """RMS distance between point sets X and Y (P, 3) after the best rigid fit of X onto Y."""
    Xc, Yc = X - X.mean(0), Y - Y.mean(0)
    U, _, Wt = np.linalg.svd(Xc.T @ Yc)
    D = np.diag([1, 1, np.sign(np.linalg.det(U @ Wt))])
    return float(np.sqrt((((Xc @ U @ D @ Wt) - Yc) ** 2).sum(axis=1).mean()))
