"""PLY meshes, ascii and binary (either byte order), parsed here: meshio reads past a PLY body
that is shorter than its header says and allocates what any header asks for. Written binary
through meshio (float64: a round trip is exact). Vertices are kept exactly as listed.
"""
from pathlib import Path

import numpy as np

from ..errors import SpharmError
from . import _mesh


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
            elements.append((t[1], _mesh.count(t[2], path, n, f"element {t[1]!r}"), [], n))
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
                    m = _mesh.numbers(t[k:k + 1], int, path, n, f"the {pname!r} list length")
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


def _read(path):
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
        V = np.array([_mesh.numbers([v["x"], v["y"], v["z"]], float, path, n, "vertex coordinates")
                      for n, v in body["vertex"]], dtype=np.float64).reshape(-1, 3)
        faces = [_mesh.numbers(f[flist], int, path, n, "face indices") for n, f in body.get("face", [])]
        _mesh.check_polygons(path, faces, len(V), [f"line {n}" for n, _ in body.get("face", [])])
        return V, _mesh.fans(faces)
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
        _mesh.check_polygons(path, P, len(V), None)
        return V, [_mesh.fan(P)]
    faces = [f[flist].astype(np.int64).tolist() for f in fb]
    _mesh.check_polygons(path, faces, len(V), None)
    return V, _mesh.fans(faces)


def read_mesh(path):
    return _mesh.finish(path, *_read(path))


def write_mesh(path, V, F):
    meshio = _mesh.meshio_module("writing PLY")
    meshio.ply.write(str(path), meshio.Mesh(V, [("triangle", F)]))
