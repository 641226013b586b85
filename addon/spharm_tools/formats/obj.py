"""Wavefront OBJ meshes: vertices and faces read (texture and normal indices ignored), written
with 17 significant digits (a round trip is exact). Vertices are kept exactly as listed, in
order: vertex order carries correspondence (fsaverage, landmarks).
"""
import numpy as np

from ..errors import SpharmError
from . import _mesh


def _read(path):
    """Wavefront OBJ: "v x y z [w | r g b]" and "f i[/t[/n]] ..." lines (1-based; negative
    indices count back from the last vertex defined so far); everything else is ignored."""
    V, faces, where = [], [], []
    for n, t in _mesh.lines(path):
        if t[0] == "v":
            if len(t) < 4:
                raise SpharmError(f"cannot read OBJ file {path}: line {n}: vertex {len(V) + 1} has "
                                  f"{len(t) - 1} coordinates, expected 3 (x y z)")
            V.append(_mesh.numbers(t[1:4], float, path, n, "vertex coordinates"))
        elif t[0] == "f":
            idx = _mesh.numbers([c.split("/", 1)[0] for c in t[1:]], int, path, n, "face indices")
            if 0 in idx:
                raise SpharmError(f"cannot read OBJ file {path}: line {n}: face index 0 "
                                  "(OBJ indices start at 1)")
            faces.append([i - 1 if i > 0 else len(V) + i for i in idx])
            where.append(n)
    for n, face in zip(where, faces):
        if not all(0 <= i < len(V) for i in face):
            raise SpharmError(f"cannot read OBJ file {path}: line {n}: a face refers to a vertex "
                              f"outside 1..{len(V)} (the file defines {len(V)} vertices)")
    return np.array(V, dtype=np.float64).reshape(len(V), 3), _mesh.fans(faces)


def read_mesh(path):
    return _mesh.finish(path, *_read(path))


def write_mesh(path, V, F):
    with open(path, "w") as fh:
        np.savetxt(fh, V, fmt="v %.17g %.17g %.17g")
        np.savetxt(fh, F + 1, fmt="f %d %d %d")
