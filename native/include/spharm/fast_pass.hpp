// Fast passes of the SPHARM basis: B c and B^T X through NUFFT-based spherical-harmonic
// transforms (ducc0's synthesis_general and its adjoint: a fast transform onto an
// oversampled equiangular grid, then interpolation to the points by an exponential-of-
// semicircle kernel), O(N + L^2 log L) per pass against the streaming passes' O(N L^2)
// (basis_pass.hpp). Each value is accurate to `epsilon` relative to the transform's norm.
//
// Built only where CMake found ducc0's sources (SPHARM_HAVE_DUCC0); elsewhere
// fast_pass_available() is false and constructing a FastPass throws.
#pragma once
#include <Eigen/Dense>
#include <vector>

#include "spharm/basis_pass.hpp"

namespace spharm {

bool fast_pass_available();

class FastPass {
 public:
  // S: unit vectors (N x 3); coefficients of degree <= L; epsilon in [1e-14, 1e-1].
  FastPass(const SpherePoints& pts, int L, double epsilon);
  MatrixX3d synthesize(const Packed& c) const;                  // B c
  Packed analyse(const Eigen::Ref<const MatrixX3d>& X) const;    // B^T X
  Packed normal_apply(const Packed& p) const { return analyse(synthesize(p)); }

 private:
  int L_;
  double epsilon_;
  std::vector<double> loc_;  // (theta, phi) per point, interleaved
};

}  // namespace spharm
