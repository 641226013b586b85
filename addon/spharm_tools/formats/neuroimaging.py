"""Neuroimaging files through nibabel: GIfTI and FreeSurfer surfaces, NIfTI and Analyze images.

GIfTI (.gii): the first NIFTI_INTENT_POINTSET array is the vertices, the first
NIFTI_INTENT_TRIANGLE array the faces (0-based). Written as float32 / int32 arrays, the types
FreeSurfer, Connectome Workbench and nilearn expect: coordinates round to float32.
FreeSurfer geometry (lh.white, rh.sphere, ...): nibabel's read_geometry / write_geometry
(big-endian float32 coordinates, 0-based faces). A ?h.sphere lists the same vertices in the
same order as the ?h.white/pial/... of its hemisphere, so load_sphere(lh.sphere, V) is the
map of those surfaces (FreeSurfer writes it with radius 100; it is normalised).
NIfTI (.nii, .nii.gz) and Analyze 7.5 (.hdr + .img): the image data as stored (no scaling is
needed for labels) and nibabel's affine (NIfTI: sform or qform, world in RAS+ millimetres;
Analyze: voxel sizes only, with nibabel's left-right flip).
"""
from pathlib import Path

import numpy as np

from ..errors import SpharmError


def _nib():
    try:
        import nibabel
    except ImportError:  # pragma: no cover - nibabel is an optional dependency
        raise SpharmError("GIfTI, FreeSurfer, NIfTI and Analyze files need nibabel: pip install "
                          "nibabel (or apt install python3-nibabel)") from None
    return nibabel


def _is_gifti(path):
    return Path(path).name.lower().endswith(".gii")


def _fail(path, what, e):
    raise SpharmError(f"cannot read {what} {path}: {type(e).__name__}: {e}") from None


def read_mesh(path):
    nib = _nib()
    if not _is_gifti(path):
        try:
            V, F = nib.freesurfer.read_geometry(str(path))
        except Exception as e:  # nibabel raises ValueError, struct.error, EOFError...
            _fail(path, "FreeSurfer surface", e)
        return V, F
    try:
        img = nib.load(str(path))
    except Exception as e:
        _fail(path, "GIfTI file", e)
    if not isinstance(img, nib.gifti.GiftiImage):
        raise SpharmError(f"{path} is not a GIfTI image ({type(img).__name__})")
    codes = nib.nifti1.intent_codes
    pts = [d for d in img.darrays if d.intent == codes["NIFTI_INTENT_POINTSET"]]
    tri = [d for d in img.darrays if d.intent == codes["NIFTI_INTENT_TRIANGLE"]]
    if not pts or not tri:
        have = ", ".join(codes.label[d.intent] for d in img.darrays) or "no arrays"
        raise SpharmError(f"{path} is not a GIfTI surface: it needs a POINTSET and a TRIANGLE "
                          f"array, it has {have}")
    return np.asarray(pts[0].data), np.asarray(tri[0].data)


def write_mesh(path, V, F):
    nib = _nib()
    if not _is_gifti(path):
        nib.freesurfer.write_geometry(str(path), V, F)
        return
    g = nib.gifti
    img = g.GiftiImage(darrays=[
        g.GiftiDataArray(V.astype(np.float32), intent="NIFTI_INTENT_POINTSET",
                         datatype="NIFTI_TYPE_FLOAT32"),
        g.GiftiDataArray(F.astype(np.int32), intent="NIFTI_INTENT_TRIANGLE",
                         datatype="NIFTI_TYPE_INT32")])
    nib.save(img, str(path))


def read_image(path):
    nib = _nib()
    try:
        img = nib.load(str(path))
        data = np.asanyarray(img.dataobj)
    except Exception as e:
        _fail(path, "image", e)
    if not hasattr(img, "affine") or img.affine is None:
        raise SpharmError(f"{path} is not a volume image ({type(img).__name__})")
    return data, img.affine


def write_image(path, mask, affine):
    """A NIfTI-1 uint8 label image (0/1) with `affine` as its sform and qform."""
    nib = _nib()
    nib.save(nib.Nifti1Image(np.asarray(mask, np.uint8), np.asarray(affine, np.float64)),
             str(path))
