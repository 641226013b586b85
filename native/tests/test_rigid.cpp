// Units for the shared Kabsch rotation (rigid.hpp): a known rotation is recovered from the
// cross-covariance of rotated points, the singular values match the eigenvalues of H^T H, and
// when the best orthogonal fit is a reflection the answer is still a proper rotation: the
// exact fit of a mirrored plane (a half-turn), and for a mirrored solid the best proper
// rotation, no worse than any of many sampled ones.
#include <gtest/gtest.h>

#include <random>

#include "spharm/rigid.hpp"
#include "spharm/types.hpp"

namespace {

Eigen::Matrix3d random_rotation(std::mt19937& g) {
  std::normal_distribution<double> n;
  return Eigen::Quaterniond(n(g), n(g), n(g), n(g)).normalized().toRotationMatrix();
}

spharm::Points random_points(int n, std::mt19937& g) {
  std::normal_distribution<double> nd;
  spharm::Points X(n, 3);
  for (int i = 0; i < n; ++i) X.row(i) << nd(g), nd(g), nd(g);
  return X.rowwise() - X.colwise().mean();
}

}  // namespace

TEST(Rigid, KabschRecoversAKnownRotation) {
  std::mt19937 g(3);
  for (int trial = 0; trial < 20; ++trial) {
    const spharm::Points A = random_points(12, g);
    const Eigen::Matrix3d R = random_rotation(g);
    const spharm::Points B = A * R.transpose();  // b_i = R a_i
    const Eigen::Matrix3d H = A.transpose() * B;
    const spharm::KabschRotation k = spharm::kabsch_rotation(H);
    EXPECT_LT((k.R - R).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_EQ(k.d, 1.0);
    // Singular values against an independent eigen-solve of H^T H, descending.
    Eigen::Vector3d ev = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(H.transpose() * H).eigenvalues();
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(k.singular_values[i], std::sqrt(ev[2 - i]), 1e-9 * ev[2]);
  }
}

TEST(Rigid, MirroredPlaneIsFitExactlyByAHalfTurn) {
  // Points in z = 0 mirrored y -> -y: as a 3D map a reflection, but the half-turn about x,
  // diag(1, -1, -1), takes the plane onto its mirror image exactly.
  std::mt19937 g(5);
  spharm::Points A = random_points(9, g);
  A.col(2).setZero();
  spharm::Points B = A;
  B.col(1) *= -1;
  const spharm::KabschRotation k = spharm::kabsch_rotation(A.transpose() * B);
  EXPECT_NEAR(k.R.determinant(), 1.0, 1e-12);
  EXPECT_LT((A * k.R.transpose() - B).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((k.R - Eigen::Vector3d(1, -1, -1).asDiagonal().toDenseMatrix()).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(Rigid, MirroredSolidGivesTheBestProperRotation) {
  std::mt19937 g(7);
  const spharm::Points A = random_points(15, g);
  const Eigen::Matrix3d M = random_rotation(g) * Eigen::Vector3d(1, 1, -1).asDiagonal();  // det -1
  const spharm::Points B = A * M.transpose();
  const Eigen::Matrix3d H = A.transpose() * B;
  const spharm::KabschRotation k = spharm::kabsch_rotation(H);
  EXPECT_EQ(k.d, -1.0);
  EXPECT_NEAR(k.R.determinant(), 1.0, 1e-12);
  EXPECT_LT((k.R.transpose() * k.R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-12);
  // tr(R H) is the fit's objective: the returned optimum s1 + s2 - s3, beaten by no sample.
  const double best = (k.R * H).trace();
  const Eigen::Vector3d s = k.singular_values;
  EXPECT_NEAR(best, s[0] + s[1] - s[2], 1e-9 * s[0]);
  for (int i = 0; i < 2000; ++i) EXPECT_LE((random_rotation(g) * H).trace(), best + 1e-9 * s[0]);
}
