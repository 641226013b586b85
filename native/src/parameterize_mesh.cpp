// Input validation (genus-0 triangulation) and the bijectivity certificate of a sphere map.
#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <vector>

#include "spharm/distortion.hpp"
#include "spharm/mesh_check.hpp"
#include "spharm/parameterize.hpp"

namespace spharm {

namespace {

constexpr double kPi = 3.14159265358979323846;

}  // namespace

void require_genus0(const Eigen::Ref<const Points>& V, const Eigen::Ref<const Faces>& F) {
  const MeshCheck c = check_mesh(V, F);
  // Faces of exactly zero area (not repeated indices) are fine here: the map floors their
  // surface areas. check_mesh names them last, after every topological defect.
  const bool zero_area_only = c.defect == MeshDefect::degenerate_faces && c.facts.repeated_index_faces == 0;
  if (c.defect != MeshDefect::none && !zero_area_only) throw std::invalid_argument(c.message);
}

Certificate certify_sphere_map(const Eigen::Ref<const Points>& V, const Eigen::Ref<const Faces>& F,
                               const Eigen::Ref<const Points>& S, double tol) {
  if (S.rows() != V.rows()) throw std::invalid_argument("the sphere map must have one point per vertex");
  if (F.rows() == 0 || F.minCoeff() < 0 || F.maxCoeff() >= V.rows())
    throw std::invalid_argument("face indices out of range");
  Certificate c;
  if (!S.allFinite()) {
    c.flipped = F.rows();
    return c;
  }
  const double orient = signed_volume(F, V) < 0 ? -1.0 : 1.0;
  double sum = 0;
  Eigen::Index flipped = 0;
#pragma omp parallel for reduction(+ : flipped) schedule(static)
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const Eigen::Vector3d a = S.row(F(f, 0)).normalized(), b = S.row(F(f, 1)).normalized(),
                          cc = S.row(F(f, 2)).normalized();
    // a.((b - a) x (c - a)) = det[a, b, c], without the cancellation of a.(b x c).
    if (!(orient * a.dot((b - a).cross(cc - a)) > 0)) ++flipped;  // NaN counts as folded
  }
  // The area sum is accumulated in face order, outside OpenMP, for identical answers.
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    sum += spherical_triangle_area(S.row(F(f, 0)).normalized(), S.row(F(f, 1)).normalized(),
                                   S.row(F(f, 2)).normalized());
  c.flipped = flipped;
  c.area_sum = orient * sum;
  c.bijective = flipped == 0 && std::abs(c.area_sum - 4 * kPi) <= tol * 4 * kPi;
  return c;
}

}  // namespace spharm
