"""File formats of the field: surfaces, spherical maps, coefficients and label images.

One module per family of formats, each imported on first use (its library may be missing,
in Blender in particular):
  ply, obj, off PLY (ascii, binary), Wavefront OBJ and OFF meshes, parsed here (_mesh: what
                the parsers share); vertices kept exactly as listed, in order
  stl           STL meshes, binary or ascii (read only): corners welded by exact position
  spharmmat     SPHARM-MAT .mat files (scipy.io): _obj/_prm/_des/_reg meshes, maps and fvec;
                _bim/_fix binary images
  spharmpdm     SPHARM-PDM .coef coefficient files (text)
  metaio        MetaIO .meta meshes (SPHARM-PDM's _surf and _para files; text)
  neuroimaging  GIfTI .gii and FreeSurfer geometry (nibabel); NIfTI and Analyze images
  vtkio         VTK legacy .vtk and XML .vtu through meshio; XML PolyData .vtp through vtk
  nrrdio        NRRD .nrrd/.nhdr images through pynrrd
  gipl          GIPL .gipl images (a small reader of the 256-byte header format)

The registry maps a path (or an explicit format name) to its module. Every reader raises
SpharmError naming the file and what is wrong; nothing is written when a writer refuses.
See docs/formats.md for each format's conventions.
"""
import importlib
import re
from pathlib import Path

import numpy as np

from .. import _validate
from ..errors import SpharmError
from ._coefficients import coefficient_array

# name: (module, extensions). Meshes: read_mesh(path) / write_mesh(path, V, F).
MESH_FORMATS = {
    "ply": ("ply", (".ply",)),
    "obj": ("obj", (".obj",)),
    "off": ("off", (".off",)),
    "stl": ("stl", (".stl",)),
    "gifti": ("neuroimaging", (".gii",)),
    "freesurfer": ("neuroimaging", ()),
    "meta": ("metaio", (".meta",)),
    "vtk": ("vtkio", (".vtk", ".vtu", ".vtp")),
    "spharm-mat": ("spharmmat", (".mat",)),
}
# Mesh formats without a writer.
READ_ONLY_MESH_FORMATS = ("stl",)
# The formats parsed here: their readers finish (V, F) themselves (checked_mesh would refuse
# non-finite coordinates at load time, which check_mesh names later for these).
_PARSED_MESH_FORMATS = ("ply", "obj", "off", "stl")
# Coefficients: read_coefficients(path) -> (C, info) / write_coefficients(path, C, **extra).
COEFFICIENT_FORMATS = {
    "spharm-mat": ("spharmmat", (".mat",)),
    "spharm-pdm": ("spharmpdm", (".coef",)),
}
# Label images: read_image(path) -> (data, affine).
IMAGE_FORMATS = {
    "nifti": ("neuroimaging", (".nii", ".nii.gz", ".hdr", ".img")),
    "nrrd": ("nrrdio", (".nrrd", ".nhdr")),
    "gipl": ("gipl", (".gipl",)),
    "spharm-mat": ("spharmmat", (".mat",)),
}

# FreeSurfer surfaces carry no extension: lh.white, rh.sphere.reg, ... (or its magic bytes).
_FREESURFER_NAME = re.compile(r"^[lr]h\.[A-Za-z0-9_.-]+$")
_FREESURFER_MAGIC = b"\xff\xff\xfe"


def _suffix(path):
    name = Path(path).name.lower()
    return ".nii.gz" if name.endswith(".nii.gz") else Path(name).suffix


def _module(name):
    return importlib.import_module(f"{__name__}.{name}")


def _lookup(table, kind, path, format, verb):
    """The module handling `path` in `table` (or the forced `format`)."""
    if format is not None:
        if format not in table:
            raise SpharmError(f"unknown {kind} format {format!r}: expected one of "
                              f"{', '.join(table)}")
        return _module(table[format][0])
    ext = _suffix(path)
    for mod, exts in table.values():
        if ext in exts:
            return _module(mod)
    p = Path(path)
    if kind == "mesh" and (_FREESURFER_NAME.match(p.name) or _sniff_freesurfer(p, verb)):
        return _module("neuroimaging")
    known = sorted({e for _, exts in table.values() for e in exts})
    extra = " or FreeSurfer names such as lh.white (format='freesurfer')" \
        if kind == "mesh" else ""
    raise SpharmError(f"cannot {verb} {str(path)!r}: unknown {kind} format "
                      f"{ext or '(none)'!r}, expected one of {', '.join(known)}{extra}")


def _sniff_freesurfer(p, verb):
    if verb != "read" or not p.is_file():
        return False
    with open(p, "rb") as fh:
        return fh.read(3) == _FREESURFER_MAGIC


def mesh_module(path, format=None, verb="read"):
    """Registry lookup for load_mesh/save_mesh: the module of the format."""
    table = MESH_FORMATS if verb == "read" else \
        {k: v for k, v in MESH_FORMATS.items() if k not in READ_ONLY_MESH_FORMATS}
    mod = _lookup(table, "mesh", path, format, verb)
    if verb == "read":
        _need_file(path, "mesh")
    return mod


def _need_file(path, kind):
    if not Path(path).is_file():
        raise SpharmError(f"no such {kind} file: {str(path)!r}")


def _need_folder(path):
    p = Path(path)
    if not p.parent.is_dir():
        raise SpharmError(f"cannot write {str(p)!r}: folder {str(p.parent)!r} does not exist")


def checked_mesh(path, V, F):
    """(V, F) read from `path` as float64 (N, 3) and int32 (M, 3), with its faces checked."""
    V = np.ascontiguousarray(V, dtype=np.float64)
    if V.ndim != 2 or V.shape[1] != 3 or len(V) == 0:
        raise SpharmError(f"{path} holds no (N, 3) vertex array (got shape {V.shape})")
    if not np.isfinite(V).all():
        raise SpharmError(f"{path} has NaN or Inf vertex coordinates")
    F = np.asarray(F)
    if F.ndim != 2 or F.shape[1] != 3 or len(F) == 0:
        raise SpharmError(f"{path} has no triangles: a surface mesh is needed "
                          f"(faces of shape {F.shape})")
    return V, _validate.faces(F, len(V), f"{path}: faces")


def load_mesh(path, format=None):
    """Read a triangle mesh.

    Inputs:
      path    str or PathLike to a .ply (ascii or binary), .obj, .off or .stl file, or another
              of MESH_FORMATS: .gii, FreeSurfer geometry (lh.white, ...), .meta,
              .vtk/.vtu/.vtp, SPHARM-MAT .mat (vertices, faces)
      format  a name from MESH_FORMATS to override the extension (e.g. "freesurfer")
    Returns (V, F):
      V  (N, 3) float64 vertex positions, in file order (STL: welded, first-seen order)
      F  (M, 3) int32 triangles (polygons split into fans), in file order
    Raises SpharmError for a missing file, an unknown extension, an unreadable file or one
    without faces. The mesh itself is not checked: call check_mesh(V, F).
    """
    p = Path(path)
    return _read_mesh_with(mesh_module(p, format, "read"), p, path)


def _read_mesh_with(mod, p, name=None):
    """(V, F) of p read by the format module `mod` (already looked up); `name` for messages."""
    V, F = mod.read_mesh(p)
    if mod.__name__.rpartition(".")[2] in _PARSED_MESH_FORMATS:
        return V, F
    return checked_mesh(p if name is None else name, V, F)


def save_mesh(path, V, F, format=None):
    """Write a triangle mesh as .ply (binary, via meshio), .obj or .off (ascii, 17 significant
    digits: a round trip through load_mesh is exact), vertices in the given order, or in
    another of MESH_FORMATS but STL (see docs/formats.md for their precision).

    Inputs:
      path    str or PathLike; the extension picks the format (FreeSurfer: a name such as
              lh.white or format="freesurfer")
      V     (N, 3) finite vertex positions (written as float64)
      F     (M, 3) integer triangle indices into V
    Raises SpharmError for an unknown extension, a missing folder or invalid V, F.
    """
    mod = mesh_module(path, format, "write")
    _need_folder(path)
    Va = _validate.points(V, "V")
    mod.write_mesh(Path(path), Va, _validate.faces(F, len(Va), "F"))


def load_sphere(path, V=None, format=None):
    """Read a spherical map stored in a file, as unit vectors.

    Inputs:
      path    a SPHARM-PDM _para.meta, a FreeSurfer ?h.sphere, a SPHARM-MAT .mat (its
              sph_verts), or any mesh format load_mesh reads (its vertices)
      V       optional (N, 3) vertices of the surface the map belongs to: the map must have
              exactly N points, in the same order
      format  forces a mesh format name (see MESH_FORMATS)
    Returns S, (N, 3) float64 unit vectors (the file's points divided by their length; points
      unit to within 4 machine epsilons are returned as stored).
    Raises SpharmError when the file holds no map, a point sits at the centre, the points are
      not on one sphere (radii spread over 1%), or the count differs from V's.
    """
    p = Path(path)
    mod = mesh_module(p, format, "read")
    if hasattr(mod, "read_sphere"):
        P = np.asarray(mod.read_sphere(p), dtype=np.float64)
    else:
        P = _read_mesh_with(mod, p)[0]  # the module found above: no second lookup
    if P.ndim != 2 or P.shape[1] != 3 or len(P) == 0:
        raise SpharmError(f"{p} holds no spherical map (points of shape {P.shape})")
    r = np.linalg.norm(P, axis=1)
    if not np.isfinite(r).all() or r.min() <= 0:
        bad = int(np.flatnonzero(~(r > 0))[0])
        raise SpharmError(f"{p}: map point {bad} is at the centre or not finite")
    spread = (r.max() - r.min()) / r.mean()
    if spread > 1e-2:
        raise SpharmError(f"{p} is not a spherical map: point radii range from {r.min():.6g} to "
                          f"{r.max():.6g} (spread {spread:.1%}); pass the sphere, not the surface")
    if V is not None:
        n = len(_validate.points(V, "V"))
        if n != len(P):
            raise SpharmError(f"{p} maps {len(P)} points but the surface V has {n} vertices: "
                              f"pass the map that belongs to this surface")
    # Points already unit to rounding are kept as stored, so that maps round-trip exactly.
    r = np.where(np.abs(r - 1) <= 4 * np.finfo(float).eps, 1.0, r)
    return np.ascontiguousarray(P / r[:, None])


def load_coefficients(path, format=None):
    """Read SPHARM coefficients, converted to spharm-tools' convention.

    Inputs:
      path    a SPHARM-MAT .mat holding `fvec` (_des, _reg files) or a SPHARM-PDM .coef file
      format  "spharm-mat" or "spharm-pdm" to override the extension
    Returns (C, info):
      C     ((L+1)^2, 3) complex128, row l*l + l + m, complex orthonormal harmonics with the
            Condon-Shortley phase (as sp.expand), for unit vectors of the file's own map
      info  dict: "format", "degree", "path", and format-specific facts (see docs/formats.md)
    """
    mod = _lookup(COEFFICIENT_FORMATS, "coefficient", path, format, "read")
    _need_file(path, "coefficient")
    return mod.read_coefficients(Path(path))


def save_coefficients(path, C, format=None, **extra):
    """Write coefficients (our convention, as load_coefficients returns) in the format of the
    extension: .mat (SPHARM-MAT fvec; extra V=, F=, S= also store vertices, faces, sph_verts,
    making a complete _des file) or .coef (SPHARM-PDM). Raises SpharmError for a shape that
    is not ((L+1)^2, 3), coefficients of a surface that is not real (.coef), or a bad path."""
    mod = _lookup(COEFFICIENT_FORMATS, "coefficient", path, format, "write")
    _need_folder(path)
    mod.write_coefficients(Path(path), coefficient_array(C, "C"), **extra)


def load_segmentation(path, label=None, format=None):
    """Read a label image as a boolean mask and its voxel-to-world affine.

    Inputs:
      path    NIfTI (.nii, .nii.gz), Analyze (.hdr/.img), NRRD (.nrrd, .nhdr), GIPL (.gipl)
              or a SPHARM-MAT _bim/_fix .mat file
      label   the label value to keep; None keeps every nonzero voxel
      format  forces one of IMAGE_FORMATS
    Returns (mask, affine): a boolean 3-D array indexed [i, j, k] and the 4x4 matrix taking
      voxel indices (voxel centres at integers) to world coordinates (see docs/formats.md for
      each format's world frame).
    Raises SpharmError for an image that is not 3-D (a 4-D image needs a single volume), a
      label that no voxel carries (the message lists the labels present), or an empty mask.
    """
    mod = _lookup(IMAGE_FORMATS, "image", path, format, "read")
    _need_file(path, "image")
    data, affine = mod.read_image(Path(path))
    data = np.asarray(data)
    while data.ndim > 3 and data.shape[-1] == 1:
        data = data[..., 0]
    if data.ndim != 3:
        raise SpharmError(f"{path} is a {data.ndim}-D image of shape {data.shape}; a 3-D label "
                          f"image is needed")
    if label is None:
        mask = data != 0
    else:
        mask = data == label
        if not mask.any():
            present = np.unique(data)
            shown = ", ".join(f"{v:g}" for v in present[:20]) + (" ..." if len(present) > 20 else "")
            raise SpharmError(f"{path} has no voxel with label {label!r}; labels present: {shown}")
    if not mask.any():
        raise SpharmError(f"{path} is empty: no nonzero voxel")
    return mask, np.asarray(affine, dtype=np.float64)


# Surface names whose map sits beside them under another name (FreeSurfer and GIfTI sets).
_FS_SURFACES = ("white", "pial", "inflated", "midthickness", "smoothwm", "orig", "graymid")


def companion_map(path):
    """The file holding the spherical map of the surface in `path`, or None: the file itself
    for a SPHARM-MAT .mat with sph_verts; X_para.meta / X_para.vtk beside X_surf.meta /
    X_surf.vtk (SPHARM-PDM); ?h.sphere beside a FreeSurfer ?h.white, ?h.pial, ...; for GIfTI
    the same name with the surface word (white, pial, ...) replaced by 'sphere'."""
    p = Path(path)
    name = p.name
    if p.suffix.lower() == ".mat":
        S = _module("spharmmat").load(p).get("sph_verts")
        return p if S is not None and np.asarray(S).size else None
    candidates = []
    for ext in (".meta", ".vtk"):
        if name.endswith("_surf" + ext):
            candidates.append(p.with_name(name[:-len("_surf" + ext)] + "_para" + ext))
    if _FREESURFER_NAME.match(name) and not name[3:].startswith("sphere"):
        candidates.append(p.with_name(name[:3] + "sphere"))
    if name.lower().endswith(".gii"):
        for word in _FS_SURFACES:
            if word in name:
                candidates.append(p.with_name(name.replace(word, "sphere")))
    return next((c for c in candidates if c.is_file() and c != p), None)
