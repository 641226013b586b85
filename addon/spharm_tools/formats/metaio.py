"""MetaIO .meta triangle meshes (ITK's MetaMesh text form, as SPHARM-PDM writes them).

Written here because no maintained Python library reads MetaIO meshes: ITK's and SimpleITK's
Python readers take MetaIO images (.mha/.mhd), and itk.meshread has no MetaIO mesh reader.

A file is a header of `Key = value` lines, then `Points =` followed by NPoints rows
`id x y z`, then `CellType = TRI`, `NCells = M`, `Cells =` and M rows `id a b c` (0-based point
ids). A scene wrapper (`ObjectType = Scene`, `NObjects = 1`) may come first. Only ASCII meshes
(`BinaryData = False`) of triangles with an identity TransformMatrix and zero Offset are read;
anything else is refused by name. SPHARM-PDM's _para.meta is such a mesh whose points are
its map's unit vectors (same ids as the _surf.meta).
"""
import numpy as np

from ..errors import SpharmError


def _header(lines, i, stop):
    """Key = value pairs from line i up to a key in `stop`; returns (dict, index of that line)."""
    h = {}
    while i < len(lines):
        key, eq, val = lines[i].partition("=")
        if not eq:
            raise SpharmError(f"expected 'Key = value' at line {i + 1}, found {lines[i][:40]!r}")
        key, val = key.strip(), val.strip()
        if key in stop:
            return h, key, val, i
        h[key] = val
        i += 1
    raise SpharmError(f"missing '{' or '.join(stop)} =' section")


def _block(lines, i, n, what):
    """n rows of 4 numbers starting at line i."""
    rows = lines[i:i + n]
    if len(rows) < n:
        raise SpharmError(f"truncated: {n} {what} announced, {len(rows)} found")
    try:
        A = np.array([r.split() for r in rows], dtype=np.float64)
    except ValueError:
        bad = next(k for k, r in enumerate(rows) if len(r.split()) != 4 or not _numeric(r))
        raise SpharmError(f"{what} row {bad} (line {i + bad + 1}) is not 'id and 3 numbers': "
                          f"{rows[bad][:60]!r}") from None
    if A.ndim != 2 or A.shape[1] != 4:
        raise SpharmError(f"{what} rows must hold an id and 3 numbers")
    return A


def _numeric(r):
    try:
        [float(t) for t in r.split()]
        return True
    except ValueError:
        return False


def _int(h, key, default=None):
    try:
        return int(h[key]) if key in h else default
    except ValueError:
        raise SpharmError(f"'{key} = {h[key]}' is not an integer") from None


def parse(text):
    """(points (N, 3), point ids (N,), triangles (M, 3) as point ids) of a MetaIO mesh."""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    h, key, _, i = _header(lines, 0, ("Points",))
    if h.get("ObjectType") != "Mesh":
        raise SpharmError("not a MetaIO mesh (no 'ObjectType = Mesh')")
    if h.get("BinaryData", "False").lower() == "true":
        raise SpharmError("binary MetaIO meshes are not supported; write it with BinaryData = False")
    T = h.get("TransformMatrix")
    if T is not None and T.split() and [float(x) for x in T.split()] != [1, 0, 0, 0, 1, 0, 0, 0, 1]:
        raise SpharmError(f"TransformMatrix {T!r} is not the identity; apply it before export")
    if h.get("Offset") is not None and any(float(x) for x in h["Offset"].split()):
        raise SpharmError(f"Offset {h['Offset']!r} is not zero; apply it before export")
    if _int(h, "NDims", 3) != 3:
        raise SpharmError(f"NDims = {h['NDims']}: only 3-D meshes are read")
    n = _int(h, "NPoints")
    if n is None or n <= 0:
        raise SpharmError("missing or zero NPoints")
    P = _block(lines, i + 1, n, "points")
    h2, key, val, j = _header(lines, i + 1 + n, ("Cells",))
    if h2.get("CellType", "TRI") != "TRI":
        raise SpharmError(f"CellType = {h2['CellType']}: only triangle meshes (TRI) are read")
    m = _int(h2, "NCells")
    if m is None or m <= 0:
        raise SpharmError("missing or zero NCells")
    Cc = _block(lines, j + 1, m, "cells")
    tail = lines[j + 1 + m:]
    if tail and not tail[0].partition("=")[1]:
        raise SpharmError(f"more cell rows than NCells = {m} (line {j + 2 + m})")
    return P[:, 1:], P[:, 0], Cc[:, 1:]


def read(path):
    try:
        text = path.read_text(encoding="latin-1")
        P, ids, cells = parse(text)
    except (SpharmError, ValueError) as e:
        raise SpharmError(f"cannot read MetaIO mesh {path}: {e}") from None
    if np.any(ids != np.round(ids)) or np.any(cells != np.round(cells)):
        raise SpharmError(f"{path}: point and cell ids must be integers")
    ids = ids.astype(np.int64)
    order = np.argsort(ids, kind="stable")
    if len(np.unique(ids)) != len(ids):
        raise SpharmError(f"{path}: point ids repeat")
    # Cells name point ids; map them to row indices (ids are 0..N-1 in files SPHARM-PDM writes).
    pos = np.searchsorted(ids[order], cells.astype(np.int64))
    pos = np.clip(pos, 0, len(ids) - 1)
    F = order[pos]
    if np.any(ids[F] != cells):
        bad = int(np.flatnonzero((ids[F] != cells).any(axis=1))[0])
        raise SpharmError(f"{path}: cell {bad} names a point id that is not in the file")
    return P, F


def read_mesh(path):
    return read(path)


def read_sphere(path):
    return read(path)[0]


def write_mesh(path, V, F):
    """An ASCII MetaIO mesh in SPHARM-PDM's layout, coordinates with 17 significant digits."""
    head = ["ObjectType = Scene", "NDims = 3", "NObjects = 1", "ObjectType = Mesh", "NDims = 3",
            "BinaryData = False", "TransformMatrix = 1 0 0 0 1 0 0 0 1", "Offset = 0 0 0",
            "CenterOfRotation = 0 0 0", "ElementSpacing = 1 1 1", "PointType = MET_FLOAT",
            "PointDataType = MET_FLOAT", "CellDataType = MET_FLOAT", "NCellTypes = 1",
            "PointDim = ID x y ...", f"NPoints = {len(V)}", "Points = "]
    with open(path, "w", encoding="ascii") as fh:
        fh.write("\n".join(head) + "\n")
        np.savetxt(fh, np.column_stack([np.arange(len(V)), V]), fmt=["%d"] + ["%.17g"] * 3)
        fh.write(f"\nCellType = TRI\nNCells = {len(F)}\nCells = \n")
        np.savetxt(fh, np.column_stack([np.arange(len(F)), F]), fmt="%d")
