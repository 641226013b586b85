"""The Python layer's one Kabsch solve: the proper rotation that best fits weighted point
sets (shape_model.py's Procrustes; correspondence.py's rigid fit, which adds the centroids).
The native core has its own (native/src), used by registration and SHREC."""
import numpy as np


def kabsch(Y, target, w):
    """Per set the proper rotation R (3, 3) minimising sum_r w_r |Y_r R - target_r|^2 (row
    vectors, no translation). Y (n, R, 3), target (R, 3), w (R,); returns (n, 3, 3)."""
    M = np.matmul(np.swapaxes(Y, 1, 2), w[:, None] * target)
    U, _, Vt = np.linalg.svd(M)
    d = np.sign(np.linalg.det(U @ Vt))
    d[d == 0] = 1.0
    U[:, :, 2] *= d[:, None]          # no reflections
    return U @ Vt
