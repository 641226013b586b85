#include "spharm/basis_pass.hpp"

#include <cmath>

namespace spharm {

SpherePoints::SpherePoints(const Eigen::Ref<const MatrixX3d>& S) {
  const Eigen::Index n = S.rows();
  z.resize(n);
  cphi.resize(n);
  sphi.resize(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double r = S.row(i).norm(), x = S(i, 0) / r, y = S(i, 1) / r;
    const double rho = std::hypot(x, y);
    z[i] = std::clamp(S(i, 2) / r, -1.0, 1.0);
    // At a pole the azimuth is arbitrary; phi = 0 matches atan2(0, 0).
    cphi[i] = rho > 0 ? x / rho : 1.0;
    sphi[i] = rho > 0 ? y / rho : 0.0;
  }
}

int num_threads() {
#ifdef _OPENMP
  return omp_get_max_threads();
#else
  return 1;
#endif
}

}  // namespace spharm
