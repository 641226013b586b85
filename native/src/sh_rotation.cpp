// Wigner matrices of the real basis (ZYZ factorisation with a cached d(pi/2)), and SHREC
// scoring.
#include "spharm/sh_rotation.hpp"

#include "spharm/rigid.hpp"

#include <cmath>
#include <complex>
#include <memory>
#include <mutex>
#include <stdexcept>

namespace spharm {

namespace {

constexpr double kHalfPi = 1.57079632679489661923;

// x <- G(Rz(a)) x for the rows of one degree (l + m indexing), cs[m] = (cos ma, sin ma).
template <class Mat>
void apply_z(Mat& x, int l, const std::vector<std::pair<double, double>>& cs) {
  for (int m = 1; m <= l; ++m) {
    const double c = cs[size_t(m)].first, s = cs[size_t(m)].second;
    for (Eigen::Index j = 0; j < x.cols(); ++j) {
      const double p = x(l + m, j), q = x(l - m, j);
      x(l + m, j) = c * p - s * q;
      x(l - m, j) = s * p + c * q;
    }
  }
}

std::vector<std::pair<double, double>> trig(double a, int L) {
  std::vector<std::pair<double, double>> cs(size_t(L + 1));
  for (int m = 0; m <= L; ++m) cs[size_t(m)] = {std::cos(m * a), std::sin(m * a)};
  return cs;
}

// Packed real blocks G^l(K), K = Rx(pi/2), for l = 0..L (column-major, wigner_offset).
std::vector<double> k_blocks(int L) {
  // d^l_{m'm}(pi/2) by the recurrence in l at fixed (m', m); cos(pi/2) = 0.
  std::vector<Eigen::MatrixXd> d(size_t(L + 1));
  for (int l = 0; l <= L; ++l) d[size_t(l)] = Eigen::MatrixXd::Zero(2 * l + 1, 2 * l + 1);
  for (int mp = -L; mp <= L; ++mp) {
    for (int m = -L; m <= L; ++m) {
      const int j0 = std::max(std::abs(m), std::abs(mp));
      // Border value at j0: +-sqrt(binomial(2 j0, j0 + k)) 2^-j0 (cos = sin = 1/sqrt 2).
      int k;
      double sign;
      if (mp == j0) { k = m; sign = ((j0 - m) & 1) ? -1.0 : 1.0; }
      else if (mp == -j0) { k = m; sign = 1.0; }
      else if (m == j0) { k = mp; sign = 1.0; }
      else { k = mp; sign = ((j0 + mp) & 1) ? -1.0 : 1.0; }
      // binomial(2 j0, j0 + |k|) 4^-j0 (<= 1) as a running product, halving whenever the
      // partial product exceeds 1 so that nothing overflows.
      double b = 1.0;
      int halvings = 2 * j0;
      for (int i = 1; i <= j0 - std::abs(k); ++i) {
        b *= double(j0 + std::abs(k) + i) / i;
        while (b > 1.0 && halvings > 0) { b *= 0.5; --halvings; }
      }
      for (; halvings > 0; --halvings) b *= 0.5;
      const double v = std::sqrt(b);
      double prev2 = 0, prev = sign * v;
      d[size_t(j0)](mp + j0, m + j0) = prev;
      for (int j = j0 + 1; j <= L; ++j) {
        double t = (m != 0 && mp != 0) ? -double(m) * mp / (double(j) * (j - 1)) * prev : 0.0;
        if (j - 1 > 0)
          t -= std::sqrt((double(j - 1) * (j - 1) - double(m) * m) * (double(j - 1) * (j - 1) - double(mp) * mp)) /
               (double(j - 1) * (2 * j - 1)) * prev2;
        const double val = double(j) * (2 * j - 1) / std::sqrt((double(j) * j - double(m) * m) * (double(j) * j - double(mp) * mp)) * t;
        d[size_t(j)](mp + j, m + j) = val;
        prev2 = prev;
        prev = val;
      }
    }
  }
  // Real basis: G(Ry(pi/2)) = T d T^H (T: complex harmonics -> real ones, unitary), then
  // G(K) = G(Rz(-pi/2)) G(Ry(pi/2)) G(Rz(pi/2)) since K = Rz(-pi/2) Ry(pi/2) Rz(pi/2).
  std::vector<double> out(size_t(wigner_offset(L + 1)), 0.0);
  const std::complex<double> I(0, 1);
  const double r2 = 1.0 / std::sqrt(2.0);
  for (int l = 0; l <= L; ++l) {
    const int n = 2 * l + 1;
    // Left product with the sparse T (two entries per row): (T M) rows from rows l+-m of M.
    auto left_T = [&](const Eigen::MatrixXcd& M) {
      Eigen::MatrixXcd P(n, n);
      P.row(l) = M.row(l);
      for (int m = 1; m <= l; ++m) {
        const double s = (m & 1) ? -1.0 : 1.0;
        P.row(l + m) = r2 * (M.row(l + m) + s * M.row(l - m));
        P.row(l - m) = -I * r2 * (M.row(l + m) - s * M.row(l - m));
      }
      return P;
    };
    // T d T^H = T (T d^T)^H; d is real.
    const Eigen::MatrixXcd TdT = left_T(d[size_t(l)].transpose().cast<std::complex<double>>());
    Eigen::MatrixXd G = left_T(TdT.adjoint()).real();
    // Zm G Zp = Zm (Zm G^T)^T with Zm = G(Rz(-pi/2)) = Zp^T.
    const auto cs = trig(-kHalfPi, l);
    Eigen::MatrixXd Gt = G.transpose();
    apply_z(Gt, l, cs);
    G = Gt.transpose();
    apply_z(G, l, cs);
    Eigen::Map<Eigen::MatrixXd>(out.data() + wigner_offset(l), n, n) = G;
  }
  return out;
}

// The cached G(K) table covering at least degree L (grown on demand, shared read-only).
std::shared_ptr<const std::vector<double>> k_table(int L) {
  static std::mutex mu;
  static std::shared_ptr<const std::vector<double>> table;
  static int have = -1;
  std::lock_guard<std::mutex> lock(mu);
  if (L > have) {
    const int want = L;
    table = std::make_shared<const std::vector<double>>(k_blocks(want));
    have = want;
  }
  return table;
}

struct Euler {
  double alpha, beta, gamma;
};

// ZYZ angles with R = Rz(alpha) Ry(beta) Rz(gamma) to rounding: gamma is read from the
// residual, which stays a z rotation when alpha is ill-determined (beta near 0 or pi).
Euler zyz(const Eigen::Matrix3d& R) {
  Euler e;
  e.beta = std::atan2(std::hypot(R(0, 2), R(1, 2)), R(2, 2));
  e.alpha = std::atan2(R(1, 2), R(0, 2));
  const Eigen::Matrix3d M = Eigen::AngleAxisd(-e.beta, Eigen::Vector3d::UnitY()).toRotationMatrix() *
                            Eigen::AngleAxisd(-e.alpha, Eigen::Vector3d::UnitZ()).toRotationMatrix() * R;
  e.gamma = std::atan2(M(1, 0), M(0, 0));
  return e;
}

// The rotation applied degree by degree: x_l <- G^l(R) x_l for l = 0..L.
struct Rotator {
  int L;
  std::shared_ptr<const std::vector<double>> K;
  std::vector<std::pair<double, double>> ca, cb, cg;
  Rotator(const Eigen::Matrix3d& R, int L_) : L(L_), K(k_table(L_)) {
    const Euler e = zyz(R);
    ca = trig(e.alpha, L);
    cb = trig(e.beta, L);
    cg = trig(e.gamma, L);
  }
  // x: (2l+1) rows of degree l, any number of columns; overwritten with G^l x.
  void apply(int l, Eigen::MatrixXd& x) const {
    const int n = 2 * l + 1;
    Eigen::Map<const Eigen::MatrixXd> Gk(K->data() + wigner_offset(l), n, n);
    apply_z(x, l, cg);
    Eigen::MatrixXd y = Gk * x;
    apply_z(y, l, cb);
    x.noalias() = Gk.transpose() * y;
    apply_z(x, l, ca);
  }
};

}  // namespace

std::vector<double> wigner_real(const Eigen::Matrix3d& R, int L) {
  if (L < 0) throw std::invalid_argument("wigner_real: degree must be >= 0");
  std::vector<double> t(size_t(wigner_offset(L + 1)), 0.0);
  const Rotator rot(R, L);
  for (int l = 0; l <= L; ++l) {
    Eigen::MatrixXd x = Eigen::MatrixXd::Identity(2 * l + 1, 2 * l + 1);
    rot.apply(l, x);
    Eigen::Map<Eigen::MatrixXd>(t.data() + wigner_offset(l), 2 * l + 1, 2 * l + 1) = x;
  }
  return t;
}

namespace {

int degree_of(Eigen::Index rows, const char* what) {
  const int L = int(std::lround(std::sqrt(double(rows)))) - 1;
  if (L < 0 || num_coeffs(L) != rows)
    throw std::invalid_argument(std::string(what) + ": coefficient rows must be (L+1)^2");
  return L;
}

}  // namespace

MatrixX3d rotate_real(const Eigen::Ref<const MatrixX3d>& a, const Eigen::Matrix3d& R) {
  const int L = degree_of(a.rows(), "rotate_real");
  const Rotator rot(R, L);
  MatrixX3d out(a.rows(), 3);
  for (int l = 0; l <= L; ++l) {
    Eigen::MatrixXd x = a.middleRows(coeff_index(l, -l), 2 * l + 1);
    rot.apply(l, x);
    out.middleRows(coeff_index(l, -l), 2 * l + 1) = x;
  }
  return out;
}

std::vector<RotationScore> score_rotations(const Eigen::Ref<const MatrixX3d>& a,
                                           const Eigen::Ref<const MatrixX3d>& b,
                                           const Eigen::Ref<const Eigen::Matrix<double, Eigen::Dynamic, 9, Eigen::RowMajor>>& Rs,
                                           int degree, bool scale) {
  if (degree < 1) throw std::invalid_argument("score_rotations: degree must be >= 1");
  if (a.rows() < num_coeffs(degree) || b.rows() < num_coeffs(degree))
    throw std::invalid_argument("score_rotations: both coefficient sets need (degree+1)^2 rows");
  const Eigen::Index K = num_coeffs(degree);
  const MatrixX3d A = a.topRows(K), B = b.topRows(K);
  // Degree 0 (the centroid) is left out of both norms and of the cross term.
  const double nA = A.bottomRows(K - 1).squaredNorm(), nB = B.bottomRows(K - 1).squaredNorm();
  std::vector<RotationScore> out(size_t(Rs.rows()));
  // Small batches (the refinement's finite differences) run serially: waking the team costs
  // more than the work.
#pragma omp parallel for schedule(dynamic, 4) if (Rs.rows() >= 32)
  for (Eigen::Index i = 0; i < Rs.rows(); ++i) {
    Eigen::Matrix3d Rp;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) Rp(r, c) = Rs(i, 3 * r + c);
    const Rotator rot(Rp, degree);
    Eigen::Matrix3d H = Eigen::Matrix3d::Zero();  // (G a)^T b over degrees >= 1
    for (int l = 1; l <= degree; ++l) {
      Eigen::MatrixXd x = A.middleRows(coeff_index(l, -l), 2 * l + 1);
      rot.apply(l, x);
      H.noalias() += x.transpose() * B.middleRows(coeff_index(l, -l), 2 * l + 1);
    }
    // Kabsch: max over proper Ro of tr(Ro H) = s1 + s2 + d s3.
    const KabschRotation fit = kabsch_rotation(H);
    RotationScore s;
    s.object_rotation = fit.R;
    const Eigen::Vector3d sv = fit.singular_values;
    const double d = fit.d;
    const double T = sv[0] + sv[1] + d * sv[2];
    if (scale && nA > 0 && T > 0) {
      s.scale = T / nA;
      s.d2 = std::max(0.0, nB - T * T / nA);
    } else {
      s.d2 = std::max(0.0, nA + nB - 2 * T);
    }
    out[size_t(i)] = s;
  }
  return out;
}

}  // namespace spharm
