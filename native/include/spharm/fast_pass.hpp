// Fast passes of the SPHARM basis: B c and B^T X through NUFFT-based spherical-harmonic
// transforms (ducc0's: a fast transform onto an oversampled equiangular grid, then
// interpolation to the points by an exponential-of-semicircle kernel), O(N + L^2 log L) per
// pass against the streaming passes' O(N L^2) (basis_pass.hpp). Each value is accurate to
// `epsilon` relative to the transform's norm.
//
// One FastPass is one plan for a point set: the transform's grid and kernel are chosen once,
// the points are kept in the grid's cell order (so interpolation walks the grid and the point
// arrays alike), and the three coordinates share one interpolation per pass.
//
// Built only where CMake found ducc0's sources (SPHARM_HAVE_DUCC0); elsewhere
// fast_pass_available() is false and constructing a FastPass throws.
#pragma once
#include <Eigen/Dense>
#include <memory>
#include <vector>

#include "spharm/basis_pass.hpp"

namespace spharm {

bool fast_pass_available();

class FastPass {
 public:
  // S: unit vectors (N x 3); coefficients of degree <= L; epsilon in [1e-14, 1e-1].
  FastPass(const SpherePoints& pts, int L, double epsilon);
  ~FastPass();
  FastPass(const FastPass&) = delete;
  FastPass& operator=(const FastPass&) = delete;
  MatrixX3d synthesize(const Packed& c) const;                  // B c
  Packed analyse(const Eigen::Ref<const MatrixX3d>& X) const;    // B^T X
  Packed normal_apply(const Packed& p) const;                   // B^T B p

 private:
  struct Plan;
  std::unique_ptr<Plan> plan_;
};

// T_g p = P_L(g f_p), the band-limited projection of the product with a weight function g, on
// a Gauss-Legendre grid exact for products up to total degree `exact_degree` (as SphereGrid,
// sphere_grid.hpp, with the same nodes) by ducc0's transforms: FFTs in azimuth and its
// vectorised, threaded Legendre sums, where SphereGrid sums densely on one thread.
class FastGrid {
 public:
  FastGrid(int L, int exact_degree);
  MatrixX3d points() const;  // the nodes' unit vectors, ring by ring (row r * n_lon + j)
  Packed weighted_projection(const Eigen::VectorXd& g, const Packed& p) const;  // g: one value a node

 private:
  int L_, n_lat_, n_lon_;
  std::vector<size_t> mstart_;
  std::vector<double> theta_;
};

}  // namespace spharm
