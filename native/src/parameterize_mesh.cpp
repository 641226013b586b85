// Input validation (genus-0 triangulation) and the bijectivity certificate of a sphere map.
#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <vector>

#include "spharm/distortion.hpp"
#include "spharm/mesh_check.hpp"
#include "spharm/orientation.hpp"
#include "spharm/parameterize.hpp"

namespace spharm {

void require_genus0(const Eigen::Ref<const Points>& V, const Eigen::Ref<const Faces>& F) {
  // The one validity rule: whatever check_mesh names (zero-area faces included) is refused,
  // so the C++ API and Python's check_mesh accept exactly the same meshes.
  const MeshCheck c = check_mesh(V, F);
  if (c.defect != MeshDefect::none) throw MeshError(c);
}

Certificate certify_sphere_map(const Eigen::Ref<const Points>& V, const Eigen::Ref<const Faces>& F,
                               const Eigen::Ref<const Points>& S, double tol) {
  if (S.rows() != V.rows()) throw std::invalid_argument("the sphere map must have one point per vertex");
  if (F.rows() == 0 || F.minCoeff() < 0 || F.maxCoeff() >= V.rows())
    throw std::invalid_argument("face indices out of range");
  // The shared predicate and certificate (orientation.hpp), oriented like the surface.
  const SphereCertificate sc = certify_sphere(S.rowwise().normalized(), F, surface_orientation(V, F), tol);
  Certificate c;
  c.bijective = sc.bijective;
  c.flipped = sc.flipped;
  c.area_sum = sc.area_sum;
  return c;
}

}  // namespace spharm
