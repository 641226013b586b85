#include "spharm/orientation.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>

namespace spharm {

using constants::kPi;
namespace {

// Error-free transformations: a + b = s + e and a * b = p + e exactly (round to nearest).
inline void two_sum(double a, double b, double& s, double& e) {
  s = a + b;
  const double bv = s - a, av = s - bv;
  e = (a - av) + (b - bv);
}
inline void two_product(double a, double b, double& p, double& e) {
  p = a * b;
  e = std::fma(a, b, -p);
}

// A nonoverlapping expansion (components of increasing magnitude, zeros dropped) of at most
// 24 terms: the exact sum of the six triple products, four doubles each.
struct Expansion {
  double c[25];
  int n = 0;
  // Adds b exactly (Shewchuk's grow-expansion): the running sum q absorbs each component,
  // the rounding errors stay behind as the new components.
  void add(double b) {
    double q = b;
    int m = 0;
    for (int i = 0; i < n; ++i) {
      double s, e;
      two_sum(q, c[i], s, e);
      q = s;
      if (e != 0) c[m++] = e;
    }
    if (q != 0) c[m++] = q;
    n = m;
  }
  int sign() const { return n == 0 ? 0 : (c[n - 1] > 0 ? 1 : -1); }
};

// Adds sign * x * y * z to the expansion exactly: x*y = p + e, then p*z and e*z split again.
void add_triple(Expansion& E, double sign, double x, double y, double z) {
  double p, e, p1, e1, p2, e2;
  two_product(sign * x, y, p, e);
  two_product(p, z, p1, e1);
  two_product(e, z, p2, e2);
  E.add(e2);
  E.add(p2);
  E.add(e1);
  E.add(p1);
}

int exact_orientation(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  Expansion E;
  add_triple(E, 1, a.x(), b.y(), c.z());
  add_triple(E, -1, a.x(), b.z(), c.y());
  add_triple(E, 1, a.y(), b.z(), c.x());
  add_triple(E, -1, a.y(), b.x(), c.z());
  add_triple(E, 1, a.z(), b.x(), c.y());
  add_triple(E, -1, a.z(), b.y(), c.x());
  return E.sign();
}

}  // namespace

int orientation(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  const double t1 = b.y() * c.z(), t2 = b.z() * c.y();
  const double t3 = b.z() * c.x(), t4 = b.x() * c.z();
  const double t5 = b.x() * c.y(), t6 = b.y() * c.x();
  const double det = a.x() * (t1 - t2) + a.y() * (t3 - t4) + a.z() * (t5 - t6);
  // The rounding error of this evaluation is below 4 eps times the permanent (the same sum
  // with every term's magnitude); 8 eps leaves a margin. Outside it the sign is certain.
  const double permanent = std::abs(a.x()) * (std::abs(t1) + std::abs(t2)) +
                           std::abs(a.y()) * (std::abs(t3) + std::abs(t4)) +
                           std::abs(a.z()) * (std::abs(t5) + std::abs(t6));
  const double bound = 8 * std::numeric_limits<double>::epsilon() * permanent;
  if (det > bound) return 1;
  if (det < -bound) return -1;
  return exact_orientation(a, b, c);
}

double signed_volume(const Eigen::Ref<const Points>& V, const Eigen::Ref<const Faces>& F) {
  double vol = 0;
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    vol += V.row(F(f, 0)).dot(V.row(F(f, 1)).cross(V.row(F(f, 2))));
  return vol / 6.0;
}

int surface_orientation(const Eigen::Ref<const Points>& V, const Eigen::Ref<const Faces>& F) {
  return signed_volume(V, F) < 0 ? -1 : 1;
}

double spherical_triangle_area(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                               const Eigen::Vector3d& c) {
  return 2.0 * std::atan2(a.dot(b.cross(c)), 1.0 + a.dot(b) + b.dot(c) + c.dot(a));
}

SphereCertificate certify_sphere(const Eigen::Ref<const Points>& S, const Eigen::Ref<const Faces>& F,
                                 int orient, double tol) {
  if (F.rows() == 0 || F.minCoeff() < 0 || F.maxCoeff() >= S.rows())
    throw std::invalid_argument("certify_sphere: face indices out of range of the sphere's points");
  SphereCertificate c;
  if (!S.allFinite()) {
    c.flipped = F.rows();
    return c;
  }
  Eigen::Index flipped = 0;
#pragma omp parallel for reduction(+ : flipped) schedule(static)
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    if (orient * orientation(S.row(F(f, 0)), S.row(F(f, 1)), S.row(F(f, 2))) <= 0) ++flipped;
  // Accumulated in face order, outside OpenMP, for identical answers on any thread count.
  double sum = 0;
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    sum += spherical_triangle_area(S.row(F(f, 0)).normalized(), S.row(F(f, 1)).normalized(),
                                   S.row(F(f, 2)).normalized());
  c.flipped = flipped;
  c.area_sum = orient * sum;
  c.bijective = flipped == 0 && std::abs(c.area_sum - 4 * kPi) <= tol * 4 * kPi;
  return c;
}

}  // namespace spharm
