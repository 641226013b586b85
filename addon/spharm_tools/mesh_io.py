"""Mesh files in and out: PLY (ascii and binary), OBJ, OFF, STL.

Vertices are kept exactly as the file lists them (never merged, reordered or dropped) for
PLY, OBJ and OFF, because vertex order carries correspondence (fsaverage, landmarks). STL
stores a triangle soup, so its corners are welded where their positions are exactly equal, in
order of first appearance. Polygons are split into triangle fans (v0, vi, vi+1), in file
order. PLY and STL go through meshio (imported on first use). OBJ and OFF are done here:
meshio 5's OBJ reader refuses files whose texture-coordinate or normal count differs from the
vertex count (most textured OBJs), and its OFF reader takes only triangles under a bare "OFF"
header (no COFF colours, polygons or counts on the header line).
"""
from pathlib import Path

import numpy as np

from . import _validate
from .errors import SpharmError

READ_FORMATS = (".ply", ".obj", ".off", ".stl")
WRITE_FORMATS = (".ply", ".obj", ".off")


def _meshio():
    try:
        import meshio
    except ImportError:  # pragma: no cover - meshio is a dependency; Blender may lack it
        raise SpharmError("PLY and STL files need the meshio package: "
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


def _tokens(path):
    """Non-empty lines of a text mesh file as token lists, '#' comments removed."""
    with open(path, "r", encoding="latin-1") as fh:
        return [t for t in (ln.split("#", 1)[0].split() for ln in fh) if t]


def _read_off(path):
    """OFF, COFF, NOFF, ... (ascii): "[C][N]OFF [nv nf ne]", nv vertex lines (x y z [extra]),
    nf face lines "n i1 .. in [colour]"."""
    lines = _tokens(path)
    if not lines or not lines[0][0].upper().endswith("OFF"):
        raise SpharmError(f"{path} is not an OFF file (no OFF header)")
    if "BINARY" in (t.upper() for t in lines[0][1:]):
        raise SpharmError(f"{path}: binary OFF is not supported; save it as ascii OFF or PLY")
    try:
        head, body = (lines[0][1:], lines[1:]) if len(lines[0]) > 1 else (lines[1], lines[2:])
        nv, nf = int(head[0]), int(head[1])
        V = np.array([t[:3] for t in body[:nv]], dtype=np.float64).reshape(-1, 3)
        faces = [[int(i) for i in t[1:1 + int(t[0])]] for t in body[nv:nv + nf]]
    except (ValueError, IndexError) as e:
        raise SpharmError(f"cannot read OFF file {path}: {e}") from None
    if len(V) != nv or len(faces) != nf:
        raise SpharmError(f"{path} is truncated: header says {nv} vertices and {nf} faces, "
                          f"found {len(V)} and {len(faces)}")
    return V, _fans(faces)


def _read_obj(path):
    """Wavefront OBJ: "v x y z [...]" and "f i[/t[/n]] ..." lines (1-based; negative indices
    count back from the last vertex defined so far); everything else is ignored."""
    V, faces = [], []
    try:
        for t in _tokens(path):
            if t[0] == "v":
                V.append(t[1:4])
            elif t[0] == "f":
                idx = [int(c.split("/", 1)[0]) for c in t[1:]]
                if 0 in idx:
                    raise ValueError("face index 0 (OBJ indices start at 1)")
                faces.append([i - 1 if i > 0 else len(V) + i for i in idx])
        V = np.array(V, dtype=np.float64).reshape(-1, 3)
    except ValueError as e:
        raise SpharmError(f"cannot read OBJ file {path}: {e}") from None
    return V, _fans(faces)


def _read_meshio(path, ext):
    meshio = _meshio()
    try:
        # The format's own reader: meshio.read() calls sys.exit on a ReadError (fatal in Blender).
        m = getattr(meshio, ext[1:]).read(str(path))
    except Exception as e:  # meshio raises ReadError, AssertionError, ValueError, ...
        raise SpharmError(f"cannot read {path}: {type(e).__name__}: {e}") from e
    V = np.asarray(m.points, dtype=np.float64).reshape(len(m.points), -1)
    if V.shape[1] != 3:
        raise SpharmError(f"{path} has {V.shape[1]}-D points, expected 3-D")
    return V, [_fan(c.data) for c in m.cells if c.type in ("triangle", "quad", "polygon")]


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
    read = {".off": _read_off, ".obj": _read_obj}.get(ext)
    V, blocks = read(p) if read else _read_meshio(p, ext)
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
        meshio = _meshio()
        meshio.ply.write(str(p), meshio.Mesh(Va, [("triangle", Fa)]))
    else:
        with open(p, "w") as fh:
            _write_text(fh, ext, Va, Fa)
