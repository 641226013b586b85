"""STL meshes, binary or ascii (read only). STL stores a triangle soup: its corners are welded
where their positions are exactly equal, in order of first appearance.
"""
from pathlib import Path

import numpy as np

from ..errors import SpharmError
from . import _mesh


def _read(path):
    """STL, binary (80-byte header, uint32 count, 50 bytes per triangle: exactly) or ascii
    ("solid" ... "vertex x y z" ... "endsolid"); corners welded by exact position."""
    raw = Path(path).read_bytes()
    if len(raw) == 0:
        raise SpharmError(f"cannot read {path}: the file is empty (0 bytes)")
    if len(raw) >= 84:
        n = int(np.frombuffer(raw, "<u4", 1, 80)[0])
        if len(raw) == 84 + 50 * n:
            rec = np.frombuffer(raw, np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]), n, 84)
            return _weld(path, rec["v"].reshape(-1, 3).astype(np.float64))
    text = raw.decode("latin-1")
    if not text.lstrip().startswith("solid"):
        n = int(np.frombuffer(raw, "<u4", 1, 80)[0]) if len(raw) >= 84 else None
        what = (f"its header announces {n} triangles ({84 + 50 * n} bytes), the file has {len(raw)}"
                if n is not None else f"it is {len(raw)} bytes, less than a binary STL header")
        raise SpharmError(f"cannot read {path}: not an ascii STL (no 'solid') and not a binary one: {what}")
    corners, facets, open_loop = [], 0, 0
    for n, ln in enumerate(text.splitlines(), 1):
        t = ln.split()
        if not t:
            continue
        if t[0] == "vertex":
            if len(t) != 4:
                raise SpharmError(f"cannot read {path}: line {n}: 'vertex' needs 3 coordinates")
            corners.append(_mesh.numbers(t[1:], float, path, n, "vertex coordinates"))
            open_loop += 1
        elif t[0] == "facet":
            facets += 1
        elif t[0] == "endloop":
            if open_loop != 3:
                raise SpharmError(f"cannot read {path}: line {n}: facet {facets - 1} has {open_loop} "
                                  "vertices, expected 3")
            open_loop = 0
    if open_loop or len(corners) != 3 * facets:
        raise SpharmError(f"cannot read {path}: {facets} facets but {len(corners)} vertices "
                          "(a facet is cut short)")
    return _weld(path, np.array(corners, dtype=np.float64).reshape(-1, 3))


def _weld(path, corners):
    """Triangle soup (3k, 3) -> (V, [F]): exactly equal positions merged, first-seen order."""
    if len(corners) == 0:
        return np.empty((0, 3)), []
    _, first, inverse = np.unique(corners, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return corners[first[order]], [rank[inverse.ravel()].reshape(-1, 3)]


def read_mesh(path):
    return _mesh.finish(path, *_read(path))
