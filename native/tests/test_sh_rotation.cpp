// Units for the Wigner rotation of the real basis: the defining identity u_l(R s) =
// G^l(R) u_l(s) checked against the basis evaluated at rotated points, orthogonality at
// high degree, composition, identity, and the SHREC score against a direct computation.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "spharm/sh_rotation.hpp"

namespace {

Eigen::Matrix3d random_rotation(std::mt19937& g) {
  std::normal_distribution<double> n;
  Eigen::Quaterniond q(n(g), n(g), n(g), n(g));
  return q.normalized().toRotationMatrix();
}

// Real basis values at unit vectors S: (N, (L+1)^2).
Eigen::MatrixXd basis_at(const Eigen::MatrixXd& S, int L) {
  const Eigen::Index n = S.rows();
  Eigen::VectorXd z(n), st(n), c(n), s(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double rho = std::hypot(S(i, 0), S(i, 1));
    z[i] = S(i, 2);
    st[i] = rho;
    c[i] = rho > 0 ? S(i, 0) / rho : 1;
    s[i] = rho > 0 ? S(i, 1) / rho : 0;
  }
  spharm::LegendreTable t(L);
  Eigen::MatrixXd out(n, spharm::num_coeffs(L));
  spharm::real_basis_block(t, z.data(), st.data(), c.data(), s.data(), n, out.data(), n);
  return out;
}

Eigen::MatrixXd block(const std::vector<double>& t, int l) {
  return Eigen::Map<const Eigen::MatrixXd>(t.data() + spharm::wigner_offset(l), 2 * l + 1, 2 * l + 1);
}

}  // namespace

TEST(ShRotation, MatchesBasisAtRotatedPoints) {
  std::mt19937 g(3);
  const int L = 12;
  const Eigen::Matrix3d R = random_rotation(g);
  Eigen::MatrixXd S = Eigen::MatrixXd::Random(40, 3);
  S.rowwise().normalize();
  const Eigen::MatrixXd RS = S * R.transpose();
  const Eigen::MatrixXd U = basis_at(S, L), UR = basis_at(RS, L);
  const std::vector<double> t = spharm::wigner_real(R, L);
  for (int l = 0; l <= L; ++l) {
    const Eigen::Index k = spharm::coeff_index(l, -l);
    const Eigen::MatrixXd pred = U.middleCols(k, 2 * l + 1) * block(t, l).transpose();
    EXPECT_LT((pred - UR.middleCols(k, 2 * l + 1)).cwiseAbs().maxCoeff(), 1e-12) << "degree " << l;
  }
}

TEST(ShRotation, OrthogonalAndComposesAtHighDegree) {
  std::mt19937 g(5);
  const int L = 100;
  const Eigen::Matrix3d R1 = random_rotation(g), R2 = random_rotation(g);
  const auto t1 = spharm::wigner_real(R1, L), t2 = spharm::wigner_real(R2, L);
  const auto t12 = spharm::wigner_real(R1 * R2, L);
  const auto tid = spharm::wigner_real(Eigen::Matrix3d::Identity(), L);
  const auto tinv = spharm::wigner_real(R1.transpose(), L);
  for (int l : {1, 2, 15, 40, 85, 100}) {
    const Eigen::MatrixXd G = block(t1, l);
    const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(2 * l + 1, 2 * l + 1);
    EXPECT_LT((G.transpose() * G - I).cwiseAbs().maxCoeff(), 1e-11) << "degree " << l;
    EXPECT_LT((block(t12, l) - G * block(t2, l)).cwiseAbs().maxCoeff(), 1e-11) << "degree " << l;
    EXPECT_LT((block(tid, l) - I).cwiseAbs().maxCoeff(), 1e-14) << "degree " << l;
    EXPECT_LT((block(tinv, l) - G.transpose()).cwiseAbs().maxCoeff(), 1e-11) << "degree " << l;
  }
}

TEST(ShRotation, ScoreIsTheKabschDistance) {
  std::mt19937 g(7);
  const int L = 6;
  const spharm::MatrixX3d b = spharm::MatrixX3d::Random(spharm::num_coeffs(L), 3);
  const Eigen::Matrix3d Rp = random_rotation(g), Ro = random_rotation(g);
  // a: b with its parameterization rotated by Rp^T and its object rotated by Ro^T, so the
  // parameter rotation Rp and the object rotation Ro bring it back exactly.
  const spharm::MatrixX3d a = spharm::rotate_real(b, Rp.transpose()) * Ro;
  Eigen::Matrix<double, 2, 9, Eigen::RowMajor> Rs;
  const Eigen::Matrix3d other = random_rotation(g);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) {
      Rs(0, 3 * r + c) = Rp(r, c);
      Rs(1, 3 * r + c) = other(r, c);
    }
  const auto s = spharm::score_rotations(a, b, Rs, L, false);
  EXPECT_LT(s[0].d2, 1e-20 + 1e-12 * b.squaredNorm());
  EXPECT_LT((s[0].object_rotation - Ro).cwiseAbs().maxCoeff(), 1e-10);
  // The other candidate: its d2 is the direct residual with its own Kabsch rotation.
  const spharm::MatrixX3d p = spharm::rotate_real(a, other);
  const spharm::MatrixX3d res = p * s[1].object_rotation.transpose() - b;
  EXPECT_NEAR(s[1].d2, res.bottomRows(res.rows() - 1).squaredNorm(), 1e-10);
  EXPECT_GT(s[1].d2, 1e-3);
  EXPECT_NEAR(s[1].object_rotation.determinant(), 1, 1e-12);
  EXPECT_THROW(spharm::score_rotations(a, b, Rs, L + 1, false), std::invalid_argument);
  EXPECT_THROW(spharm::rotate_real(a.topRows(5), Rp), std::invalid_argument);
}
