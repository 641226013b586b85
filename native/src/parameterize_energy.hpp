// Energy of the parameterization (parameterize.hpp, "Energy per face"): area distortion
// with its fold barrier plus the length term (symmetric Dirichlet, or its inverse half:
// the L2 stretch), per face with the
// gradients of its vertices. Internal to parameterize*.cpp.
#pragma once
#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

namespace spharm::param {

using Vec3 = Eigen::Vector3d;
constexpr double kInf = std::numeric_limits<double>::infinity();

// Energy of one face (P0, P1, P2) on the sphere, and its gradient with respect to each of
// its three vertices. inv_a, inv_b normalise surface and sphere areas to total 1; a_min is
// the floor of the surface area fraction (degenerate faces).

// forward: weight of |J|^2 beside |J^-1|^2 in the length term (1 symmetric Dirichlet, 0 the
// L2 stretch of the sphere-to-surface map alone).
struct EnergyParams {
  double inv_a = 1, inv_b = 1, a_min = 0, lambda = 0, power = 1, forward = 1;
};

// What the energy needs of a surface triangle: twice its area and the cotangents of its
// angles (in the face's vertex order), which give the Dirichlet energy of any linear map of
// it: area * |J|^2 = (1/2) sum_k cot_k |e_k|^2, e_k the image of the edge opposite vertex k.
struct Rest {
  double area2 = 0;
  std::array<double, 3> cot{};
};

inline Rest rest_of(const Vec3& X0, const Vec3& X1, const Vec3& X2) {
  const Vec3 X[3] = {X0, X1, X2};
  Rest q;
  q.area2 = (X1 - X0).cross(X2 - X0).norm();
  if (q.area2 > 0)
    for (int k = 0; k < 3; ++k) q.cot[k] = (X[(k + 1) % 3] - X[k]).dot(X[(k + 2) % 3] - X[k]) / q.area2;
  return q;
}

// `grad` receives the gradients of the first kGrads vertices (0, 1 or 3; face order). A
// template so the energy-only version (most calls: line searches) and the one-vertex
// version (local descent, with its vertex first) do only their share.
template <int kGrads>
double face_energy(const Vec3& P0, const Vec3& P1, const Vec3& P2, const Rest& rest, const EnergyParams& ep,
                   Vec3* grad) {
  // Two sphere areas: the chord triangle's (what the distortion costs measure) for the
  // expansion term, and det[P0, P1, P2] / 2 (the chord area times the distance of the
  // face's plane to the centre) for the contraction term: equal for small faces, and the
  // latter vanishes exactly when a face folds, so 1/r is a true barrier even for the huge
  // faces of coarse meshes (whose chord area stays large as their plane passes the centre).
  const Vec3 n = (P1 - P0).cross(P2 - P0);
  const double det = P0.dot(n);
  if (!(det > 0)) return kInf;
  const double a0 = 0.5 * rest.area2 * ep.inv_a;
  const double a = std::max(a0, ep.a_min), ia = 1 / a;  // few divisions: they dominate
  const double nn = n.norm(), hb = 0.5 * ep.inv_b;
  const double r = hb * det * ia, ir = 1 / r;
  const double rc = hb * nn * ia, p = ep.power;
  const bool linear = p == 1;
  const double rcp = linear ? rc : std::pow(rc, p), irdp = linear ? ir : std::pow(r, -p);
  double e = linear ? a * (rcp + irdp) : a * (rcp + irdp) / p;
  const Vec3 P[3] = {P0, P1, P2};
  // d(det)/dP_k = P_(k+1) x P_(k+2); d|n|/dP_k = n/|n| x (P_(k+2) - P_(k+1)).
  Vec3 ddet[3], g[3];  // local until the end: no store-to-load round trips through `grad`
  if constexpr (kGrads > 0) {
    const double gc = (linear ? 1.0 : rcp / rc) * hb / nn, gd = irdp * ir;
    for (int k = 0; k < kGrads; ++k) {
      const Vec3& Q = P[(k + 1) % 3];
      const Vec3& R = P[(k + 2) % 3];
      ddet[k] = hb * Q.cross(R);
      g[k] = gc * n.cross(R - Q) - gd * ddet[k];
    }
  }
  if (ep.lambda > 0 && a0 > ep.a_min) {
    // Lengths normalised like the areas: D = |J|^2 (a0 = a here), and |J^-1|^2 = D / r^2.
    const Vec3 E[3] = {P1 - P2, P2 - P0, P0 - P1};  // edge opposite vertex k
    const double c = hb * ia;
    const double D = c * (rest.cot[0] * E[0].squaredNorm() + rest.cot[1] * E[1].squaredNorm() +
                          rest.cot[2] * E[2].squaredNorm());
    const double ir2 = ir * ir, w = 0.5 * ep.lambda * a;
    e += w * D * (ep.forward + ir2);
    if constexpr (kGrads > 0) {
      const double cd = 2 * c * (ep.forward + ir2), cr = 2 * D * ir2 * ir * ia;
      for (int k = 0; k < kGrads; ++k) {
        const int k1 = (k + 1) % 3, k2 = (k + 2) % 3;
        // Vertex k ends the edges opposite k1 (to k2) and opposite k2 (to k1).
        g[k] += w * (cd * (rest.cot[k1] * (P[k] - P[k2]) + rest.cot[k2] * (P[k] - P[k1])) - cr * ddet[k]);
      }
    }
  }
  for (int k = 0; k < kGrads; ++k) grad[k] = g[k];
  return e;
}

}  // namespace spharm::param
