// The Gram matrix G = B^T B of least-squares SPHARM fitting (paper section 3, eq. 4's normal
// equations), exact, from the sample's moments instead of a sum over the points, and the
// solve of the normal equations.
//
// Entry (u, v) of G is the sum over points of u(s_i) v(s_i), i.e. the integral of u v
// against the point measure. u v has degree <= 2L, so the point measure may be replaced by
// its projection rho onto degrees <= 2L (its moments: one analysis pass at degree 2L), and
// u v rho (degree <= 4L) is integrated exactly on 2L + 1 Gauss-Legendre rings, the azimuth
// analytically from rho's Fourier modes. Every block of G (orders m, m') is then a small
// GEMM over rings: O(N L^2) for the moments plus O(L^5) for G, instead of O(N L^4) for the
// accumulation of B^T B (L = 85, 134K points: seconds instead of minutes), and the same
// matrix for any sampling, however uneven.
//
// Layout ("gram order"): the real basis of sh_basis.hpp in blocks by order m, every cos
// block (m = 0..L, at packed_offset(L, m)) before every sin block (m = 1..L); inside a block
// the degrees with l - m even first, then the odd ones (their parities under z -> -z let
// the integrals use only the rings with z >= 0).
#pragma once
#include <Eigen/Dense>

#include "spharm/basis_pass.hpp"
#include "spharm/pcg.hpp"
#include "spharm/progress.hpp"

namespace spharm {

// The ((L+1)^2)^2 symmetric matrix in gram order, its lower triangle only (the upper is left
// unset: every use reads the lower). Progress covers the moment pass.
Eigen::MatrixXd gram_matrix(const SpherePoints& pts, int L, const Progress& progress = {});
// The same, and B^T X (analyse's result at degree L) into btx from the same pass.
Eigen::MatrixXd gram_matrix(const SpherePoints& pts, int L, const Eigen::Ref<const MatrixX3d>& X, Packed& btx,
                            const Progress& progress = {});

// Both solves read only the lower triangle of G.
// Solves G x = b for a symmetric positive definite G (overwritten) by Cholesky in place;
// throws std::invalid_argument (rank-deficient sampling) if G is not.
MatrixX3d solve_spd(Eigen::MatrixXd& G, const Eigen::Ref<const MatrixX3d>& b);

// The least-squares coefficients from the normal equations G x = b, to relative residual `tol`
// per column, with one single-precision Cholesky factor of G + mu D (D the Laplace-Beltrami
// eigenvalues l(l+1)/(L(L+1)) on the diagonal, mu = 1e-6 of G's mean diagonal) as the
// preconditioner of CG in double:
// - exact (regularization 0) where CG on G itself converges with it, which it does in a few
//   steps wherever G's eigenvalues lie well above mu;
// - else (a map whose point density drops on thin parts, or nearly as many points as
//   coefficients) the Tikhonov solution of (G + mu D) x = b, by CG with the same factor;
//   larger weights (10 mu, 100 mu) are taken while the fit's residual ||V - B x||^2 (from
//   vtv = V^T V per column, b and G) stays within 0.1% of the first's, judged by CG with
//   that factor again (a new factor only where its iterate cannot decide). Only where the
//   factor is unsound at mu is it refactored at 10 mu (up to 1e-3).
// "Too ill-conditioned" means for a single-precision factor: where a double one would still
// do, the answer is the regularised one, whose surface between the points is the steadier.
// Throws std::invalid_argument (rank-deficient sampling) when no weight solves.
struct LeastSquares {
  PcgResult solve;
  double regularization = 0;  // mu / mean diag(G); 0 for the exact answer
};
LeastSquares solve_least_squares(const Eigen::MatrixXd& G, const MatrixX3d& b, const Eigen::Array3d& vtv,
                                 int L, double tol);

// Packed coefficients (basis_pass.hpp) to gram order ((L+1)^2 x 3) and back.
MatrixX3d to_gram_order(const Packed& p, int L);
Packed from_gram_order(const Eigen::Ref<const MatrixX3d>& x, int L);

}  // namespace spharm
