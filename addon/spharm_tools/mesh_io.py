"""Mesh files in and out: PLY (ascii and binary), OBJ, OFF, STL.

Vertices are kept exactly as the file lists them (never merged, reordered or dropped) for
PLY, OBJ and OFF, because vertex order carries correspondence (fsaverage, landmarks). STL
stores a triangle soup, so its corners are welded where their positions are exactly equal, in
order of first appearance. Polygons are split into triangle fans (v0, vi, vi+1), in file
order.

Readers trust no header: every count is checked against the size of the file before anything
is allocated, the body must hold exactly what the header announces (no more, no less), and a
refusal names the file, the element and the line (text) or byte offset (binary) at fault. All
four formats are parsed here (meshio is used only to write PLY): meshio reads past a PLY body
that is shorter than its header says, allocates what any header asks for, and its OBJ and OFF
readers refuse common files (textured OBJs, COFF colours, polygons).
"""
from pathlib import Path

import numpy as np

from . import _validate
from .errors import SpharmError

READ_FORMATS = (".ply", ".obj", ".off", ".stl")
WRITE_FORMATS = (".ply", ".obj", ".off")


def meshio_module(purpose):
    """meshio, or a SpharmError saying that `purpose` needs it."""
    try:
        import meshio
    except ImportError:  # pragma: no cover - meshio is a dependency; Blender may lack it
        raise SpharmError(f"{purpose} needs the meshio package: "
                          "pip install meshio (or apt install python3-meshio)") from None
    return meshio


def _format(path, formats, verb):
    ext = Path(path).suffix.lower()
    if ext not in formats:
        raise SpharmError(f"cannot {verb} {str(path)!r}: unknown mesh format {ext or '(none)'!r}, "
                          f"expected one of {', '.join(formats)}")
    return ext


def _fan(polygons):
    """(k, n) polygons -> (k * (n - 2), 3) triangles, each polygon's fan in order."""
    P = np.asarray(polygons)
    n = P.shape[1]
    if n < 3:
        return np.empty((0, 3), np.int64)
    j = np.arange(1, n - 1)
    return np.stack([np.repeat(P[:, :1], n - 2, axis=1), P[:, j], P[:, j + 1]],
                    axis=2).reshape(-1, 3)


def _fans(faces):
    """Polygons (lists of indices) -> (M, 3) triangles: one fan per run of equal sizes."""
    blocks, start = [], 0
    for k in range(1, len(faces) + 1):
        if k == len(faces) or len(faces[k]) != len(faces[start]):
            blocks.append(_fan(faces[start:k]))
            start = k
    return blocks


def _lines(path):
    """(line number, tokens) of the non-empty lines of a text mesh file, '#' comments removed."""
    with open(path, "r", encoding="latin-1") as fh:
        return [(n, t) for n, t in enumerate((ln.split("#", 1)[0].split() for ln in fh), 1) if t]


def _numbers(tokens, kind, path, line, what):
    try:
        return [kind(t) for t in tokens]
    except ValueError:
        raise SpharmError(f"{path} line {line}: {what} must be numbers, got {' '.join(tokens)!r}") from None


def _count(token, path, line, what):
    """A non-negative element count from a header."""
    try:
        n = int(token)
    except ValueError:
        n = -1
    if n < 0:
        raise SpharmError(f"{path} line {line}: the {what} count must be a non-negative integer, "
                          f"got {token!r}")
    return n


# ---------------------------------------------------------------- OFF

def _read_off(path):
    """OFF, COFF, NOFF, ... (ascii): "[C][N]OFF [nv nf ne]", nv vertex lines (x y z [extra]),
    nf face lines "n i1 .. in [colour]", nothing after them."""
    lines = _lines(path)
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
    nv, nf = _count(head[0], path, hline, "vertex"), _count(head[1], path, hline, "face")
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
        V[i] = _numbers(t[:3], float, path, n, "vertex coordinates")
    faces = []
    for i, (n, t) in enumerate(body[nv:]):
        k = _numbers(t[:1], int, path, n, "the face's corner count")[0]
        if k < 0 or len(t) < 1 + k:
            raise SpharmError(f"{path} line {n}: face {i} announces {k} corners but lists {len(t) - 1}")
        faces.append(_numbers(t[1:1 + k], int, path, n, "face indices"))
    _check_polygons(path, faces, nv, [f"line {n}" for n, _ in body[nv:]])
    return V, _fans(faces)


# ---------------------------------------------------------------- OBJ

def _read_obj(path):
    """Wavefront OBJ: "v x y z [w | r g b]" and "f i[/t[/n]] ..." lines (1-based; negative
    indices count back from the last vertex defined so far); everything else is ignored."""
    V, faces, where = [], [], []
    for n, t in _lines(path):
        if t[0] == "v":
            if len(t) < 4:
                raise SpharmError(f"cannot read OBJ file {path}: line {n}: vertex {len(V) + 1} has "
                                  f"{len(t) - 1} coordinates, expected 3 (x y z)")
            V.append(_numbers(t[1:4], float, path, n, "vertex coordinates"))
        elif t[0] == "f":
            idx = _numbers([c.split("/", 1)[0] for c in t[1:]], int, path, n, "face indices")
            if 0 in idx:
                raise SpharmError(f"cannot read OBJ file {path}: line {n}: face index 0 "
                                  "(OBJ indices start at 1)")
            faces.append([i - 1 if i > 0 else len(V) + i for i in idx])
            where.append(n)
    for n, face in zip(where, faces):
        if not all(0 <= i < len(V) for i in face):
            raise SpharmError(f"cannot read OBJ file {path}: line {n}: a face refers to a vertex "
                              f"outside 1..{len(V)} (the file defines {len(V)} vertices)")
    return np.array(V, dtype=np.float64).reshape(len(V), 3), _fans(faces)


# ---------------------------------------------------------------- PLY

_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2",
              "int16": "i2", "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4",
              "uint": "u4", "uint32": "u4", "float": "f4", "float32": "f4", "double": "f8",
              "float64": "f8"}
_PLY_FORMATS = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}


def _ply_header(path, raw):
    """(format, [(element, count, [(name, type, list count type or None)], line)], body start)."""
    end = raw.find(b"end_header")
    if not raw.startswith(b"ply") or end < 0:
        raise SpharmError(f"cannot read {path}: not a PLY file (no 'ply' ... 'end_header' header)")
    nl = raw.find(b"\n", end)
    start = len(raw) if nl < 0 else nl + 1
    fmt, elements = None, []
    for n, line in enumerate(raw[:end].decode("latin-1").splitlines(), 1):
        t = line.split()
        if not t or t[0] in ("ply", "comment", "obj_info"):
            continue
        if t[0] == "format":
            if len(t) < 2 or t[1] not in _PLY_FORMATS:
                raise SpharmError(f"cannot read {path}: line {n}: unknown PLY format {line!r}")
            fmt = t[1]
        elif t[0] == "element" and len(t) == 3:
            elements.append((t[1], _count(t[2], path, n, f"element {t[1]!r}"), [], n))
        elif t[0] == "property" and elements:
            if len(t) == 5 and t[1] == "list" and t[2] in _PLY_TYPES and t[3] in _PLY_TYPES:
                elements[-1][2].append((t[4], _PLY_TYPES[t[3]], _PLY_TYPES[t[2]]))
            elif len(t) == 3 and t[1] in _PLY_TYPES:
                elements[-1][2].append((t[2], _PLY_TYPES[t[1]], None))
            else:
                raise SpharmError(f"cannot read {path}: line {n}: bad PLY property {line!r}")
        else:
            raise SpharmError(f"cannot read {path}: line {n}: unexpected PLY header line {line!r}")
    if fmt is None:
        raise SpharmError(f"cannot read {path}: the PLY header has no format line")
    return fmt, elements, start


def _ply_ascii(path, raw, elements, start):
    """{element: list of rows (token lists)} of an ascii PLY body, counts checked exactly."""
    first = raw[:start].count(b"\n") + 1  # line number of the body's first line
    rows = [(n, ln.split()) for n, ln in enumerate(raw[start:].decode("latin-1").splitlines(), first)]
    rows = [r for r in rows if r[1]]
    need = sum(c for _, c, _, _ in elements)
    if need > len(rows):
        name, count, _, hline = next(e for e in elements if e[1])
        raise SpharmError(f"{path} is truncated: its header announces {need} rows "
                          f"(element {name!r} {count} at line {hline}, ...) but only {len(rows)} "
                          "data lines follow")
    if need < len(rows):
        n, t = rows[need]
        raise SpharmError(f"{path} line {n}: data after the {need} rows the header announces "
                          f"({' '.join(t[:6])!r}): a count in the header is too small")
    out, at = {}, 0
    for name, count, props, _ in elements:
        got = []
        for n, t in rows[at:at + count]:
            vals, k = {}, 0
            for pname, ptype, ctype in props:
                if ctype is None:
                    if k >= len(t):
                        raise SpharmError(f"{path} line {n}: element {name!r} row is missing property {pname!r}")
                    vals[pname] = t[k]
                    k += 1
                else:
                    m = _numbers(t[k:k + 1], int, path, n, f"the {pname!r} list length")
                    if not m or m[0] < 0 or k + 1 + m[0] > len(t):
                        raise SpharmError(f"{path} line {n}: element {name!r} list {pname!r} is "
                                          "shorter than its length says")
                    vals[pname] = t[k + 1:k + 1 + m[0]]
                    k += 1 + m[0]
            if k != len(t):
                raise SpharmError(f"{path} line {n}: element {name!r} row has {len(t) - k} values "
                                  "more than its properties")
            got.append((n, vals))
        out[name] = got
        at += count
    return out


def _ply_binary(path, raw, elements, start, order):
    """{element: structured array or list of dicts} of a binary PLY body; every count is
    checked against the bytes left before it is read."""
    out, at = {}, start
    for name, count, props, hline in elements:
        fixed = sum(np.dtype(t).itemsize if c is None else np.dtype(c).itemsize for _, t, c in props)
        if count * fixed > len(raw) - at:  # the least each row takes: refuse before allocating
            raise SpharmError(f"{path}: header line {hline} says element {name!r} {count}, but only "
                              f"{len(raw) - at} bytes are left at byte offset {at} "
                              f"(room for at most {(len(raw) - at) // max(fixed, 1)})")
        if all(c is None for _, _, c in props):
            dt = np.dtype([(p, order + t) for p, t, _ in props])
            out[name] = np.frombuffer(raw, dt, count, at)
            at += count * dt.itemsize
            continue
        # Lists: all of one length (the common case) read in one go, else row by row.
        rows = _ply_rows_uniform(raw, props, count, at, order)
        if rows is None:
            rows, at = _ply_rows_any(path, raw, name, props, count, at, order)
        else:
            rows, at = rows
        out[name] = rows
    if at != len(raw):
        raise SpharmError(f"{path}: {len(raw) - at} bytes after the last element at byte offset "
                          f"{at}: a count in the header is too small")
    return out


def _ply_rows_uniform(raw, props, count, at, order):
    """(structured rows, end offset) when every list has the length of the first row's, else None."""
    if count == 0:
        return np.zeros(0, [("_", "u1")]), at
    fields, off = [], at
    for p, t, c in props:
        if c is None:
            fields.append((p, order + t))
            off += np.dtype(t).itemsize
        else:
            if off + np.dtype(c).itemsize > len(raw):
                return None
            m = int(np.frombuffer(raw, order + c, 1, off)[0])
            fields += [(p + "#n", order + c), (p, order + t, (m,))]
            off += np.dtype(c).itemsize + m * np.dtype(t).itemsize
    dt = np.dtype(fields)
    if count * dt.itemsize > len(raw) - at:
        return None
    rows = np.frombuffer(raw, dt, count, at)
    for p, t, c in props:
        if c is not None and not np.all(rows[p + "#n"] == dt[p].shape[0]):
            return None
    return rows, at + count * dt.itemsize


def _ply_rows_any(path, raw, name, props, count, at, order):
    """Rows one by one (lists of mixed lengths); a list running past the end is refused."""
    rows = []
    for r in range(count):
        vals = {}
        for p, t, c in props:
            if c is None:
                size = np.dtype(t).itemsize
                if at + size > len(raw):
                    raise SpharmError(f"{path} is truncated: element {name!r} row {r} ends past the "
                                      f"end of the file (byte offset {at})")
                vals[p] = np.frombuffer(raw, order + t, 1, at)[0]
                at += size
            else:
                cs = np.dtype(c).itemsize
                if at + cs > len(raw):
                    raise SpharmError(f"{path} is truncated: element {name!r} row {r} ends past the "
                                      f"end of the file (byte offset {at})")
                m = int(np.frombuffer(raw, order + c, 1, at)[0])
                at += cs
                size = m * np.dtype(t).itemsize
                if m < 0 or at + size > len(raw):
                    raise SpharmError(f"{path}: element {name!r} row {r}: list {p!r} of {m} items at "
                                      f"byte offset {at - cs} runs past the end of the file")
                vals[p] = np.frombuffer(raw, order + t, m, at)
                at += size
        rows.append(vals)
    return rows, at


def _read_ply(path):
    """PLY, ascii or binary: element 'vertex' with x, y, z; element 'face' with a list
    'vertex_indices' (or 'vertex_index'); other elements and properties are skipped."""
    raw = Path(path).read_bytes()
    fmt, elements, start = _ply_header(path, raw)
    names = [e[0] for e in elements]
    if "vertex" not in names:
        raise SpharmError(f"cannot read {path}: the PLY header declares no 'vertex' element")
    vprops = [p for p, _, _ in elements[names.index("vertex")][2]]
    if not {"x", "y", "z"} <= set(vprops):
        raise SpharmError(f"cannot read {path}: PLY vertices need properties x, y, z, got {', '.join(vprops)}")
    flist = None
    if "face" in names:
        lists = [p for p, _, c in elements[names.index("face")][2] if c is not None]
        flist = next((p for p in ("vertex_indices", "vertex_index") if p in lists), None)
        if flist is None:
            raise SpharmError(f"cannot read {path}: PLY faces need a list property vertex_indices")
    if fmt == "ascii":
        body = _ply_ascii(path, raw, elements, start)
        V = np.array([_numbers([v["x"], v["y"], v["z"]], float, path, n, "vertex coordinates")
                      for n, v in body["vertex"]], dtype=np.float64).reshape(-1, 3)
        faces = [_numbers(f[flist], int, path, n, "face indices") for n, f in body.get("face", [])]
        _check_polygons(path, faces, len(V), [f"line {n}" for n, _ in body.get("face", [])])
        return V, _fans(faces)
    body = _ply_binary(path, raw, elements, start, _PLY_FORMATS[fmt])
    vb = body["vertex"]
    if isinstance(vb, np.ndarray):
        V = np.stack([np.asarray(vb[k], dtype=np.float64) for k in "xyz"], axis=1).reshape(-1, 3)
    else:  # vertices with a list property, read row by row
        V = np.array([[r[k] for k in "xyz"] for r in vb], dtype=np.float64).reshape(-1, 3)
    fb = body.get("face")
    if fb is None:
        return V, []
    if isinstance(fb, np.ndarray):
        P = fb[flist].astype(np.int64) if len(fb) else np.zeros((0, 3), np.int64)
        _check_polygons(path, P, len(V), None)
        return V, [_fan(P)]
    faces = [f[flist].astype(np.int64).tolist() for f in fb]
    _check_polygons(path, faces, len(V), None)
    return V, _fans(faces)


def _check_polygons(path, faces, nv, where):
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


# ---------------------------------------------------------------- STL

def _read_stl(path):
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
            corners.append(_numbers(t[1:], float, path, n, "vertex coordinates"))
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


def load_mesh(path, format=None):
    """Read a triangle mesh.

    Inputs:
      path    str or PathLike to a .ply (ascii or binary), .obj, .off or .stl file, or one of
              spharm_tools.formats.MESH_FORMATS: .gii, FreeSurfer geometry (lh.white, ...),
              .meta, .vtk/.vtu/.vtp, SPHARM-MAT .mat (vertices, faces)
      format  a name from formats.MESH_FORMATS to override the extension (e.g. "freesurfer")
    Returns (V, F):
      V  (N, 3) float64 vertex positions, in file order (STL: welded, first-seen order)
      F  (M, 3) int32 triangles (polygons split into fans), in file order
    Raises SpharmError for a missing file, an unknown extension, an unreadable file or one
    without faces. The mesh itself is not checked: call check_mesh(V, F).
    """
    p = Path(path)
    from . import formats  # the interchange formats; imported here, they import this module
    if formats.mesh_module(p, format, "read", builtin=READ_FORMATS) is not None:
        return formats.read_mesh(p, format)
    ext = _format(p, READ_FORMATS, "read")
    if not p.is_file():
        raise SpharmError(f"no such mesh file: {str(p)!r}")
    read = {".off": _read_off, ".obj": _read_obj, ".ply": _read_ply, ".stl": _read_stl}[ext]
    V, blocks = read(p)
    F = np.concatenate(blocks) if blocks else np.empty((0, 3), np.int64)
    if len(F) == 0:
        raise SpharmError(f"{p} has no faces ({len(V)} vertices): a surface mesh is needed")
    if F.min() < np.iinfo(np.int32).min or F.max() > np.iinfo(np.int32).max:
        raise SpharmError(f"{p} has face indices beyond 32 bits")
    return np.ascontiguousarray(V), np.ascontiguousarray(F, dtype=np.int32)


def _write_text(fh, ext, V, F):
    if ext == ".off":
        fh.write(f"OFF\n{len(V)} {len(F)} 0\n")
        np.savetxt(fh, V, fmt="%.17g")
        np.savetxt(fh, np.column_stack([np.full(len(F), 3), F]), fmt="%d")
    else:
        np.savetxt(fh, V, fmt="v %.17g %.17g %.17g")
        np.savetxt(fh, F + 1, fmt="f %d %d %d")


def save_mesh(path, V, F, format=None):
    """Write a triangle mesh as .ply (binary, via meshio), .obj or .off (ascii, 17 significant
    digits: a round trip through load_mesh is exact), vertices in the given order, or in one
    of formats.MESH_FORMATS (see docs/formats.md for their precision).

    Inputs:
      path    str or PathLike; the extension picks the format (FreeSurfer: a name such as
              lh.white or format="freesurfer")
      V     (N, 3) finite vertex positions (written as float64)
      F     (M, 3) integer triangle indices into V
    Raises SpharmError for an unknown extension, a missing folder or invalid V, F.
    """
    p = Path(path)
    from . import formats
    if formats.mesh_module(p, format, "write", builtin=WRITE_FORMATS) is not None:
        return formats.write_mesh(p, V, F, format)
    ext = _format(p, WRITE_FORMATS, "write")
    if not p.parent.is_dir():
        raise SpharmError(f"cannot write {str(p)!r}: folder {str(p.parent)!r} does not exist")
    Va = _validate.points(V, "V")
    Fa = _validate.faces(F, len(Va), "F")
    if ext == ".ply":
        meshio = meshio_module("writing PLY")
        meshio.ply.write(str(p), meshio.Mesh(Va, [("triangle", Fa)]))
    else:
        with open(p, "w") as fh:
            _write_text(fh, ext, Va, Fa)
