#include "spharm/distortion.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <utility>

namespace spharm {

DistortionCosts distortion_costs(const Eigen::Ref<const Points>& X0,
                                 const Eigen::Ref<const Points>& X1,
                                 const Eigen::Ref<const Faces>& F, bool after_is_sphere) {
  if (X0.rows() != X1.rows())
    throw std::invalid_argument("before and after meshes must have the same vertices");
  if (F.rows() == 0) throw std::invalid_argument("no faces");
  if (F.minCoeff() < 0 || F.maxCoeff() >= X0.rows())
    throw std::invalid_argument("face indices out of range");
  if (!X0.allFinite() || !X1.allFinite()) throw std::invalid_argument("points contain NaN or Inf");
  const Eigen::Index m = F.rows();
  Eigen::VectorXd a0(m), a1(m);
  Eigen::Matrix<double, Eigen::Dynamic, 3> n0(m, 3);
  for (Eigen::Index f = 0; f < m; ++f) {
    const Eigen::Vector3d p = X0.row(F(f, 0)), q = X0.row(F(f, 1)), r = X0.row(F(f, 2));
    const Eigen::Vector3d P = X1.row(F(f, 0)), Q = X1.row(F(f, 1)), R = X1.row(F(f, 2));
    n0.row(f) = (q - p).cross(r - p).transpose();
    a0[f] = 0.5 * n0.row(f).norm();
    a1[f] = 0.5 * (Q - P).cross(R - P).norm();
  }
  const double s0 = a0.sum(), s1 = a1.sum();
  for (const auto& [s, name] : {std::pair<double, const char*>{s0, "before"}, {s1, "after"}}) {
    if (!std::isfinite(s))
      throw std::invalid_argument(std::string("the ") + name + " mesh's area overflows (coordinates near " +
                                  "1e150 or beyond): scale it down");
    if (!(s > 0))
      throw std::invalid_argument(std::string("the ") + name + " mesh has zero total area: every " +
                                  "triangle is degenerate");
  }
  const int orient = after_is_sphere ? surface_orientation(X0, F) : 1;
  // Lengths scale with the square root of the area normalisation.
  const double k0 = 1.0 / std::sqrt(s0), k1 = 1.0 / std::sqrt(s1);

  DistortionCosts c;
  double adc_sum = 0, ldc_sum = 0, area_used = 0, adc_w = 1, ldc_w = 1;
  for (Eigen::Index f = 0; f < m; ++f) {
    const Eigen::Vector3d p = X0.row(F(f, 0)) * k0, q = X0.row(F(f, 1)) * k0, r = X0.row(F(f, 2)) * k0;
    const Eigen::Vector3d P = X1.row(F(f, 0)) * k1, Q = X1.row(F(f, 1)) * k1, R = X1.row(F(f, 2)) * k1;
    const double A0 = a0[f] / s0, A1 = a1[f] / s1;
    const Eigen::Vector3d N1 = (Q - P).cross(R - P);
    const bool flipped = after_is_sphere ? orient * orientation(P, Q, R) <= 0
                                         : N1.dot(n0.row(f).transpose()) <= 0;
    if (flipped) ++c.flipped;
    if (!(A0 > 0)) {
      ++c.degenerate;
      continue;
    }
    // Area ratio, contraction and expansion treated alike (eq. 7's max(C, 1/C)).
    const double ca = A1 / A0;
    const double ca_sym = ca > 0 ? std::max(ca, 1.0 / ca) : std::numeric_limits<double>::infinity();
    // Sander's stretch: `before` triangle in its own 2D frame (s, t), mapped to 3D `after`.
    const Eigen::Vector3d e1 = (q - p).normalized();
    const Eigen::Vector3d e2 = n0.row(f).transpose().normalized().cross(e1);
    const double s1_ = 0, t1 = 0, s2 = (q - p).dot(e1), t2 = 0, s3 = (r - p).dot(e1), t3 = (r - p).dot(e2);
    const double A2 = ((s2 - s1_) * (t3 - t1) - (s3 - s1_) * (t2 - t1)) / 2;
    const Eigen::Vector3d Ss = (P * (t2 - t3) + Q * (t3 - t1) + R * (t1 - t2)) / (2 * A2);
    const Eigen::Vector3d St = (P * (s3 - s2) + Q * (s1_ - s3) + R * (s2 - s1_)) / (2 * A2);
    const double a = Ss.dot(Ss), b = Ss.dot(St), cc = St.dot(St);
    const double root = std::sqrt((a - cc) * (a - cc) + 4 * b * b);
    const double G = std::sqrt(std::max(0.0, (a + cc + root) / 2));
    // The smaller singular value as |Ss x St| / G (their product is the area ratio): the
    // difference (a + cc - root) cancels to 0 on a needle and would make g = 0, LDC infinite.
    const double g = G > 0 ? Ss.cross(St).norm() / G : 0.0;
    const double inv_g = g > 0 ? 1.0 / g : std::numeric_limits<double>::infinity();
    // max(C, 1/C) A1 written as max(A1^2/A0, A0): finite even where A1 = 0.
    adc_sum += std::max(A1 * A1 / A0, A0);
    ldc_sum += g > 0 ? (G * G + inv_g * inv_g) * A1 : std::numeric_limits<double>::infinity();
    area_used += A1;
    adc_w = std::max(adc_w, ca_sym);
    ldc_w = std::max(ldc_w, std::max(G, inv_g));
  }
  c.adc_avg = adc_sum / area_used;
  c.ldc_avg = std::sqrt(ldc_sum / (2 * area_used));
  c.adc_worst = adc_w;
  c.ldc_worst = ldc_w;
  if (c.flipped > 0) {
    c.adc_worst = c.ldc_worst = std::numeric_limits<double>::infinity();
  }
  return c;
}

}  // namespace spharm
