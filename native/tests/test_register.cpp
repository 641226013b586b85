// Units for registration (paper section 4): the R-rotation objective against brute force,
// the selection rule, the object-space fit, and a fold-free R-HSTPS on a generated case.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "spharm/register.hpp"

namespace {
spharm::Points random_unit(int n, unsigned seed) {
  std::srand(seed);
  spharm::Points X = spharm::Points::Random(n, 3);
  for (int i = 0; i < n; ++i) X.row(i).normalize();
  return X;
}
}  // namespace

TEST(Register, PolePointBeatsDenseSampling) {
  const spharm::Points L = random_unit(12, 11);
  const double f = spharm::pole_objective(spharm::pole_point(L), L);
  const spharm::SphereMesh grid = spharm::icosphere(6);
  double brute = 1;
  for (Eigen::Index i = 0; i < grid.V.rows(); ++i)
    brute = std::min(brute, spharm::pole_objective(grid.V.row(i).transpose(), L));
  EXPECT_LE(f, brute + 1e-12);
}

TEST(Register, SelectionRuleIsLexicographic) {
  spharm::DistortionCosts a, b;
  a.adc_worst = 2, a.adc_avg = 1.0, b.adc_worst = 2, b.adc_avg = 1.2;
  EXPECT_TRUE(spharm::selection_better(a, b));
  b.adc_worst = 1.9;
  EXPECT_TRUE(spharm::selection_better(b, a));
  b.flipped = 1;
  EXPECT_TRUE(spharm::selection_better(a, b));
}

TEST(Register, AlignLandmarksRecoversSimilarity) {
  const spharm::Points A = spharm::Points::Random(10, 3);
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 1, 0).normalized()).toRotationMatrix();
  const spharm::Points B = ((A * R.transpose()) * 1.7).rowwise() + Eigen::RowVector3d(1, 2, 3);
  const auto fit = spharm::align_landmarks(A, B);
  EXPECT_NEAR(fit.scale, 1.7, 1e-12);
  EXPECT_LT((fit.R - R).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT(fit.rms, 1e-12);
}

TEST(Register, RHstpsIsFoldFreeAndExact) {
  const spharm::SphereMesh m = spharm::icosphere(3);
  const spharm::Points P = random_unit(10, 21);
  const Eigen::Matrix3d G = Eigen::AngleAxisd(2.0, Eigen::Vector3d(0.3, 1, -0.2).normalized()).toRotationMatrix();
  spharm::Points Q = P * G.transpose() + 0.05 * random_unit(10, 22);
  for (int i = 0; i < 10; ++i) Q.row(i).normalize();
  const auto r = spharm::register_landmarks(m.V, m.F, P, Q);
  EXPECT_EQ(r.costs.flipped, 0);
  EXPECT_TRUE(r.certified);
  EXPECT_NEAR(r.area_sum, 4 * spharm::constants::kPi, 1e-9);
  EXPECT_LT(r.landmark_error, 1e-9);
  EXPECT_GT(r.candidates, 42);
}
