// The orientation predicate and the certificate of a sphere map, shared by certification,
// distortion and registration (one predicate, one numerical form).
//
// orientation(a, b, c) is the exact sign of det[a, b, c] = a . (b x c): for unit vectors the
// orientation of the chord triangle (a, b, c) seen from outside the sphere, for surface
// vertices the sign of the tetrahedron (0, a, b, c). A floating-point filter decides almost
// every call; where rounding could change the sign, the determinant is summed exactly
// (error-free products by FMA and an exact expansion sum), so the sign never depends on the
// order of the vertices or the frame the points are rotated into.
#pragma once
#include <Eigen/Dense>

#include "spharm/types.hpp"

namespace spharm {

// +1, 0 or -1: the exact sign of a . (b x c) for finite inputs (0 only for an exactly
// degenerate triple).
int orientation(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c);

// Enclosed signed volume of a closed triangle mesh (positive for outward faces).
double signed_volume(const Eigen::Ref<const Points>& V, const Eigen::Ref<const Faces>& F);

// +1 for a mesh whose faces point outward (signed volume >= 0), -1 for an inward one.
int surface_orientation(const Eigen::Ref<const Points>& V, const Eigen::Ref<const Faces>& F);

// Signed area of the spherical triangle (a, b, c) on the unit sphere:
// 2 atan2(a.(b x c), 1 + a.b + b.c + c.a). Positive when counter-clockwise seen from outside.
double spherical_triangle_area(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                               const Eigen::Vector3d& c);

// The certificate every returned sphere map carries: no face flipped (orientation of its
// chord triangle disagreeing with `orient`, the surface's orientation) AND signed spherical
// areas (times orient) summing to 4 pi, to `tol` relative. A map with no flipped face can
// still cover the sphere k > 1 times (area sum 4 pi k): only both together prove a bijection.
struct SphereCertificate {
  bool bijective = false;
  Eigen::Index flipped = 0;  // faces with orient * orientation(a, b, c) <= 0
  double area_sum = 0;       // orient * sum of signed spherical areas (4 pi when bijective)
  double coverings() const { return area_sum / (4 * constants::kPi); }
};
SphereCertificate certify_sphere(const Eigen::Ref<const Points>& S, const Eigen::Ref<const Faces>& F,
                                 int orient = 1, double tol = 1e-8);

}  // namespace spharm
