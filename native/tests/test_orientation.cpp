// The shared orientation predicate and the sphere-map certificate (orientation.hpp), against
// exact integer arithmetic and analytic areas.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "spharm/orientation.hpp"
#include "spharm/sampling.hpp"

namespace {

using spharm::constants::kPi;
using Vec = Eigen::Vector3d;

// det[a, b, c] of small integer vectors in exact 128-bit integer arithmetic.
int exact_sign(const Eigen::Vector3i& a, const Eigen::Vector3i& b, const Eigen::Vector3i& c) {
  const __int128 d = __int128(a.x()) * (__int128(b.y()) * c.z() - __int128(b.z()) * c.y()) +
                     __int128(a.y()) * (__int128(b.z()) * c.x() - __int128(b.x()) * c.z()) +
                     __int128(a.z()) * (__int128(b.x()) * c.y() - __int128(b.y()) * c.x());
  return d > 0 ? 1 : (d < 0 ? -1 : 0);
}

TEST(Orientation, ExactOnIntegerTriplesBeyondDoublePrecisionProducts) {
  // Coordinates up to 2^26: the triple products need 78 bits, more than a double holds, and
  // near-coplanar triples make the rounded determinant's sign unreliable.
  std::mt19937_64 rng(7);
  std::uniform_int_distribution<int> big(-(1 << 26), 1 << 26), small(-3, 3);
  int near_zero = 0;
  for (int k = 0; k < 20000; ++k) {
    Eigen::Vector3i a, b, c;
    for (int j = 0; j < 3; ++j) a[j] = big(rng), b[j] = big(rng);
    // c close to a combination of a and b: nearly coplanar with the origin.
    const int s = small(rng), t = small(rng);
    for (int j = 0; j < 3; ++j) c[j] = s * a[j] + t * b[j] + small(rng);
    const int want = exact_sign(a, b, c);
    near_zero += want == 0;
    ASSERT_EQ(spharm::orientation(a.cast<double>(), b.cast<double>(), c.cast<double>()), want) << k;
  }
  EXPECT_GT(near_zero, 0);  // exactly degenerate triples were among them
}

TEST(Orientation, AntisymmetricAndCyclicOnNearlyCollinearSpherePoints) {
  // Three points on one great circle up to 1 ulp: every permutation must agree with the
  // parity of the permutation, which a plain a . (b x c) does not guarantee.
  std::mt19937_64 rng(3);
  std::normal_distribution<double> g;
  for (int k = 0; k < 5000; ++k) {
    const Vec a = Vec(g(rng), g(rng), g(rng)).normalized(), b = Vec(g(rng), g(rng), g(rng)).normalized();
    Vec c = (a + b).normalized();
    c[k % 3] = std::nextafter(c[k % 3], k % 2 ? 2.0 : -2.0);
    const int s = spharm::orientation(a, b, c);
    EXPECT_EQ(spharm::orientation(b, c, a), s);
    EXPECT_EQ(spharm::orientation(c, a, b), s);
    EXPECT_EQ(spharm::orientation(b, a, c), -s);
    EXPECT_EQ(spharm::orientation(a, c, b), -s);
  }
}

TEST(Orientation, CertificateCountsCoveringsNotOnlyFlips) {
  const spharm::SphereMesh m = spharm::icosphere(2);
  auto c = spharm::certify_sphere(m.V, m.F, 1);
  EXPECT_TRUE(c.bijective);
  EXPECT_EQ(c.flipped, 0);
  EXPECT_NEAR(c.area_sum, 4 * kPi, 1e-10);
  // The same faces listed twice: nothing flipped, the sphere covered twice.
  spharm::Faces F2(2 * m.F.rows(), 3);
  F2 << m.F, m.F;
  c = spharm::certify_sphere(m.V, F2, 1);
  EXPECT_EQ(c.flipped, 0);
  EXPECT_FALSE(c.bijective);
  EXPECT_NEAR(c.coverings(), 2, 1e-10);
  // An inward mesh is judged against its own orientation.
  spharm::Faces Fi = m.F;
  Fi.col(1).swap(Fi.col(2));
  EXPECT_EQ(spharm::surface_orientation(m.V, Fi), -1);
  EXPECT_TRUE(spharm::certify_sphere(m.V, Fi, -1).bijective);
  EXPECT_EQ(spharm::certify_sphere(m.V, Fi, 1).flipped, m.F.rows());
}

TEST(Orientation, SphericalTriangleAreaOfAnOctant) {
  EXPECT_NEAR(spharm::spherical_triangle_area(Vec::UnitX(), Vec::UnitY(), Vec::UnitZ()), kPi / 2, 1e-15);
  EXPECT_NEAR(spharm::spherical_triangle_area(Vec::UnitX(), Vec::UnitZ(), Vec::UnitY()), -kPi / 2, 1e-15);
}

}  // namespace
