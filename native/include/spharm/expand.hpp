// SPHARM expansion (paper section 3): least-squares coefficients of a surface v(theta, phi)
// sampled at vertices V with sphere positions S.
//
//   lsf  exact least squares through the normal equations (B^T B) a = B^T V, the Gram matrix
//        from the points' moments (gram.hpp: O(N L^2 + L^5), any sampling), a
//        single-precision Cholesky factor preconditioning CG in double. O(K^2) memory.
//   irf  the paper's iterative residual fitting: an exact fit of degrees 0..initial_degree,
//        then bands of `band` degrees each fitted to the residual of all before; sweeps
//        repeat (block Gauss-Seidel over degree bands, converging to lsf) until the residual
//        settles. One sweep is the paper's method as published.
//   cg   conjugate gradients on the normal equations, matrix-free: each iteration is one
//        streaming pass of the basis (B^T B p in one go). Converges to the lsf answer.
//   fast cg with each pass through NUFFT-based transforms (fast_pass.hpp, O(N + L^3) a pass
//        instead of O(N L^2)), the same preconditioner, stopped when the estimated excess of
//        the squared residual ||V - B a||^2 over its least-squares minimum is below
//        fast_excess of it (or at cg_tol). Only in builds with ducc0 (fast_pass_available()).
//   auto the fastest of these that reaches the lsf answer: first fast (where built) while the
//        iterations its observed rate projects cost less than the exact methods; then lsf
//        where it costs less than 7 cg passes, else cg while the passes its observed rate
//        projects cost less than lsf, handing over to lsf when the sampling is uneven (and
//        the Gram matrix fits in memory).
//
// Coefficients come out in the real orthonormal basis of sh_basis.hpp; real_to_complex()
// gives the complex ones of the public API.
#pragma once
#include <Eigen/Dense>
#include <array>
#include <string>

#include "spharm/progress.hpp"
#include "spharm/sh_basis.hpp"

namespace spharm {

enum class ExpandMethod { Auto, Lsf, Irf, Cg, Fast };
// Every method, in menu order (the binding exports their names).
inline constexpr std::array<ExpandMethod, 5> kExpandMethods{ExpandMethod::Auto, ExpandMethod::Lsf, ExpandMethod::Irf,
                                                            ExpandMethod::Cg, ExpandMethod::Fast};

struct ExpandOptions {
  ExpandMethod method = ExpandMethod::Auto;
  // irf: degrees fitted first, degrees per band, sweeps over all bands.
  int irf_initial_degree = 10;
  int irf_band = 5;
  int irf_passes = 200;  // at most; sweeps stop once the residual settles (irf_tol)
  double irf_tol = 1e-3;  // stop when a sweep lowers ||residual|| by less than this fraction
  // cg, and lsf's refinement: stop when ||B^T(V - B a)|| <= tol ||B^T V|| per coordinate (cg: or
  // after max_iter passes).
  double cg_tol = 1e-11;
  int cg_max_iter = 300;
  // fast: the transforms' relative accuracy, and the stop: estimated excess of the squared
  // residual over the least-squares optimum at most this fraction of it (auto takes fast only
  // so; a tenth of the 1e-6 the estimate is held to, as it is exact only up to the
  // preconditioner's quality).
  double fast_eps = 1e-10;
  double fast_excess = 1e-7;
  // lsf refuses when its Gram matrix and factor (12 (L+1)^4 bytes) exceed this.
  double max_gram_bytes = 4e9;

  // Throws std::invalid_argument naming the first option out of range (NaN included).
  void validate() const;
};

struct ExpandResult {
  MatrixX3d coeffs;             // real basis, ((L+1)^2, 3)
  ExpandMethod method_used = ExpandMethod::Lsf;
  int iterations = 0;           // cg or fast iterations, irf sweeps, or lsf refinement steps
  double relative_residual = 0; // max over x, y, z of ||B^T r|| / ||B^T V||
  // lsf only: 0 for the exact least-squares answer; > 0 where the sampling's Gram matrix was
  // too ill-conditioned for it (density drops on thin parts of a map), the weight mu
  // (relative to the Gram matrix's mean diagonal) of the Laplace-Beltrami penalty
  // mu sum l(l+1)/(L(L+1)) a_lm^2 of the stable regularised answer returned (gram.hpp).
  double regularization = 0;
};

// Throws std::invalid_argument for unusable inputs (shapes, L < 0, fewer points than
// coefficients, non-unit sphere points); Cancelled if progress asks to stop.
ExpandResult expand(const Eigen::Ref<const MatrixX3d>& V, const Eigen::Ref<const MatrixX3d>& S,
                    int L, const ExpandOptions& options = {}, const Progress& progress = {});

ExpandMethod parse_expand_method(const std::string& name);
std::string to_string(ExpandMethod m);

}  // namespace spharm
