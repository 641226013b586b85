// The proper rotation of a rigid fit (Kabsch), shared by the landmark fit of registration
// (register.hpp, paper section 4's object space) and SHREC's object rotation (sh_rotation.hpp).
#pragma once
#include <Eigen/Dense>

namespace spharm {

struct KabschRotation {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();  // the proper rotation (det +1)
  Eigen::Vector3d singular_values = Eigen::Vector3d::Zero();  // of H, descending, >= 0
  double d = 1;  // -1 when the best orthogonal matrix V U^T is a reflection, else +1
};

// Input: H (3x3), the cross-covariance sum_i a_i b_i^T of paired, centred points (A^T B for
// the rows of A and B).
// Output: with H = U diag(s) V^T (SVD), R = V diag(1, 1, d) U^T: the rotation maximising
// tr(R H) = s1 + s2 + d s3, i.e. minimising sum_i |R a_i - b_i|^2, with no reflection; and
// the singular values s and the sign d (so callers read the optimum and rank without a second
// SVD). When H has rank < 2 the rotation is not unique; the singular values tell.
// Defined here so that each caller compiles it in place, as the code it replaced was: under
// FMA contraction the rounding of V D U^T depends on that (SHREC's scores stay bit-identical).
inline KabschRotation kabsch_rotation(const Eigen::Matrix3d& H) {
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  KabschRotation out;
  out.d = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1.0 : 1.0;  // no reflection
  const Eigen::Vector3d D(1, 1, out.d);
  out.R = svd.matrixV() * D.asDiagonal() * svd.matrixU().transpose();
  out.singular_values = svd.singularValues();
  return out;
}

}  // namespace spharm
