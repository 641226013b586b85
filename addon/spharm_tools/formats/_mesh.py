"""What the mesh parsers share (ply, obj, off, stl, vtkio): meshio on demand, the polygon ->
triangle fan rule, the text tokenizer, header counts and the polygon check.

Readers trust no header: every count is checked against the size of the file before anything
is allocated, the body must hold exactly what the header announces (no more, no less), and a
refusal names the file, the element and the line (text) or byte offset (binary) at fault.
Polygons are split into triangle fans (v0, vi, vi+1), in file order.
"""
import numpy as np

from ..errors import SpharmError


def meshio_module(purpose):
    """meshio, or a SpharmError saying that `purpose` needs it."""
    try:
        import meshio
    except ImportError:  # pragma: no cover - meshio is a dependency; Blender may lack it
        raise SpharmError(f"{purpose} needs the meshio package: "
                          "pip install meshio (or apt install python3-meshio)") from None
    return meshio


def fan(polygons):
    """(k, n) polygons -> (k * (n - 2), 3) triangles, each polygon's fan in order."""
    P = np.asarray(polygons)
    n = P.shape[1]
    if n < 3:
        return np.empty((0, 3), np.int64)
    j = np.arange(1, n - 1)
    return np.stack([np.repeat(P[:, :1], n - 2, axis=1), P[:, j], P[:, j + 1]],
                    axis=2).reshape(-1, 3)


def fans(faces):
    """Polygons (lists of indices) -> (M, 3) triangles: one fan per run of equal sizes."""
    blocks, start = [], 0
    for k in range(1, len(faces) + 1):
        if k == len(faces) or len(faces[k]) != len(faces[start]):
            blocks.append(fan(faces[start:k]))
            start = k
    return blocks


def lines(path):
    """(line number, tokens) of the non-empty lines of a text mesh file, '#' comments removed."""
    with open(path, "r", encoding="latin-1") as fh:
        return [(n, t) for n, t in enumerate((ln.split("#", 1)[0].split() for ln in fh), 1) if t]


def numbers(tokens, kind, path, line, what):
    try:
        return [kind(t) for t in tokens]
    except ValueError:
        raise SpharmError(f"{path} line {line}: {what} must be numbers, got {' '.join(tokens)!r}") from None


def count(token, path, line, what):
    """A non-negative element count from a header."""
    try:
        n = int(token)
    except ValueError:
        n = -1
    if n < 0:
        raise SpharmError(f"{path} line {line}: the {what} count must be a non-negative integer, "
                          f"got {token!r}")
    return n


def check_polygons(path, faces, nv, where):
    """Faces must have 3 or more corners, each one of the nv vertices the header declares:
    anything else means the body does not hold what the header says (e.g. face bytes read as
    vertices, or vertex bytes as faces). `where` names each face's line (None: its row)."""
    if isinstance(faces, np.ndarray):  # polygons of one size: find the first bad row at once
        bad = np.flatnonzero(((faces < 0) | (faces >= nv)).any(axis=1)) if faces.shape[1] >= 3 else [0]
        faces = faces[bad[:1]] if len(bad) else []
        where = [f"element 'face' row {int(bad[0])}"] if len(bad) else where
    for r, f in enumerate(faces):
        at = where[r] if where else f"element 'face' row {r}"
        if len(f) < 3:
            raise SpharmError(f"{path}: {at}: a face with {len(f)} corners (3 or more needed): the "
                              "header's counts do not match the body")
        bad = [int(i) for i in f if not 0 <= i < nv]
        if bad:
            raise SpharmError(f"{path}: {at}: face corner {bad[0]} is not one of the {nv} vertices "
                              "the header declares")


def finish(path, V, blocks):
    """(V, F) of a parsed file: the fans of `blocks` as one (M, 3) int32 array; a file without
    faces, or with indices beyond 32 bits, is refused."""
    F = np.concatenate(blocks) if blocks else np.empty((0, 3), np.int64)
    if len(F) == 0:
        raise SpharmError(f"{path} has no faces ({len(V)} vertices): a surface mesh is needed")
    if F.min() < np.iinfo(np.int32).min or F.max() > np.iinfo(np.int32).max:
        raise SpharmError(f"{path} has face indices beyond 32 bits")
    return np.ascontiguousarray(V), np.ascontiguousarray(F, dtype=np.int32)
