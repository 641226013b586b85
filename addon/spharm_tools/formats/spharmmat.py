"""SPHARM-MAT .mat files (MATLAB v5, through scipy.io).

Variables, as SPHARM-MAT's stages write them:
  _obj, _prm, _des, _reg   vertices (N, 3) (any numeric type; voxel-corner coordinates for
                           surfaces made from images), faces (M, 3) 1-based, sph_verts (N, 3)
                           (its map; CALD maps are normalised here), fvec ((L+1)^2, 3) complex
  _bim, _fix               bim (3-D, nonzero inside), origin (1, 3), vxsize (1, 3)

Coefficients: SPHARM-MAT uses the same basis as spharm-tools (complex orthonormal harmonics
with the Condon-Shortley phase, theta = acos(z), phi = atan2(y, x), rows l = 0.., m = -l..l),
so a full `fvec` converts to C unchanged. Files that SPHARM-MAT made by importing SPHARM-PDM
results (e.g. _PDM_reg.mat) hold a half spectrum instead: rows m < 0 all zero, row m = 0 the
SPHARM-PDM a_l0 and rows m > 0 its pair as a_lm^cos + i a_lm^sin (see spharmpdm);
from_spharmmat recognises that form and reads it as those SPHARM-PDM coefficients:
c_lm = conj(fvec_lm) / 2, c_l,-m = (-1)^m conj(c_lm). to_spharmmat writes the full form.

Images: voxel (i, j, k) (0-based) spans origin + vxsize * [i, i + 1] in SPHARM-MAT's frame (its
surfaces put vertices on voxel corners origin + vxsize * k), so the affine takes voxel centres
to origin + vxsize * (i + 1/2).
"""
import numpy as np

from .. import _validate
from ..errors import SpharmError
from ._coefficients import coefficient_array


def _sio():
    import scipy.io
    return scipy.io


def load(path):
    """The variables of a .mat file as a dict (MATLAB v4-v7; v7.3 is HDF5 and refused)."""
    try:
        d = _sio().loadmat(str(path))
    except NotImplementedError:
        raise SpharmError(f"{path} is a MATLAB v7.3 (HDF5) file; save it from MATLAB with "
                          f"save(..., '-v7') to read it here") from None
    except Exception as e:  # scipy raises ValueError, TypeError, OSError, MatReadError...
        raise SpharmError(f"cannot read {path} as a MATLAB .mat file: {type(e).__name__}: {e}") \
            from None
    return {k: v for k, v in d.items() if not k.startswith("__")}


def _var(d, path, name, what):
    if name not in d:
        have = ", ".join(sorted(d)) or "nothing"
        raise SpharmError(f"{path} has no variable '{name}' ({what}); it holds {have}")
    return np.asarray(d[name])


def _rows3(A, path, name):
    if A.ndim != 2 or A.shape[1] != 3 or A.shape[0] == 0:
        raise SpharmError(f"{path}: '{name}' must be an (N, 3) array, got shape {A.shape}")
    if not np.issubdtype(A.dtype, np.number):
        raise SpharmError(f"{path}: '{name}' is not numeric (MATLAB class {A.dtype})")
    return A


def read_mesh(path):
    d = load(path)
    V = _rows3(_var(d, path, "vertices", "the surface's vertices"), path, "vertices")
    F = _rows3(_var(d, path, "faces", "the surface's triangles"), path, "faces")
    if np.iscomplexobj(V) or np.iscomplexobj(F):
        raise SpharmError(f"{path}: 'vertices' and 'faces' must be real")
    F = np.asarray(F, dtype=np.float64)
    if np.any(F != np.round(F)) or F.min() < 1:
        raise SpharmError(f"{path}: 'faces' must hold 1-based integer vertex indices "
                          f"(smallest is {F.min():g})")
    return V.astype(np.float64), F.astype(np.int64) - 1


def read_sphere(path):
    d = load(path)
    S = _var(d, path, "sph_verts", "the spherical map")
    if S.size == 0:
        raise SpharmError(f"{path}: 'sph_verts' is empty (this file stores no spherical map)")
    return _rows3(S, path, "sph_verts").real.astype(np.float64)


def from_spharmmat(fvec):
    """SPHARM-MAT fvec -> our C (a copy). Full spectra are the same; half spectra are
    completed (see the module docstring). Returns (C, half: bool)."""
    A = np.array(fvec, dtype=np.complex128)
    L = int(round(np.sqrt(len(A)))) - 1
    l = np.repeat(np.arange(L + 1), 2 * np.arange(L + 1) + 1)
    m = np.arange(len(A)) - l * l - l
    half = L > 0 and not A[m < 0].any() and A[m > 0].any()
    if half:
        pos = np.flatnonzero(m > 0)
        A[pos] = np.conj(A[pos]) / 2
        A[pos - 2 * m[pos]] = ((-1.0) ** m[pos])[:, None] * np.conj(A[pos])
    return A, bool(half)


def to_spharmmat(C):
    """Our C -> SPHARM-MAT fvec (the full spectrum: the same array, copied)."""
    return np.array(C, dtype=np.complex128)


def read_coefficients(path):
    d = load(path)
    fvec = _var(d, path, "fvec", "the SPHARM coefficients")
    C, half = from_spharmmat(coefficient_array(fvec, f"{path}: 'fvec'"))
    L = int(round(np.sqrt(len(C)))) - 1
    return C, {"format": "spharm-mat", "degree": L, "path": str(path), "half_spectrum": half}


def _mat_faces(F):
    return (np.asarray(F, dtype=np.float64) + 1)  # SPHARM-MAT stores faces as doubles, 1-based


def write_mesh(path, V, F):
    _sio().savemat(str(path), {"vertices": V, "faces": _mat_faces(F)}, do_compression=True)


def write_coefficients(path, C, V=None, F=None, S=None):
    out = {"fvec": to_spharmmat(C)}
    if V is not None:
        out["vertices"] = _validate.points(V, "V")
    if F is not None:
        if V is None:
            raise SpharmError("F needs V: pass the vertices the faces index")
        out["faces"] = _mat_faces(_validate.faces(F, len(out["vertices"]), "F"))
    if S is not None:
        out["sph_verts"] = _validate.unit_vectors(S, "S")
        if V is not None and len(out["sph_verts"]) != len(out["vertices"]):
            raise SpharmError(f"S has {len(out['sph_verts'])} points but V has "
                              f"{len(out['vertices'])} vertices")
    _sio().savemat(str(path), out, do_compression=True)


def _vec3(d, path, name):
    A = _var(d, path, name, "the image geometry").astype(np.float64).ravel()
    if A.shape != (3,) or not np.isfinite(A).all():
        raise SpharmError(f"{path}: '{name}' must hold 3 finite numbers, got {A.tolist()}")
    return A


def read_image(path):
    d = load(path)
    B = _var(d, path, "bim", "the binary image")
    if B.ndim != 3:
        raise SpharmError(f"{path}: 'bim' must be a 3-D image, got shape {B.shape}")
    origin = _vec3(d, path, "origin") if "origin" in d else np.zeros(3)
    vx = _vec3(d, path, "vxsize") if "vxsize" in d else np.ones(3)
    if np.any(vx <= 0):
        raise SpharmError(f"{path}: 'vxsize' must be positive, got {vx.tolist()}")
    A = np.diag(np.r_[vx, 1.0])
    A[:3, 3] = origin + vx / 2
    return B, A


def write_image(path, mask, affine):
    """Write a _bim-style file: bim (uint8 0/1), origin and vxsize from an axis-aligned affine
    with positive voxel sizes (the only kind SPHARM-MAT's images have)."""
    A = np.asarray(affine, dtype=np.float64)
    R = A[:3, :3]
    vx = np.diag(R)
    if A.shape != (4, 4) or np.any(R != np.diag(vx)) or np.any(vx <= 0):
        raise SpharmError("SPHARM-MAT images need an axis-aligned affine with positive voxel "
                          "sizes (a diagonal 3x3 part)")
    _sio().savemat(str(path), {"bim": np.asarray(mask != 0, np.uint8),
                               "origin": (A[:3, 3] - vx / 2)[None],
                               "vxsize": vx[None]}, do_compression=True)
