"""VTK meshes: legacy .vtk (POLYDATA or UNSTRUCTURED_GRID, ascii or binary) and XML .vtu
through meshio; XML PolyData .vtp through the `vtk` package when it is installed (meshio has
no .vtp reader, and vtk is a large optional install: pip install vtk).

Polygons are split into triangle fans in file order; vertices are kept in file order.
Writing: .vtk and .vtu through meshio (float64 points, exact round trip), .vtp through vtk.
"""
import numpy as np

from ..errors import SpharmError
from ..mesh_io import _fan  # the polygon -> triangle fan rule of every mesh reader


def _meshio():
    try:
        import meshio
    except ImportError:  # pragma: no cover - meshio is a dependency; Blender may lack it
        raise SpharmError("VTK files need the meshio package: pip install meshio "
                          "(or apt install python3-meshio)") from None
    return meshio


def _vtk(path):
    try:
        import vtk
        from vtk.util import numpy_support
    except ImportError:
        raise SpharmError(f"{path}: VTK XML PolyData (.vtp) needs the vtk package (pip install "
                          f"vtk), or save the mesh as legacy .vtk") from None
    return vtk, numpy_support


def read_mesh(path):
    if path.suffix.lower() == ".vtp":
        return _read_vtp(path)
    meshio = _meshio()
    reader = meshio.vtk if path.suffix.lower() == ".vtk" else meshio.vtu
    try:
        m = reader.read(str(path))
    except Exception as e:  # meshio raises ReadError, ValueError, struct.error...
        raise SpharmError(f"cannot read VTK file {path}: {type(e).__name__}: {e}") from None
    V = np.asarray(m.points, dtype=np.float64)
    if V.ndim != 2 or V.shape[1] != 3:
        raise SpharmError(f"{path} has points of shape {V.shape}, expected (N, 3)")
    blocks = [_fan(c.data) for c in m.cells if c.type in ("triangle", "quad", "polygon")
              and c.data.ndim == 2]
    return V, np.concatenate(blocks) if blocks else np.empty((0, 3), np.int64)


def write_mesh(path, V, F):
    if path.suffix.lower() == ".vtp":
        return _write_vtp(path, V, F)
    meshio = _meshio()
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
    blocks = [_fan(conn[np.add.outer(off[:-1][sizes == s], np.arange(s))])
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
