#include "spharm/reconstruct.hpp"

#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

#include "spharm/basis_pass.hpp"

namespace spharm {

MatrixX3d reconstruct_real(const Eigen::Ref<const MatrixX3d>& a,
                           const Eigen::Ref<const MatrixX3d>& S, int degree,
                           const Progress& progress) {
  const int L = degree_of_rows(a.rows());
  if (L < 0)
    throw std::invalid_argument("C must have (L+1)^2 rows, got " + std::to_string(a.rows()));
  if (degree < 0) degree = L;
  if (degree > L) {
    std::ostringstream os;
    os << "reconstruction degree " << degree << " exceeds the expansion degree " << L;
    throw std::invalid_argument(os.str());
  }
  if (!S.allFinite()) throw std::invalid_argument("sphere points contain NaN or Inf");
  if (!a.allFinite()) throw std::invalid_argument("coefficients contain NaN or Inf");
  for (Eigen::Index i = 0; i < S.rows(); ++i)
    if (!(S.row(i).norm() > 0)) throw std::invalid_argument("sphere points must be non-zero vectors");
  const SpherePoints pts(S);
  const LegendreTable table(degree);
  return synthesize(pts, table, pack(a.topRows(num_coeffs(degree)), degree), progress);
}

ReconstructionError reconstruction_error(const Eigen::Ref<const MatrixX3d>& V,
                                         const Eigen::Ref<const MatrixX3d>& R) {
  if (V.rows() != R.rows() || V.rows() == 0)
    throw std::invalid_argument("original and reconstructed points must be non-empty and correspond one to one");
  if (!V.allFinite() || !R.allFinite()) throw std::invalid_argument("points contain NaN or Inf");
  const Eigen::RowVector3d lo = V.colwise().minCoeff(), hi = V.colwise().maxCoeff();
  const double side = (hi - lo).maxCoeff();
  if (!std::isfinite(side))
    throw std::invalid_argument("V's bounding box overflows (coordinates near 1e308): scale V and R down");
  if (!(side > 0))
    throw std::invalid_argument("V has a zero-size bounding box (all its points coincide): the errors "
                                "are relative to its longest side, so V needs at least two distinct points");
  // Translation cancels in the difference; only the scale matters.
  const Eigen::VectorXd d = (V - R).rowwise().norm() / side;
  ReconstructionError e;
  e.max = d.maxCoeff();
  e.rms = std::sqrt(d.squaredNorm() / double(d.size()));
  return e;
}

double compression_ratio(Eigen::Index n_vertices, int L) {
  if (L < 0 || n_vertices < 0) throw std::invalid_argument("need n_vertices >= 0 and L >= 0");
  return double(n_vertices) * 3.0 / (double(num_coeffs(L)) * 2.0 * 3.0);
}

}  // namespace spharm
