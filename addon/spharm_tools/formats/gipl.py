"""GIPL (Guy's Image Processing Lab) images, read and written here: neither nibabel nor
pynrrd reads them, and SimpleITK (which does) is a large compiled dependency for a format
that is one fixed 256-byte big-endian header followed by the raw voxels.

Header (offset, type, field): 0 4 x uint16 dims (x, y, z, t); 8 uint16 image type
(7 int8, 8 uint8, 15 int16, 16 uint16, 31 uint32, 32 int32, 64 float32, 65 float64; 1, binary,
is refused); 10 4 x float32 voxel sizes; 26 80 chars description; 106 20 x float32 matrix;
186 2 flags; 188 2 x float64 min, max; 204 4 x float64 origin; 236 4 x float32 (offset,
calibration, slice gap, user); 252 uint32 magic 0xEFFFE9B0 (or 0x2AE389B8). Voxels follow,
x fastest. The affine is diag(voxel sizes) with the origin as voxel (0, 0, 0)'s centre, as
ITK reads GIPL. (SPHARM-MAT's own GIPL files put its `origin - 1` there, for its images padded
by one voxel: see docs/formats.md.)
"""
import numpy as np

from ..errors import SpharmError

MAGIC = (0xEFFFE9B0, 0x2AE389B8)
TYPES = {7: ">i1", 8: ">u1", 15: ">i2", 16: ">u2", 31: ">u4", 32: ">i4", 64: ">f4", 65: ">f8"}
HEADER = 256


def read_image(path):
    raw = path.read_bytes()
    if len(raw) < HEADER:
        raise SpharmError(f"{path} is not a GIPL image: {len(raw)} bytes, shorter than the "
                          f"{HEADER}-byte header")
    magic = int(np.frombuffer(raw, ">u4", 1, 252)[0])
    if magic not in MAGIC:
        raise SpharmError(f"{path} is not a GIPL image (magic number {magic:#x} at byte 252)")
    dims = np.frombuffer(raw, ">u2", 4, 0).astype(np.int64)
    code = int(np.frombuffer(raw, ">u2", 1, 8)[0])
    if code not in TYPES:
        raise SpharmError(f"{path}: GIPL image type {code} is not supported (supported: "
                          f"{', '.join(map(str, TYPES))})")
    dims = np.where(dims == 0, 1, dims)
    n = int(np.prod(dims))
    dt = np.dtype(TYPES[code])
    if len(raw) - HEADER != n * dt.itemsize:
        raise SpharmError(f"{path} is truncated or padded: dims {dims.tolist()} of {dt.name} need "
                          f"{n * dt.itemsize} data bytes, the file has {len(raw) - HEADER}")
    pix = np.frombuffer(raw, ">f4", 4, 10).astype(np.float64)
    origin = np.frombuffer(raw, ">f8", 4, 204)
    data = np.frombuffer(raw, dt, n, HEADER).reshape(dims[::-1]).T  # x fastest
    A = np.diag(np.r_[np.where(pix[:3] > 0, pix[:3], 1.0), 1.0])
    A[:3, 3] = origin[:3]
    return np.ascontiguousarray(data.astype(dt.newbyteorder("="))), A


def write_image(path, mask, affine):
    """A uint8 GIPL image (0/1); the affine must be axis-aligned with positive voxel sizes."""
    A = np.asarray(affine, dtype=np.float64)
    vx = np.diag(A[:3, :3])
    if np.any(A[:3, :3] != np.diag(vx)) or np.any(vx <= 0):
        raise SpharmError("GIPL stores voxel sizes and an origin only: the affine must be "
                          "axis-aligned (diagonal) with positive voxel sizes")
    M = np.asarray(mask, np.uint8)
    if M.ndim != 3 or max(M.shape) > 65535:
        raise SpharmError(f"GIPL images are 3-D with sides under 65536, got {M.shape}")
    h = bytearray(HEADER)
    h[0:8] = np.array(list(M.shape) + [1], ">u2").tobytes()
    h[8:10] = np.array([8], ">u2").tobytes()
    h[10:26] = np.r_[vx, 0].astype(">f4").tobytes()
    h[26:106] = b"spharm-tools".ljust(80)
    h[188:204] = np.array([0, 1], ">f8").tobytes()
    h[204:236] = np.r_[A[:3, 3], 0].astype(">f8").tobytes()
    h[252:256] = np.array([MAGIC[0]], ">u4").tobytes()
    path.write_bytes(bytes(h) + M.T.tobytes())
