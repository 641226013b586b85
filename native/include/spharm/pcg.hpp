// Preconditioned conjugate gradients for A X = B with three right-hand sides (a surface's x,
// y, z), each column its own recurrence. The expansion's matrix-free CG (A = B^T B applied by
// a pass over the points) and lsf's refinement (A the explicit Gram matrix) both use it.
#pragma once
#include <Eigen/Dense>

#include "spharm/sh_basis.hpp"

namespace spharm {

struct PcgResult {
  MatrixX3d x;
  int iterations = 0;
  double relative_residual = 1;  // max over the columns of ||B - A X|| / ||B||
  bool converged = false;        // relative_residual <= tol
};

// apply(P) = A P and precondition(R) ~ A^-1 R, both (K x 3) -> (K x 3). Stops at `tol`, after
// max_iter steps, or when keep_going(iterations, relative_residual, x, r, rz), called after
// every step that has not converged with the iterate, its residual B - A X and the columns'
// r^T M r (M the preconditioner: where M ~ A^-1, the A-norm of the error), returns false. From a zero start a zero column of B stays zero.
// x0 is the starting guess (zero if empty).
template <class Apply, class Precondition, class KeepGoing>
PcgResult pcg(const MatrixX3d& b, Apply&& apply, Precondition&& precondition, double tol,
              int max_iter, KeepGoing&& keep_going, const MatrixX3d& x0 = MatrixX3d()) {
  using Row3 = Eigen::Array<double, 1, 3>;
  const Row3 bnorm = b.colwise().norm().array();
  const Row3 live = (bnorm > 0).cast<double>();  // zero columns: no division by 0 / 0
  auto ratio = [&](const Row3& num, const Row3& den) {
    return live * num / (den + (1 - live));
  };
  PcgResult out;
  out.x = x0.size() ? x0 : MatrixX3d::Zero(b.rows(), 3);
  MatrixX3d r = x0.size() ? MatrixX3d(b - apply(x0)) : b, z = precondition(r), p = z;
  Row3 rz = r.cwiseProduct(z).colwise().sum().array();
  auto rel = [&]() { return ratio(r.colwise().norm().array(), bnorm).maxCoeff(); };
  out.relative_residual = rel();
  while (out.relative_residual > tol && out.iterations < max_iter) {
    const MatrixX3d q = apply(p);
    const Row3 alpha = ratio(rz, p.cwiseProduct(q).colwise().sum().array());
    out.x += p * alpha.matrix().asDiagonal();
    r -= q * alpha.matrix().asDiagonal();
    ++out.iterations;
    out.relative_residual = rel();
    if (out.relative_residual <= tol) break;
    z = precondition(r);
    const Row3 rz_new = r.cwiseProduct(z).colwise().sum().array();
    if (!keep_going(out.iterations, out.relative_residual, out.x, r, rz_new)) break;
    p = z + p * ratio(rz_new, rz).matrix().asDiagonal();
    rz = rz_new;
  }
  out.converged = out.relative_residual <= tol;
  return out;
}

}  // namespace spharm
