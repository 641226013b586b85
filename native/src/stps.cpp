#include "spharm/stps.hpp"

#include <cmath>
#include <stdexcept>

namespace spharm {
namespace {
using constants::kPi;

double polar(const Eigen::Vector3d& x) { return std::atan2(std::hypot(x[0], x[1]), x[2]); }
double azimuth(const Eigen::Vector3d& x) { return std::atan2(x[1], x[0]); }

// Angle in (-pi, pi]: the shorter way round in longitude.
double wrap_angle(double a) {
  a = std::remainder(a, 2 * kPi);
  return a <= -kPi ? a + 2 * kPi : a;
}

// Geodesic displacement log_p(q): tangent at p, length = angle(p, q).
Eigen::Vector3d sphere_log(const Eigen::Vector3d& p, const Eigen::Vector3d& q) {
  const Eigen::Vector3d w = q - p.dot(q) * p;
  const double s = w.norm(), angle = std::atan2(p.cross(q).norm(), p.dot(q));
  if (s < 1e-300) return Eigen::Vector3d::Zero();
  return (angle / s) * w;
}

// exp_x(t) for a tangent vector t at x.
Eigen::Vector3d sphere_exp(const Eigen::Vector3d& x, const Eigen::Vector3d& t) {
  const double a = t.norm();
  const double sinc = a < 1e-6 ? 1 - a * a / 6 : std::sin(a) / a;
  return (std::cos(a) * x + sinc * t).normalized();
}
// R between the point (x, y, z) and row i of P: the one formula of field() and the kernel matrix.
double pair_kernel(double x, double y, double z, const Points& P, Eigen::Index i) {
  const double dx = x - P(i, 0), dy = y - P(i, 1), dz = z - P(i, 2);
  return stps_kernel_w(0.25 * (dx * dx + dy * dy + dz * dz));
}
}  // namespace

StpsScheme parse_stps_scheme(const std::string& name) {
  if (name == "tangent") return StpsScheme::Tangent;
  if (name == "chord") return StpsScheme::Chord;
  if (name == "angles") return StpsScheme::Angles;
  throw std::invalid_argument("unknown STPS scheme '" + name + "': choose tangent, chord or angles");
}

std::string to_string(StpsScheme s) {
  switch (s) {
    case StpsScheme::Tangent: return "tangent";
    case StpsScheme::Chord: return "chord";
    case StpsScheme::Angles: return "angles";
  }
  return "?";
}

double stps_q2(double W) {
  if (W <= 0) return 0.5;  // the W ln W terms vanish at W = 0
  const double s = std::sqrt(W);
  const double A = std::log1p(1.0 / s);
  return 0.5 * (A * (12 * W * W - 4 * W) - 12 * W * s + 6 * W + 1);
}

double stps_kernel_w(double W) { return (stps_q2(W) - 1.0 / 3.0) / (4 * kPi); }

double stps_kernel(double z) { return stps_kernel_w(0.5 * (1 - z)); }

Eigen::Matrix3d rotation_between(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const Eigen::Vector3d ua = a.normalized(), ub = b.normalized();
  const Eigen::Vector3d axis = ua.cross(ub);
  const double s = axis.norm(), c = ua.dot(ub);
  if (s < 1e-15) {
    if (c > 0) return Eigen::Matrix3d::Identity();
    // Half-turn about any axis orthogonal to a.
    Eigen::Vector3d o = std::abs(ua[0]) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
    o = (o - o.dot(ua) * ua).normalized();
    return 2 * o * o.transpose() - Eigen::Matrix3d::Identity();
  }
  return Eigen::AngleAxisd(std::atan2(s, c), axis / s).toRotationMatrix();
}

Stps::Stps(const Eigen::Ref<const Points>& P, const Eigen::Ref<const Points>& Q, StpsScheme scheme)
    : P_(P), scheme_(scheme) {
  const Eigen::Index n = P.rows();
  if (n < 1 || Q.rows() != n) throw std::invalid_argument("STPS needs as many targets as landmarks (at least one)");
  if (!P.allFinite() || !Q.allFinite()) throw std::invalid_argument("STPS landmarks contain NaN or Inf");
  const int k = scheme == StpsScheme::Angles ? 2 : 3;
  Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(n + 1, k);
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Vector3d p = P.row(i).transpose().normalized(), q = Q.row(i).transpose().normalized();
    P_.row(i) = p.transpose();
    if (scheme == StpsScheme::Tangent) {
      if (p.dot(q) < -1 + 1e-12)
        throw std::invalid_argument("landmark " + std::to_string(i) +
                                    " is antipodal to its target: its geodesic is undefined");
      rhs.block(i, 0, 1, 3) = sphere_log(p, q).transpose();
    } else if (scheme == StpsScheme::Chord) {
      rhs.block(i, 0, 1, 3) = (q - p).transpose();
    } else {
      rhs(i, 0) = polar(q) - polar(p);
      rhs(i, 1) = wrap_angle(azimuth(q) - azimuth(p));
    }
  }
  Eigen::MatrixXd M(n + 1, n + 1);
  for (Eigen::Index i = 0; i < n; ++i) {
    for (Eigen::Index j = 0; j <= i; ++j) {
      const double W = 0.25 * (P_.row(i) - P_.row(j)).squaredNorm();
      if (i != j && W < 1e-24)
        throw std::invalid_argument("landmarks " + std::to_string(j) + " and " + std::to_string(i) +
                                    " coincide: STPS needs distinct landmarks");
      M(i, j) = M(j, i) = stps_kernel_w(W);
    }
    M(i, n) = M(n, i) = 1;
  }
  M(n, n) = 0;
  const Eigen::FullPivLU<Eigen::MatrixXd> lu(M);
  if (!lu.isInvertible()) throw std::invalid_argument("STPS system is singular (landmarks too close)");
  coef_ = lu.solve(rhs);
  // One step of iterative refinement: clustered landmarks make the system ill-conditioned,
  // and landmarks must land on their targets to ~1e-12 rad.
  coef_ += lu.solve(rhs - M * coef_);
}

Eigen::MatrixXd Stps::field(const Eigen::Ref<const Points>& X) const {
  const Eigen::Index m = X.rows(), n = P_.rows(), k = coef_.cols();
  Eigen::MatrixXd U(m, k);
#pragma omp parallel for schedule(static) if (m > 4096)
  for (Eigen::Index r = 0; r < m; ++r) {
    const double x = X(r, 0), y = X(r, 1), z = X(r, 2);
    double acc[3] = {coef_(n, 0), coef_(n, 1), k > 2 ? coef_(n, 2) : 0.0};
    for (Eigen::Index i = 0; i < n; ++i) {
      const double R = pair_kernel(x, y, z, P_, i);
      for (Eigen::Index c = 0; c < k; ++c) acc[c] += coef_(i, c) * R;
    }
    for (Eigen::Index c = 0; c < k; ++c) U(r, c) = acc[c];
  }
  return U;
}

Eigen::MatrixXd stps_kernel_matrix(const Eigen::Ref<const Points>& X, const Eigen::Ref<const Points>& P) {
  const Eigen::Index m = X.rows(), n = P.rows();
  const Points Pc = P;
  Eigen::MatrixXd K(m, n);
#pragma omp parallel for schedule(static) if (m > 4096)
  for (Eigen::Index r = 0; r < m; ++r)
    for (Eigen::Index i = 0; i < n; ++i) K(r, i) = pair_kernel(X(r, 0), X(r, 1), X(r, 2), Pc, i);
  return K;
}

Eigen::MatrixXd Stps::field_from_kernel(const Eigen::MatrixXd& kernel) const {
  const Eigen::Index n = P_.rows();
  if (kernel.cols() != n) throw std::invalid_argument("STPS kernel matrix has the wrong number of columns");
  return (kernel * coef_.topRows(n)).rowwise() + coef_.row(n);
}

Points Stps::operator()(const Eigen::Ref<const Points>& X) const {
  if (!X.allFinite()) throw std::invalid_argument("STPS input points contain NaN or Inf");
  return apply(X, field(X));
}

Points Stps::apply(const Eigen::Ref<const Points>& X, const Eigen::MatrixXd& U) const {
  Points Y(X.rows(), 3);
#pragma omp parallel for schedule(static) if (X.rows() > 4096)
  for (Eigen::Index r = 0; r < X.rows(); ++r) {
    const Eigen::Vector3d x = X.row(r).transpose().normalized();
    Eigen::Vector3d y;
    if (scheme_ == StpsScheme::Angles) {
      const double th = polar(x) + U(r, 0), ph = azimuth(x) + U(r, 1);
      y << std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th);
    } else if (scheme_ == StpsScheme::Tangent) {
      const Eigen::Vector3d u = U.row(r).transpose();
      y = sphere_exp(x, u - u.dot(x) * x);
    } else {
      const Eigen::Vector3d v = x + U.row(r).transpose();
      // A chord field that cancels the point itself has no direction: keep the point
      // (the face check downstream reports the collapse).
      y = v.norm() > 1e-300 ? Eigen::Vector3d(v.normalized()) : x;
    }
    Y.row(r) = y.transpose();
  }
  return Y;
}

}  // namespace spharm
