// Units for registration (paper section 4): the R-rotation objective against brute force,
// the selection rule, the object-space fit, a fold-free R-HSTPS on a generated case, and the
// one check of the options (each bad field refused with its message, the bounds accepted).
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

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

namespace {
// The message of o.validate(), or "" when it passes.
std::string refusal(const spharm::RegisterOptions& o) {
  try {
    o.validate();
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}
}  // namespace

TEST(Register, OptionsValidateRefusesEachBadField) {
  using O = spharm::RegisterOptions;
  EXPECT_EQ(refusal(O{}), "");
  // Each bad field, alone, with the start of its message; the accepted bounds next to it.
  const std::vector<std::pair<void (*)(O&), std::string>> bad = {
      {[](O& o) { o.method = static_cast<spharm::RegisterMethod>(9); },
       "register_landmarks: method must be one of bstps, hstps, r-bstps or r-hstps, got 9"},
      {[](O& o) { o.scheme = static_cast<spharm::StpsScheme>(5); },
       "register_landmarks: scheme must be tangent, chord or angles, got 5"},
      {[](O& o) { o.top_k = 0; }, "register_landmarks: top_k"},
      {[](O& o) { o.max_level = 0; }, "register_landmarks: max_level"},
      {[](O& o) { o.max_level = 8; }, "register_landmarks: max_level"},
      {[](O& o) { o.max_steps = 0; }, "register_landmarks: max_steps"},
      {[](O& o) { o.search_faces = 19; }, "register_landmarks: search_faces"},
      {[](O& o) { o.repair_faces = -2; }, "register_landmarks: repair_faces"},
  };
  for (const auto& [set, start] : bad) {
    O o;
    set(o);
    const std::string m = refusal(o);
    EXPECT_EQ(m.rfind(start, 0), 0u) << m;
  }
  EXPECT_EQ(refusal([] { O o; o.top_k = 0; return o; }()),
            "register_landmarks: top_k (candidates kept per HSTPS level) must be >= 1, got 0");
  EXPECT_EQ(refusal([] { O o; o.max_level = 8; return o; }()),
            "register_landmarks: max_level (finest icosphere level of rotation axes) must be in 1..7, got 8");
  const std::vector<void (*)(O&)> good = {
      [](O& o) { o.top_k = 1; },        [](O& o) { o.max_level = 1; },     [](O& o) { o.max_level = 7; },
      [](O& o) { o.max_steps = 1; },    [](O& o) { o.search_faces = 20; }, [](O& o) { o.repair_faces = -1; },
      [](O& o) { o.repair_faces = 0; }, [](O& o) { o.method = spharm::RegisterMethod::Bstps; },
  };
  for (const auto& set : good) {
    O o;
    set(o);
    EXPECT_EQ(refusal(o), "");
  }
  EXPECT_TRUE(spharm::parse_spin("fit"));
  EXPECT_FALSE(spharm::parse_spin("zero"));
  EXPECT_THROW(spharm::parse_spin("none"), std::invalid_argument);
  EXPECT_EQ(spharm::parse_register_method(spharm::to_string(spharm::RegisterMethod::RBstps)),
            spharm::RegisterMethod::RBstps);
}

TEST(Register, RegisterLandmarksRunsTheOptionsCheck) {
  const spharm::SphereMesh m = spharm::icosphere(1);
  const spharm::Points P = random_unit(4, 31);
  spharm::RegisterOptions o;
  o.max_steps = 0;
  try {
    spharm::register_landmarks(m.V, m.F, P, P, o);
    FAIL() << "max_steps = 0 accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()), refusal(o));
  }
}
