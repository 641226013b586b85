// Spherical thin-plate pseudo-spline (Wahba 1981, m = 2; paper section 4.1, eqs. 4-6) and the
// displacement schemes that turn it into a warp of the sphere taking landmarks P_i to Q_i.
//
// Kernel (eq. 4 with its factorials restored, NOTES 6):
//   R(z) = (1/2pi) [q2(z)/2! - 1/3!] = (q2(z) - 1/3) / (4 pi),
//   q2 = (1/2) [A (12 W^2 - 4 W) - 12 W^(3/2) + 6 W + 1],  W = (1 - z)/2,  A = ln(1 + 1/sqrt(W)).
// Interpolant u(X) = sum_i c_i R(X . P_i) + d with [R_n 1; 1^T 0][c; d] = [z; 0]; the side
// condition sum(c) = 0 makes any constant added to R irrelevant.
//
// Schemes (each moves every P_i exactly onto Q_i):
//   Tangent (default) the geodesic displacement log_P(Q) (a 3D tangent vector at P) is splined
//                     as a 3D field, projected on the tangent plane at X and applied with the
//                     exponential map: no pole or date-line singularity, rotation-equivariant.
//   Chord             the chord Q - P is splined in 3D; X + u(X) is put back on the sphere.
//   Angles            the paper's scheme: (delta theta, delta phi) splined separately,
//                     X moves to p(theta + dtheta, phi + dphi); singular at the poles.
#pragma once
#include <Eigen/Dense>
#include <string>

#include <array>

#include "spharm/sampling.hpp"

namespace spharm {

enum class StpsScheme { Tangent, Chord, Angles };
inline constexpr std::array<StpsScheme, 3> kStpsSchemes{StpsScheme::Tangent, StpsScheme::Chord,
                                                        StpsScheme::Angles};
StpsScheme parse_stps_scheme(const std::string& name);
std::string to_string(StpsScheme s);

// q2 of eq. 5 as a function of W = (1 - z)/2 = ||X - Y||^2 / 4 (W in [0, 1]).
double stps_q2(double W);
// Wahba's pseudo-spline kernel R as a function of W, and of z = X . Y.
double stps_kernel_w(double W);
double stps_kernel(double z);

// Kernel values R(||X_r - P_i||^2 / 4) between points X (m, 3) and sources P (n, 3): (m, n).
// R depends only on distances, so rotating X and P together leaves the matrix unchanged: warps
// that differ by a rotation of both (registration's candidates) share it.
Eigen::MatrixXd stps_kernel_matrix(const Eigen::Ref<const Points>& X, const Eigen::Ref<const Points>& P);

// The fitted warp. Throws std::invalid_argument for coincident landmarks, antipodal pairs
// (Tangent: the geodesic is undefined) or mismatched shapes.
class Stps {
 public:
  Stps(const Eigen::Ref<const Points>& P, const Eigen::Ref<const Points>& Q,
       StpsScheme scheme = StpsScheme::Tangent);
  // New positions (unit vectors) of sphere points X (k, 3).
  Points operator()(const Eigen::Ref<const Points>& X) const;
  // The splined displacement field itself, u(X): (k, 3) for Tangent/Chord, (k, 2) for Angles.
  Eigen::MatrixXd field(const Eigen::Ref<const Points>& X) const;
  // The same field from the kernel matrix of X against sources() (stps_kernel_matrix).
  Eigen::MatrixXd field_from_kernel(const Eigen::MatrixXd& kernel) const;
  // New positions of X given its field U: operator()(X) is apply(X, field(X)).
  Points apply(const Eigen::Ref<const Points>& X, const Eigen::MatrixXd& U) const;
  const Points& sources() const { return P_; }
  StpsScheme scheme() const { return scheme_; }

 private:
  Points P_;
  Eigen::MatrixXd coef_;  // (n + 1, k): c stacked over d
  StpsScheme scheme_;
};

// Smallest rotation taking unit vector a onto unit vector b (a half-turn about an axis
// orthogonal to a when a = -b).
Eigen::Matrix3d rotation_between(const Eigen::Vector3d& a, const Eigen::Vector3d& b);

}  // namespace spharm
