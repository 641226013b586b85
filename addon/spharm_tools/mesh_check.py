"""Genus-0 mesh validation, the input step of the pipeline (the native core does the work).

check_mesh refuses any mesh a spherical parameterization cannot take and says why and where;
mesh_facts gives the same measurements without refusing (for reports and tests). The checks,
their order and the meaning of each count are documented in native/include/spharm/
mesh_check.hpp.
"""
import numpy as np

from . import _native
from .errors import MeshError

_INT32 = np.iinfo(np.int32)


def _arrays(V, F):
    """(V float64 (N, 3), F int32 (M, 3)) or MeshError for empty/bad_shape/index_out_of_range."""
    try:
        Va = np.asarray(V)
        Fa = np.asarray(F)
    except (TypeError, ValueError) as e:  # ragged nested lists
        raise MeshError(f"V and F must be arrays: {e}", defect="bad_shape") from None
    if Va.size == 0 or Fa.size == 0:
        raise MeshError(f"mesh is empty: V has shape {Va.shape}, F has shape {Fa.shape}",
                        defect="empty")
    if Va.ndim != 2 or Va.shape[1] != 3:
        raise MeshError(f"V must have shape (N, 3), got {Va.shape}", defect="bad_shape")
    if Fa.ndim != 2 or Fa.shape[1] != 3:
        raise MeshError(f"F must have shape (M, 3) (triangles; load_mesh splits polygons), "
                        f"got {Fa.shape}", defect="bad_shape")
    if Va.dtype.kind not in "iuf":
        raise MeshError(f"V must hold real coordinates, got dtype {Va.dtype}", defect="bad_shape")
    if Fa.dtype.kind not in "iu":
        raise MeshError(f"F must hold integer vertex indices, got dtype {Fa.dtype}",
                        defect="bad_shape")
    if Fa.dtype != np.int32:
        # Values past int32 cannot index any vertex; refuse them before the cast wraps them.
        wide = Fa > _INT32.max
        if Fa.dtype.kind == "i":
            wide |= Fa < _INT32.min
        rows = np.flatnonzero(wide.any(axis=1))
        if rows.size:
            raise MeshError(
                f"face indices outside 0..{len(Va) - 1} in {rows.size} faces "
                f"(first at face {rows[0]}: {Fa[rows[0]].tolist()})", defect="index_out_of_range")
    return (np.ascontiguousarray(Va, dtype=np.float64),
            np.ascontiguousarray(Fa, dtype=np.int32))


def mesh_facts(V, F):
    """Every measurement of the mesh check, without refusing the mesh.

    Returns the native result: a dict with "facts" (counts: n_edges, boundary_edges,
    boundary_loops, non_manifold_edges, component_sizes, euler_characteristic, ...),
    "defect" (the first defect's name, "none" when valid), "message" and "elements".
    Raises MeshError only when V or F is empty or not an (N, 3) number / (M, 3) integer array.
    """
    return _native.check_mesh(*_arrays(V, F))


def check_mesh(V, F):
    """Check that (V, F) is a closed, manifold, connected, consistently oriented genus-0
    triangle mesh without loose vertices or zero-area faces (the one validity rule: parameterize
    refuses the same meshes).

    Inputs:
      V  (N, 3) vertex positions (any real dtype; not modified)
      F  (M, 3) integer triangle indices into V (not modified)
    Returns a dict of facts:
      n_vertices, n_faces, n_edges, euler_characteristic (2), genus (0), components (1),
      oriented_outward (signed_volume > 0; an inward-facing mesh is valid, only reported),
      signed_volume, bbox_min, bbox_max (3 floats each), min_face_angle_deg.
    Raises MeshError (a ValueError) for the first defect in the order of mesh_check.hpp, with
      .defect one of "empty", "bad_shape", "non_finite", "coordinate_overflow",
        "index_out_of_range", "repeated_index_faces", "degenerate_faces" (zero area to
        rounding, needles included), "duplicate_faces", "open_boundary", "non_manifold_edge",
        "non_manifold_vertex", "multiple_components", "inconsistent_orientation", "genus",
        "unreferenced_vertices";
      .elements an int array of VERTEX indices to select (always vertices, never faces; empty
        for "empty", "bad_shape", "index_out_of_range" and "genus", where the message names
        the faces or there is no single place to point at);
      a message naming the defect with counts and the first few indices, followed by
        "also found: ..." for any other defects.
    """
    r = mesh_facts(V, F)
    if r["defect"] != "none":
        raise MeshError(r["message"], defect=r["defect"], elements=r["elements"])
    f = r["facts"]
    return {
        "n_vertices": f["n_vertices"],
        "n_faces": f["n_faces"],
        "n_edges": f["n_edges"],
        "euler_characteristic": f["euler_characteristic"],
        "genus": f["genus"],
        "components": len(f["component_sizes"]),
        "oriented_outward": bool(f["signed_volume"] > 0),
        "signed_volume": f["signed_volume"],
        "bbox_min": [float(x) for x in f["bbox_min"]],
        "bbox_max": [float(x) for x in f["bbox_max"]],
        "min_face_angle_deg": f["min_angle_deg"],
    }
