"""NRRD label images (.nrrd, or .nhdr with its detached data) through pynrrd.

pynrrd (pure Python, numpy only) is the NRRD reader of the Python side of 3D Slicer's
community, whose SlicerSALT writes SPHARM-PDM's segmentations as NRRD; SimpleITK reads NRRD too
but is a large compiled dependency for one header format. Data are read in NRRD's own axis
order (fastest axis first), so index [i, j, k] is voxel (i, j, k) of the header.
The affine comes from `space directions` and `space origin` (voxel centres); a
`left-posterior-superior` space (ITK's and Slicer's files) is turned to RAS+ like NIfTI's,
other spaces are kept as the file states them; without a space, `spacings` give a diagonal.
"""
import numpy as np

from ..errors import SpharmError


def _nrrd():
    try:
        import nrrd
    except ImportError:  # pragma: no cover - pynrrd is an optional dependency
        raise SpharmError("NRRD files need pynrrd: pip install pynrrd") from None
    return nrrd


_TO_RAS = {"left-posterior-superior": np.diag([-1.0, -1.0, 1.0]),
           "LPS": np.diag([-1.0, -1.0, 1.0])}


def affine_of(header, path):
    """4x4 voxel-to-world matrix of a pynrrd header (see the module docstring)."""
    A = np.eye(4)
    dirs = header.get("space directions")
    if dirs is not None:
        D = np.array([d for d in np.asarray(dirs, dtype=object) if d is not None
                      and not (isinstance(d, float) and np.isnan(d))], dtype=np.float64)
        D = D[~np.isnan(D).any(axis=1)] if D.ndim == 2 else D
        if D.shape != (3, 3):
            raise SpharmError(f"{path}: 'space directions' must give 3 spatial axes of 3 "
                              f"components, got {D.shape}")
        A[:3, :3] = D.T
        A[:3, 3] = np.asarray(header.get("space origin", np.zeros(3)), dtype=np.float64)
        flip = _TO_RAS.get(header.get("space"))
        if flip is not None:
            A[:3] = flip @ A[:3]
    elif "spacings" in header:
        sp = np.asarray(header["spacings"], dtype=np.float64)[:3]
        A[:3, :3] = np.diag(np.where(np.isfinite(sp), sp, 1.0))
    return A


def read_image(path):
    nrrd = _nrrd()
    try:
        data, header = nrrd.read(str(path))
    except Exception as e:  # pynrrd raises NRRDError, ValueError, OSError...
        raise SpharmError(f"cannot read NRRD file {path}: {type(e).__name__}: {e}") from None
    return data, affine_of(header, path)


def write_image(path, mask, affine):
    """A gzip NRRD uint8 label image in RAS space with `affine`'s directions and origin."""
    A = np.asarray(affine, dtype=np.float64)
    _nrrd().write(str(path), np.asarray(mask, np.uint8), {
        "space": "right-anterior-superior", "space directions": A[:3, :3].T,
        "space origin": A[:3, 3], "encoding": "gzip"})
