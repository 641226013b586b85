"""The Python layer's one Kabsch solve: the proper rotation that best fits weighted point
sets (shape_model.py's Procrustes; correspondence.py's rigid fit, which adds the centroids),
and the proper rotation nearest to a matrix it rests on (also sh_rotation's projection of a
near-rotation and shrec's refined rotation). The native core has its own, once
(native/include/spharm/rigid.hpp), used by registration and SHREC's scoring."""
import numpy as np


def nearest_rotation(M):
    """The proper rotation R nearest to M in the Frobenius norm (maximising tr(R^T M)), for M
    (3, 3) or a stack (n, 3, 3): U diag(1, 1, d) V^T for M = U diag(s) V^T, d = sign det(U V^T)
    (1 when that is 0), so never a reflection."""
    U, _, Vt = np.linalg.svd(M)
    d = np.sign(np.linalg.det(U @ Vt))
    d = np.where(d == 0, 1.0, d)
    U[..., 2] *= d[..., None]          # no reflections
    return U @ Vt


def kabsch(Y, target, w):
    """Per set the proper rotation R (3, 3) minimising sum_r w_r |Y_r R - target_r|^2 (row
    vectors, no translation). Y (n, R, 3), target (R, 3), w (R,); returns (n, 3, 3)."""
    return nearest_rotation(np.matmul(np.swapaxes(Y, 1, 2), w[:, None] * target))
