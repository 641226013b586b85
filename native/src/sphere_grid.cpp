#include "spharm/sphere_grid.hpp"

#include <Eigen/Eigenvalues>
#include <cmath>

namespace spharm {

using constants::kPi;

// Golub-Welsch: n is small here (<= a few hundred), so the dense eigenproblem is instant.
void gauss_legendre(int n, Eigen::VectorXd& x, Eigen::VectorXd& w) {
  Eigen::MatrixXd J = Eigen::MatrixXd::Zero(n, n);
  for (int k = 1; k < n; ++k) J(k, k - 1) = J(k - 1, k) = k / std::sqrt(4.0 * k * k - 1);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(J);
  x = es.eigenvalues();
  w = 2 * es.eigenvectors().row(0).transpose().array().square();
}

SphereGrid::SphereGrid(int L, int exact_degree) : L_(L) {
  n_lat_ = exact_degree / 2 + 1;
  n_lon_ = exact_degree + 1;
  Eigen::VectorXd gw;
  gauss_legendre(n_lat_, z_, gw);
  w_.resize(size());
  for (int r = 0; r < n_lat_; ++r) w_.segment(Eigen::Index(r) * n_lon_, n_lon_).setConstant(gw[r] * 2 * kPi / n_lon_);
  const LegendreTable table(L);
  Eigen::MatrixXd Pc(n_lat_, num_packed(L));
  const Eigen::VectorXd st = (1 - z_.array().square()).sqrt();  // Gauss nodes avoid the poles
  legendre_block(table, z_.data(), st.data(), n_lat_, Pc.data(), n_lat_);
  P_ = Pc;
  cos_.resize(n_lon_, L + 1);
  sin_.resize(n_lon_, L + 1);
  for (int j = 0; j < n_lon_; ++j)
    for (int m = 0; m <= L; ++m) {
      const double ph = 2 * kPi * j / n_lon_, f = m == 0 ? 1.0 : std::sqrt(2.0);
      cos_(j, m) = f * std::cos(m * ph);
      sin_(j, m) = f * std::sin(m * ph);
    }
}

MatrixX3d SphereGrid::points() const {
  MatrixX3d X(size(), 3);
  for (int r = 0; r < n_lat_; ++r) {
    const double s = std::sqrt((1 - z_[r]) * (1 + z_[r]));
    for (int j = 0; j < n_lon_; ++j) {
      const double ph = 2 * kPi * j / n_lon_;
      X.row(Eigen::Index(r) * n_lon_ + j) << s * std::cos(ph), s * std::sin(ph), z_[r];
    }
  }
  return X;
}

MatrixX3d SphereGrid::synthesize(const Packed& c) const {
  MatrixX3d out(size(), 3);
  Eigen::MatrixXd Fc(L_ + 1, 3), Fs(L_ + 1, 3);
  for (int r = 0; r < n_lat_; ++r) {
    // Legendre sums per order, then the azimuthal sums.
    for (int m = 0; m <= L_; ++m) {
      const Eigen::Index o = packed_offset(L_, m), nl = L_ - m + 1;
      const auto p = P_.row(r).segment(o, nl);
      Fc.row(m) = p * c.block(o, 0, nl, 3);
      Fs.row(m) = p * c.block(o, 3, nl, 3);
    }
    out.middleRows(Eigen::Index(r) * n_lon_, n_lon_).noalias() = cos_ * Fc + sin_ * Fs;
  }
  return out;
}

Packed SphereGrid::integrate(const MatrixX3d& X) const {
  Packed acc = Packed::Zero(num_packed(L_), 6);
  for (int r = 0; r < n_lat_; ++r) {
    const auto rows = X.middleRows(Eigen::Index(r) * n_lon_, n_lon_);
    const auto wr = w_.segment(Eigen::Index(r) * n_lon_, n_lon_);
    const MatrixX3d WX = wr.asDiagonal() * rows;
    const Eigen::MatrixXd Gc = cos_.transpose() * WX, Gs = sin_.transpose() * WX;  // (L+1) x 3
    for (int m = 0; m <= L_; ++m) {
      const Eigen::Index o = packed_offset(L_, m), nl = L_ - m + 1;
      const auto p = P_.row(r).segment(o, nl).transpose();
      acc.block(o, 0, nl, 3) += p * Gc.row(m);
      if (m > 0) acc.block(o, 3, nl, 3) += p * Gs.row(m);
    }
  }
  return acc;
}

}  // namespace spharm
