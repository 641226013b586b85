"""VTK meshes: legacy .vtk and XML .vtu through meshio, except legacy POLYDATA (what VTK,
SPHARM-PDM and SlicerSALT write), which meshio 5 refuses and which is read here (ASCII or
BINARY; POINTS and POLYGONS, classic counts-first cells or the 5.1 OFFSETS/CONNECTIVITY
layout; other sections are skipped); XML PolyData .vtp through the `vtk` package when it is
installed (meshio has no .vtp reader, and vtk is a large optional install: pip install vtk).

Polygons are split into triangle fans in file order; vertices are kept in file order.
Writing: .vtk and .vtu through meshio (float64 points, exact round trip), .vtp through vtk.
"""
import numpy as np

from ..errors import SpharmError
from ._mesh import fan, fans, meshio_module  # fan: the polygon -> triangle fan rule of every mesh reader


def _vtk(path):
    try:
        import vtk
        from vtk.util import numpy_support
    except ImportError:
        raise SpharmError(f"{path}: VTK XML PolyData (.vtp) needs the vtk package (pip install "
                          f"vtk), or save the mesh as legacy .vtk") from None
    return vtk, numpy_support


_VTK_TYPES = {"float": ">f4", "double": ">f8", "int": ">i4", "unsigned_int": ">u4",
              "long": ">i8", "vtktypeint64": ">i8", "vtktypeint32": ">i4", "short": ">i2",
              "unsigned_short": ">u2", "unsigned_char": ">u1", "char": ">i1"}


class _Legacy:
    """Cursor over a legacy VTK file's bytes: header lines and ASCII or BINARY arrays."""

    def __init__(self, raw, binary):
        self.raw, self.pos, self.binary = raw, 0, binary

    def line(self):
        while self.pos < len(self.raw):
            end = self.raw.find(b"\n", self.pos)
            end = len(self.raw) if end < 0 else end
            ln, self.pos = self.raw[self.pos:end].strip(), end + 1
            if ln:
                return ln.decode("latin-1")
        return None

    def array(self, n, vtype):
        if vtype not in _VTK_TYPES:
            raise SpharmError(f"data type {vtype!r} is not supported")
        dt = np.dtype(_VTK_TYPES[vtype])
        if self.binary:
            if self.pos + n * dt.itemsize > len(self.raw):
                raise SpharmError(f"truncated: {n} values of {vtype} announced")
            A = np.frombuffer(self.raw, dt, n, self.pos)
            self.pos += n * dt.itemsize
            return A.astype(dt.newbyteorder("="))
        vals = []
        while len(vals) < n:
            ln = self.line()
            if ln is None:
                raise SpharmError(f"truncated: {n} values announced, {len(vals)} found")
            vals.extend(ln.split())
        if len(vals) != n:
            raise SpharmError(f"{len(vals)} values where {n} were announced")
        return np.array(vals, dtype=np.float64 if dt.kind == "f" else np.int64)


def _read_polydata(path, raw):
    head = raw.split(b"\n", 3)
    if len(head) < 4:
        raise SpharmError("truncated header")
    cur = _Legacy(raw, head[2].strip().upper() == b"BINARY")
    cur.line(), cur.line(), cur.line()
    V, polys = None, []
    while (ln := cur.line()) is not None:
        t = ln.split()
        key = t[0].upper()
        if key == "DATASET":
            continue
        if key == "POINTS":
            V = cur.array(3 * int(t[1]), t[2].lower()).reshape(-1, 3).astype(np.float64)
        elif key in ("POLYGONS", "TRIANGLE_STRIPS", "VERTICES", "LINES"):
            n, size = int(t[1]), int(t[2])
            nxt = cur.pos
            probe = cur.line()
            if probe is not None and probe.split()[0].upper() == "OFFSETS":  # VTK 5.1 layout
                off = cur.array(n, probe.split()[1].lower()).astype(np.int64)
                ct = cur.line().split()
                conn = cur.array(size, ct[1].lower()).astype(np.int64)
                cells = [conn[a:b] for a, b in zip(off[:-1], off[1:])]
            else:
                cur.pos = nxt
                flat = cur.array(size, "int").astype(np.int64)
                cells, i = [], 0
                while i < len(flat):
                    cells.append(flat[i + 1:i + 1 + flat[i]])
                    i += 1 + flat[i]
            if key == "POLYGONS":
                polys += cells
            elif key == "TRIANGLE_STRIPS" and cells:
                raise SpharmError("triangle strips are not supported; save triangles instead")
        elif key in ("POINT_DATA", "CELL_DATA", "FIELD", "METADATA"):
            break  # attributes follow: the geometry is complete
        else:
            raise SpharmError(f"unexpected section {t[0]!r}")
    if V is None:
        raise SpharmError("no POINTS section")
    blocks = fans([list(c) for c in polys])
    return V, np.concatenate(blocks) if blocks else np.empty((0, 3), np.int64)


def read_mesh(path):
    if path.suffix.lower() == ".vtp":
        return _read_vtp(path)
    if path.suffix.lower() == ".vtk":
        raw = path.read_bytes()
        if b"POLYDATA" in raw[:1024].upper():
            try:
                return _read_polydata(path, raw)
            except (SpharmError, ValueError, IndexError, AttributeError) as e:
                raise SpharmError(f"cannot read VTK POLYDATA file {path}: {e}") from None
    meshio = meshio_module("VTK files")
    reader = meshio.vtk if path.suffix.lower() == ".vtk" else meshio.vtu
    try:
        m = reader.read(str(path))
    except Exception as e:  # meshio raises ReadError, ValueError, struct.error...
        raise SpharmError(f"cannot read VTK file {path}: {type(e).__name__}: {e}") from None
    V = np.asarray(m.points, dtype=np.float64)
    if V.ndim != 2 or V.shape[1] != 3:
        raise SpharmError(f"{path} has points of shape {V.shape}, expected (N, 3)")
    blocks = [fan(c.data) for c in m.cells if c.type in ("triangle", "quad", "polygon")
              and c.data.ndim == 2]
    return V, np.concatenate(blocks) if blocks else np.empty((0, 3), np.int64)


def write_mesh(path, V, F):
    if path.suffix.lower() == ".vtp":
        return _write_vtp(path, V, F)
    meshio = meshio_module("VTK files")
    writer = meshio.vtk if path.suffix.lower() == ".vtk" else meshio.vtu
    writer.write(str(path), meshio.Mesh(V, [("triangle", F)]))


def _read_vtp(path):
    vtk, ns = _vtk(path)
    r = vtk.vtkXMLPolyDataReader()
    if not r.CanReadFile(str(path)):
        raise SpharmError(f"{path} is not a VTK XML PolyData file")
    r.SetFileName(str(path))
    r.Update()
    pd = r.GetOutput()
    if pd is None or pd.GetNumberOfPoints() == 0:
        raise SpharmError(f"cannot read VTK XML PolyData {path}: no points (truncated?)")
    V = ns.vtk_to_numpy(pd.GetPoints().GetData()).astype(np.float64)
    polys = pd.GetPolys()
    off = ns.vtk_to_numpy(polys.GetOffsetsArray()).astype(np.int64)
    conn = ns.vtk_to_numpy(polys.GetConnectivityArray()).astype(np.int64)
    sizes = np.diff(off)
    blocks = [fan(conn[np.add.outer(off[:-1][sizes == s], np.arange(s))])
              for s in np.unique(sizes) if s >= 3]
    return V, np.concatenate(blocks) if blocks else np.empty((0, 3), np.int64)


def _write_vtp(path, V, F):
    vtk, ns = _vtk(path)
    pts = vtk.vtkPoints()
    pts.SetData(ns.numpy_to_vtk(np.ascontiguousarray(V), deep=True))
    cells = vtk.vtkCellArray()
    cells.SetData(ns.numpy_to_vtk(np.arange(0, 3 * len(F) + 1, 3, dtype=np.int64), deep=True),
                  ns.numpy_to_vtk(np.ascontiguousarray(F, dtype=np.int64).ravel(), deep=True))
    pd = vtk.vtkPolyData()
    pd.SetPoints(pts)
    pd.SetPolys(cells)
    w = vtk.vtkXMLPolyDataWriter()
    w.SetFileName(str(path))
    w.SetInputData(pd)
    if not w.Write():
        raise SpharmError(f"vtk could not write {path}")
