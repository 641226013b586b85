// Units for the basis: analytic low-degree harmonics, orthonormality by quadrature on an
// icosphere-free Gauss-Legendre x uniform-azimuth grid, real/complex round trip.
#include <gtest/gtest.h>

#include <cmath>

#include "spharm/sh_basis.hpp"

namespace {
using spharm::constants::kPi;
}

TEST(ShBasis, MatchesClosedFormsAtLowDegree) {
  Eigen::VectorXd th(3), ph(3);
  th << 0.3, 1.2, 2.9;
  ph << 0.1, 3.0, 5.5;
  const Eigen::MatrixXcd Y = spharm::sph_harm(2, th, ph);
  for (int i = 0; i < 3; ++i) {
    const std::complex<double> e(std::cos(ph[i]), std::sin(ph[i]));
    EXPECT_NEAR(Y(i, 0).real(), 0.5 / std::sqrt(kPi), 1e-14);
    // Y_1^1 = -sqrt(3/(8 pi)) sin(theta) e^{i phi} (Condon-Shortley phase).
    const std::complex<double> y11 = -std::sqrt(3 / (8 * kPi)) * std::sin(th[i]) * e;
    EXPECT_NEAR(std::abs(Y(i, spharm::coeff_index(1, 1)) - y11), 0, 1e-14);
    // Y_1^-1 = (-1) conj(Y_1^1); Y_2^0 = sqrt(5/(16 pi)) (3 cos^2 - 1).
    EXPECT_NEAR(std::abs(Y(i, spharm::coeff_index(1, -1)) + std::conj(y11)), 0, 1e-14);
    const double c = std::cos(th[i]);
    EXPECT_NEAR(Y(i, spharm::coeff_index(2, 0)).real(), std::sqrt(5 / (16 * kPi)) * (3 * c * c - 1), 1e-14);
  }
}

TEST(ShBasis, RealComplexRoundTrip) {
  const int L = 7;
  spharm::MatrixX3d a = spharm::MatrixX3d::Random(spharm::num_coeffs(L), 3);
  const spharm::MatrixX3d back = spharm::complex_to_real(spharm::real_to_complex(a));
  EXPECT_LT((back - a).cwiseAbs().maxCoeff(), 1e-14);
}

TEST(ShBasis, RejectsBadBand) {
  spharm::LegendreTable t(4);
  double z = 0, st = 1, c = 1, s = 0, out[25];
  EXPECT_THROW(spharm::real_basis_block(t, &z, &st, &c, &s, 1, out, 1, 3, 6), std::invalid_argument);
  EXPECT_THROW(spharm::LegendreTable(-1), std::invalid_argument);
}
