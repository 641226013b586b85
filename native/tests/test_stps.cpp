// Units for the STPS (paper section 4.1): kernel against its Legendre series (NOTES 6),
// exact interpolation for each scheme, rotation equivariance of the default scheme.
#include <gtest/gtest.h>

#include <cmath>

#include "spharm/stps.hpp"

namespace {
using spharm::constants::kPi;

spharm::Points random_unit(int n, unsigned seed) {
  std::srand(seed);
  spharm::Points X = spharm::Points::Random(n, 3);
  for (int i = 0; i < n; ++i) X.row(i).normalize();
  return X;
}

double max_angle(const spharm::Points& A, const spharm::Points& B) {
  double w = 0;
  for (Eigen::Index i = 0; i < A.rows(); ++i) {
    const Eigen::Vector3d a = A.row(i), b = B.row(i);
    w = std::max(w, std::atan2(a.cross(b).norm(), a.dot(b)));
  }
  return w;
}
}  // namespace

TEST(Stps, KernelMatchesSeries) {
  for (double z : {-1.0, -0.7, -0.1, 0.4, 0.9}) {
    double s = 0, p0 = 1, p1 = z;
    for (int l = 1; l < 200000; ++l) {
      s += (2 * l + 1) * p1 / ((l + 0.5) * (l + 1) * (l + 2) * (l + 3));
      const double p2 = ((2 * l + 1) * z * p1 - l * p0) / (l + 1);
      p0 = p1, p1 = p2;
    }
    EXPECT_NEAR(spharm::stps_kernel(z), s / (4 * kPi), 1e-10) << z;
  }
  EXPECT_DOUBLE_EQ(spharm::stps_q2(0), 0.5);
  EXPECT_NEAR(spharm::stps_q2(1), 4 * std::log(2.0) - 2.5, 1e-15);
}

TEST(Stps, LandmarksLandForEveryScheme) {
  const spharm::Points P = random_unit(22, 3);
  spharm::Points Q = P + 0.2 * random_unit(22, 4);
  for (int i = 0; i < 22; ++i) Q.row(i).normalize();
  for (auto s : {spharm::StpsScheme::Tangent, spharm::StpsScheme::Chord, spharm::StpsScheme::Angles}) {
    const spharm::Stps u(P, Q, s);
    EXPECT_LT(max_angle(u(P), Q), 1e-9) << spharm::to_string(s);
  }
}

TEST(Stps, TangentSchemeIsRotationEquivariant) {
  const spharm::Points P = random_unit(15, 5), X = random_unit(200, 6);
  spharm::Points Q = P + 0.15 * random_unit(15, 7);
  for (int i = 0; i < 15; ++i) Q.row(i).normalize();
  const Eigen::Matrix3d G = Eigen::AngleAxisd(1.1, Eigen::Vector3d(1, -2, 0.5).normalized()).toRotationMatrix();
  const spharm::Points a = spharm::Stps(P * G.transpose(), Q * G.transpose())(X * G.transpose());
  const spharm::Points b = spharm::Stps(P, Q)(X) * G.transpose();
  EXPECT_LT((a - b).cwiseAbs().maxCoeff(), 1e-11);
}

TEST(Stps, RefusesCoincidentLandmarks) {
  spharm::Points P = random_unit(4, 8);
  P.row(3) = P.row(1);
  EXPECT_THROW(spharm::Stps(P, P), std::invalid_argument);
}

// Registration scores every candidate rotation G with one kernel matrix of the unrotated
// points: the warp through it must be the warp itself, for every scheme.
TEST(Stps, KernelMatrixOfUnrotatedPointsGivesTheRotatedWarp) {
  const spharm::Points P = random_unit(12, 8), X = random_unit(300, 9);
  spharm::Points Q = P + 0.2 * random_unit(12, 10);
  for (int i = 0; i < 12; ++i) Q.row(i).normalize();
  const Eigen::MatrixXd K = spharm::stps_kernel_matrix(X, P);
  ASSERT_EQ(K.rows(), 300);
  ASSERT_EQ(K.cols(), 12);
  EXPECT_DOUBLE_EQ(K(7, 3), spharm::stps_kernel_w(0.25 * (X.row(7) - P.row(3)).squaredNorm()));
  const Eigen::Matrix3d G = Eigen::AngleAxisd(2.3, Eigen::Vector3d(0.3, 1, -0.4).normalized()).toRotationMatrix();
  const spharm::Points PG = P * G.transpose(), XG = X * G.transpose();
  for (auto s : {spharm::StpsScheme::Tangent, spharm::StpsScheme::Chord, spharm::StpsScheme::Angles}) {
    const spharm::Stps u(PG, Q, s);
    EXPECT_LT((u.field_from_kernel(K) - u.field(XG)).cwiseAbs().maxCoeff(), 1e-12) << spharm::to_string(s);
    EXPECT_LT(max_angle(u.apply(XG, u.field_from_kernel(K)), u(XG)), 1e-12) << spharm::to_string(s);
  }
  EXPECT_THROW(spharm::Stps(P, Q).field_from_kernel(K.leftCols(5)), std::invalid_argument);
}
