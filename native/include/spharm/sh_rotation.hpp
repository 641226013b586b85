// Rotation of SPHARM coefficients (Wigner-D matrices) and the scoring loop of SHREC's
// landmark-free rotation search (Shen et al. 2007, the paper's ref. [21]).
//
// Convention. For a 3x3 rotation R, the real-basis Wigner matrix G^l(R) ((2l+1)^2, rows and
// columns m = -l..l at position l + m, in the real orthonormal basis u_lm of sh_basis.hpp,
// Condon-Shortley phase included) is defined by
//     u_l(R s) = G^l(R) u_l(s)       for every unit vector s,
// so G^l(R1 R2) = G^l(R1) G^l(R2) and G^l(R^T) = G^l(R)^T (orthogonal).
// Rotating a surface's parameterization, X'(s) = X(R^T s) (the point that sat at s now sits
// at R s, as re-expanding on the map S R^T gives), takes the real coefficients of each
// degree to a'_l = G^l(R) a_l. The complex coefficients follow through real_to_complex (the
// real/complex change of basis is unitary per degree, so distances are the same in both).
//
// G^l is built as G(Rz(alpha)) G(K)^T G(Rz(beta)) G(K) G(Rz(gamma)) for the ZYZ Euler angles
// of R, K = Rx(pi/2) (so that K^T Rz(beta) K = Ry(beta)). Rotations about z are exact 2x2
// blocks (cos m a, sin m a); the fixed G(K) comes from Wigner's d^l(pi/2), computed once per
// degree by the three-term recurrence in l at fixed (m', m) (Jacobi polynomials: stable,
// like the Legendre recurrence; starting values sqrt(binomial(2j, j+m)) 2^-j as running
// products, no factorials) and cached. Euler angles are taken so that R is reproduced to
// rounding even at beta = 0 or pi (gamma from the residual Ry(-beta) Rz(-alpha) R).
#pragma once
#include <Eigen/Dense>
#include <vector>

#include "spharm/sh_basis.hpp"

namespace spharm {

// Every block G^0..G^L of R, packed: block l starts at wigner_offset(l), column-major
// (2l+1) x (2l+1). Throws std::invalid_argument for L < 0.
std::vector<double> wigner_real(const Eigen::Matrix3d& R, int L);
inline Eigen::Index wigner_offset(int l) { return Eigen::Index(l) * (2 * l - 1) * (2 * l + 1) / 3; }

// a' with a'_l = G^l(R) a_l for real coefficients a ((L+1)^2, 3): the parameterization
// rotated, X'(s) = X(R^T s). Throws std::invalid_argument when a has no (L+1)^2 rows.
MatrixX3d rotate_real(const Eigen::Ref<const MatrixX3d>& a, const Eigen::Matrix3d& R);

// One candidate of the rotation search: the surface a, its parameterization rotated by
// Rp, then rotated in object space by the best Ro (Kabsch, no reflection) onto b over the
// degrees 1..degree (degree 0, the centroid, is left to the translation):
//     d2 = min_Ro sum_{1 <= l <= degree} || G^l(Rp) a_l Ro^T - b_l ||_F^2,
// which by Parseval is the squared L2 distance over the sphere of the two centred surfaces
// truncated at `degree`. With scale, the subject is also scaled by the best s > 0 and
// d2 is the distance after scaling.
struct RotationScore {
  double d2 = 0;
  Eigen::Matrix3d object_rotation = Eigen::Matrix3d::Identity();
  double scale = 1;
};

// Scores of many parameter rotations (rows of Rs: 9 numbers, row-major 3x3), in parallel.
// a, b: real coefficients with at least (degree+1)^2 rows. Throws std::invalid_argument on
// shapes or degree < 1.
std::vector<RotationScore> score_rotations(const Eigen::Ref<const MatrixX3d>& a,
                                           const Eigen::Ref<const MatrixX3d>& b,
                                           const Eigen::Ref<const Eigen::Matrix<double, Eigen::Dynamic, 9, Eigen::RowMajor>>& Rs,
                                           int degree, bool scale);

}  // namespace spharm
