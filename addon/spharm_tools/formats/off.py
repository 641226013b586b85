"""OFF meshes (ascii): COFF, NOFF, ... read; written with 17 significant digits (a round
trip is exact). Vertices are kept exactly as listed, in order.
"""
import numpy as np

from ..errors import SpharmError
from . import _mesh


def _read(path):
    """OFF, COFF, NOFF, ... (ascii): "[C][N]OFF [nv nf ne]", nv vertex lines (x y z [extra]),
    nf face lines "n i1 .. in [colour]", nothing after them."""
    lines = _mesh.lines(path)
    if not lines or not lines[0][1][0].upper().endswith("OFF"):
        raise SpharmError(f"{path} is not an OFF file (no OFF header)")
    if "BINARY" in (t.upper() for t in lines[0][1][1:]):
        raise SpharmError(f"{path}: binary OFF is not supported; save it as ascii OFF or PLY")
    if len(lines[0][1]) > 1:
        (hline, head), body = (lines[0][0], lines[0][1][1:]), lines[1:]
    elif len(lines) > 1:
        (hline, head), body = lines[1], lines[2:]
    else:
        raise SpharmError(f"{path} line {lines[0][0]}: the OFF header has no vertex and face counts")
    if len(head) < 2:
        raise SpharmError(f"{path} line {hline}: the OFF counts line needs 'nv nf [ne]', got {' '.join(head)!r}")
    nv, nf = _mesh.count(head[0], path, hline, "vertex"), _mesh.count(head[1], path, hline, "face")
    if nv + nf > len(body):  # one line each, checked before anything is allocated
        raise SpharmError(f"{path} is truncated: header (line {hline}) says {nv} vertices and {nf} "
                          f"faces, but only {len(body)} lines follow")
    if nv + nf < len(body):
        n, t = body[nv + nf]
        raise SpharmError(f"{path} line {n}: data after the {nv} vertices and {nf} faces the header "
                          f"(line {hline}) announces: {' '.join(t[:6])!r}; fix the counts")
    V = np.empty((nv, 3))
    for i, (n, t) in enumerate(body[:nv]):
        if len(t) < 3:
            raise SpharmError(f"{path} line {n}: vertex {i} has {len(t)} coordinates, expected 3")
        V[i] = _mesh.numbers(t[:3], float, path, n, "vertex coordinates")
    faces = []
    for i, (n, t) in enumerate(body[nv:]):
        k = _mesh.numbers(t[:1], int, path, n, "the face's corner count")[0]
        if k < 0 or len(t) < 1 + k:
            raise SpharmError(f"{path} line {n}: face {i} announces {k} corners but lists {len(t) - 1}")
        faces.append(_mesh.numbers(t[1:1 + k], int, path, n, "face indices"))
    _mesh.check_polygons(path, faces, nv, [f"line {n}" for n, _ in body[nv:]])
    return V, _mesh.fans(faces)


def read_mesh(path):
    return _mesh.finish(path, *_read(path))


def write_mesh(path, V, F):
    with open(path, "w") as fh:
        fh.write(f"OFF\n{len(V)} {len(F)} 0\n")
        np.savetxt(fh, V, fmt="%.17g")
        np.savetxt(fh, np.column_stack([np.full(len(F), 3), F]), fmt="%d")
