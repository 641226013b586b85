// Units for the spherical parameterization: certified maps of generated closed meshes,
// the certificate itself, refusal of unusable meshes, cancellation, determinism, and the
// per-face energy's gradients against finite differences.
#include <gtest/gtest.h>

#include <omp.h>

#include <cmath>
#include <stdexcept>
#include <string>

#include "spharm/distortion.hpp"
#include "spharm/mesh_check.hpp"
#include "spharm/parameterize.hpp"
#include "spharm/sampling.hpp"
#include "../src/parameterize_energy.hpp"

namespace {

using spharm::constants::kPi;

spharm::SphereMesh ellipsoid(int level, double a, double b, double c) {
  spharm::SphereMesh m = spharm::icosphere(level);
  m.V.col(0) *= a;
  m.V.col(1) *= b;
  m.V.col(2) *= c;
  return m;
}

}  // namespace

TEST(Parameterize, EllipsoidIsCertifiedAndNearEqualArea) {
  const auto m = ellipsoid(3, 1, 2, 4);
  const spharm::Points S = spharm::parameterize(m.V, m.F);
  const auto c = spharm::certify_sphere_map(m.V, m.F, S);
  EXPECT_TRUE(c.bijective);
  EXPECT_EQ(c.flipped, 0);
  EXPECT_NEAR(c.area_sum, 4 * kPi, 1e-9);
  const auto q = spharm::distortion_costs(m.V, S, m.F, true);
  EXPECT_LT(q.adc_avg, 1.1);
  EXPECT_LT(q.adc_worst, 2.5);
}

TEST(Parameterize, InwardFacesGiveAnInwardMap) {
  auto m = ellipsoid(2, 1, 1, 3);
  m.F.col(1).swap(m.F.col(2));
  const spharm::Points S = spharm::parameterize(m.V, m.F);
  EXPECT_TRUE(spharm::certify_sphere_map(m.V, m.F, S).bijective);
  for (Eigen::Index f = 0; f < m.F.rows(); ++f) {
    const Eigen::Vector3d a = S.row(m.F(f, 0)), b = S.row(m.F(f, 1)), c = S.row(m.F(f, 2));
    EXPECT_LT(a.dot(b.cross(c)), 0);
  }
}

TEST(Parameterize, CertificateSeesFoldsAndDoubleCovers) {
  const auto m = spharm::icosphere(2);
  EXPECT_TRUE(spharm::certify_sphere_map(m.V, m.F, m.V).bijective);
  spharm::Points S = m.V;
  S.row(0).swap(S.row(1));
  const auto c = spharm::certify_sphere_map(m.V, m.F, S);
  EXPECT_FALSE(c.bijective);
  EXPECT_GT(c.flipped, 0);
  // A mirror image: every face inverted, area sum -4 pi.
  spharm::Points M = m.V;
  M.col(0) *= -1;
  const auto cm = spharm::certify_sphere_map(m.V, m.F, M);
  EXPECT_EQ(cm.flipped, m.F.rows());
  EXPECT_NEAR(cm.area_sum, -4 * kPi, 1e-9);
}

TEST(Parameterize, InitialMapIsOnlyImproved) {
  const auto m = ellipsoid(3, 1, 1, 2);
  // The radial projection of the ellipsoid is bijective but not equal-area.
  const spharm::Points S0 = m.V.rowwise().normalized();
  const auto q0 = spharm::distortion_costs(m.V, S0, m.F, true);
  const spharm::Points S = spharm::parameterize(m.V, m.F, {}, {}, S0);
  EXPECT_TRUE(spharm::certify_sphere_map(m.V, m.F, S).bijective);
  const auto q = spharm::distortion_costs(m.V, S, m.F, true);
  EXPECT_LT(q.adc_avg, q0.adc_avg);
  EXPECT_LT(q.adc_worst, q0.adc_worst);
  spharm::Points bad = S0;
  bad.row(0).swap(bad.row(5));
  EXPECT_THROW(spharm::parameterize(m.V, m.F, {}, {}, bad), std::invalid_argument);
}

TEST(Parameterize, RefusesUnusableMeshes) {
  const auto m = spharm::icosphere(1);
  spharm::Faces open = m.F.topRows(m.F.rows() - 1);
  EXPECT_THROW(spharm::parameterize(m.V, open), std::invalid_argument);
  spharm::Faces flipped = m.F;
  flipped.row(0) = flipped.row(0).reverse().eval();
  EXPECT_THROW(spharm::parameterize(m.V, flipped), std::invalid_argument);
  spharm::Faces out = m.F;
  out(3, 1) = int(m.V.rows());
  EXPECT_THROW(spharm::parameterize(m.V, out), std::invalid_argument);
  spharm::Points nan = m.V;
  nan(2, 2) = std::nan("");
  EXPECT_THROW(spharm::parameterize(nan, m.F), std::invalid_argument);
  // Two copies: two components (Euler characteristic 4).
  spharm::Points V2(2 * m.V.rows(), 3);
  V2 << m.V, m.V.array() + 3.0;
  spharm::Faces F2(2 * m.F.rows(), 3);
  F2 << m.F, m.F.array() + int(m.V.rows());
  EXPECT_THROW(spharm::parameterize(V2, F2), std::invalid_argument);
  // A face of zero area (a corner moved to the midpoint of the opposite edge): refused with
  // check_mesh's message, the one validity rule of both the C++ and the Python API.
  spharm::Points flat = m.V;
  flat.row(m.F(0, 2)) = 0.5 * (m.V.row(m.F(0, 0)) + m.V.row(m.F(0, 1)));
  const auto check = spharm::check_mesh(flat, m.F);
  ASSERT_EQ(check.defect, spharm::MeshDefect::degenerate_faces);
  try {
    spharm::parameterize(flat, m.F);
    ADD_FAILURE() << "a zero-area face was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()), check.message);
  }
  spharm::ParameterizeOptions o;
  o.level_growth = 1;
  EXPECT_THROW(spharm::parameterize(m.V, m.F, o), std::invalid_argument);
  EXPECT_THROW(spharm::parse_parameterize_method("conformal"), std::invalid_argument);
}

TEST(Parameterize, CancelsAndIsDeterministic) {
  const auto m = ellipsoid(3, 1, 1.5, 3);
  int calls = 0;
  EXPECT_THROW(spharm::parameterize(m.V, m.F, {}, [&](double) { return ++calls < 2; }), spharm::Cancelled);
  const spharm::Points a = spharm::parameterize(m.V, m.F), b = spharm::parameterize(m.V, m.F);
  EXPECT_EQ((a - b).cwiseAbs().maxCoeff(), 0.0);
}

TEST(Parameterize, ParallelPathsAreDeterministicAndCertified) {
  // 20480 faces: above the threshold of the parallel face loops, so energy, gradient and
  // the colour-class sweeps run on two threads; two runs must agree bit for bit.
  const auto m = ellipsoid(5, 1, 2, 3);
  ASSERT_GT(m.F.rows(), 16000);
  const int saved = omp_get_max_threads();
  omp_set_num_threads(2);
  const spharm::Points a = spharm::parameterize(m.V, m.F), b = spharm::parameterize(m.V, m.F);
  omp_set_num_threads(saved);
  EXPECT_EQ((a - b).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_TRUE(spharm::certify_sphere_map(m.V, m.F, a).bijective);
  const auto q = spharm::distortion_costs(m.V, a, m.F, true);
  EXPECT_LT(q.adc_avg, 1.1);
}

TEST(Parameterize, OptionsOutOfRangeAreRefusedByName) {
  const auto m = spharm::icosphere(1);
  const double nan = std::nan(""), inf = INFINITY;
  struct Bad {
    const char* name;
    void (*set)(spharm::ParameterizeOptions&, double);
    double value;
  };
  const Bad bad[] = {
      {"length_weight", [](auto& o, double v) { o.length_weight = v; }, nan},
      {"length_weight", [](auto& o, double v) { o.length_weight = v; }, inf},
      {"area_power", [](auto& o, double v) { o.area_power = v; }, inf},
      {"area_power", [](auto& o, double v) { o.area_power = v; }, 0},
      {"level_growth", [](auto& o, double v) { o.level_growth = v; }, nan},
      {"level_sweeps", [](auto& o, double v) { o.level_sweeps = int(v); }, -1},
      {"level_global_steps", [](auto& o, double v) { o.level_global_steps = int(v); }, -1},
      {"final_sweeps", [](auto& o, double v) { o.final_sweeps = int(v); }, -1},
      {"global_steps", [](auto& o, double v) { o.global_steps = int(v); }, -1},
      {"vertex_iterations", [](auto& o, double v) { o.vertex_iterations = int(v); }, 0},
      {"tolerance", [](auto& o, double v) { o.tolerance = v; }, nan},
  };
  for (const Bad& b : bad) {
    spharm::ParameterizeOptions o;
    b.set(o, b.value);
    try {
      spharm::parameterize(m.V, m.F, o);
      ADD_FAILURE() << b.name << " = " << b.value << " accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(b.name), std::string::npos) << e.what();
    }
  }
}

// The analytic gradients of every vertex against central differences of the energy, for
// both length terms and both area exponents, on a face of a fine sphere map of a sheared
// surface triangle; and the forward half of the length term alone is lambda a |J|^2 / 2 > 0.
TEST(ParameterizeEnergy, GradientsMatchFiniteDifferences) {
  using spharm::param::Vec3;
  const Vec3 X0(0, 0, 0), X1(1.0, 0.1, 0), X2(0.3, 0.7, 0.2);
  const spharm::param::Rest rest = spharm::param::rest_of(X0, X1, X2);
  const Vec3 P[3] = {Vec3(0.02, 0.01, 1).normalized(), Vec3(0.12, 0.03, 1).normalized(),
                     Vec3(0.05, 0.09, 1).normalized()};
  for (double forward : {1.0, 0.0})
    for (double power : {1.0, 2.0}) {
      spharm::param::EnergyParams ep;
      ep.inv_a = 1 / (0.5 * rest.area2);
      ep.inv_b = 200;
      ep.lambda = 0.7;
      ep.power = power;
      ep.forward = forward;
      Vec3 g[3];
      const double e = spharm::param::face_energy<3>(P[0], P[1], P[2], rest, ep, g);
      ASSERT_TRUE(std::isfinite(e));
      EXPECT_EQ(e, (spharm::param::face_energy<0>(P[0], P[1], P[2], rest, ep, nullptr)));
      for (int k = 0; k < 3; ++k)
        for (int d = 0; d < 3; ++d) {
          const double h = 1e-7;
          Vec3 Q[3] = {P[0], P[1], P[2]};
          Q[k][d] += h;
          const double ep1 = spharm::param::face_energy<0>(Q[0], Q[1], Q[2], rest, ep, nullptr);
          Q[k][d] -= 2 * h;
          const double em1 = spharm::param::face_energy<0>(Q[0], Q[1], Q[2], rest, ep, nullptr);
          EXPECT_NEAR(g[k][d], (ep1 - em1) / (2 * h), 1e-6 * (1 + std::abs(g[k][d])))
              << "forward " << forward << " power " << power << " vertex " << k << " axis " << d;
        }
    }
  spharm::param::EnergyParams ep;
  ep.inv_a = 1 / (0.5 * rest.area2);
  ep.inv_b = 200;
  ep.lambda = 0.7;
  const double e1 = spharm::param::face_energy<0>(P[0], P[1], P[2], rest, ep, nullptr);
  ep.forward = 0;
  const double e0 = spharm::param::face_energy<0>(P[0], P[1], P[2], rest, ep, nullptr);
  // |J|^2 of the linear map X_k -> P_k, from its matrix, with surface lengths scaled by
  // sqrt(inv_a) and sphere lengths by sqrt(inv_b) (both areas as fractions of the total).
  Eigen::Matrix<double, 3, 2> A, B;
  A << (X1 - X0), (X2 - X0);
  B << (P[1] - P[0]), (P[2] - P[0]);
  const Eigen::Matrix2d G = ep.inv_a * A.transpose() * A;  // surface metric
  const Eigen::Matrix2d H = ep.inv_b * B.transpose() * B;  // sphere metric
  const double a = 0.5 * rest.area2 * ep.inv_a;
  EXPECT_NEAR(e1 - e0, 0.5 * ep.lambda * a * (G.inverse() * H).trace(), 1e-9 * e1);
}
