#include "spharm/gram.hpp"

#include <cmath>
#include <stdexcept>

#include "spharm/sphere_grid.hpp"

namespace spharm {

namespace {
constexpr double kPi = 3.14159265358979323846;

#ifdef SPHARM_HAVE_LAPACK
// LAPACK's Cholesky (OpenBLAS's is multithreaded and ~1.6x faster than Eigen's on one core).
extern "C" void spotrf_(const char* uplo, const int* n, float* a, const int* lda, int* info);
extern "C" void dpotrf_(const char* uplo, const int* n, double* a, const int* lda, int* info);
inline int potrf(int n, float* a) {
  int info = 0;
  spotrf_("L", &n, a, &n, &info);
  return info;
}
inline int potrf(int n, double* a) {
  int info = 0;
  dpotrf_("L", &n, a, &n, &info);
  return info;
}
#endif

// Lower Cholesky factor of A in place; false if A is not (numerically) positive definite.
template <class Scalar>
bool cholesky_in_place(Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>& A) {
#ifdef SPHARM_HAVE_LAPACK
  return potrf(int(A.rows()), A.data()) == 0;
#else
  Eigen::LLT<Eigen::Ref<Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>>, Eigen::Lower> llt(A);
  return llt.info() == Eigen::Success;
#endif
}

// x = (F F^T)^{-1} b with F the lower factor in A.
template <class Scalar, class Rhs>
Rhs cholesky_solve(const Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>& A, Rhs x) {
  A.template triangularView<Eigen::Lower>().solveInPlace(x);
  A.template triangularView<Eigen::Lower>().transpose().solveInPlace(x);
  return x;
}

// Row of (l, m, sin) in gram order, m >= 1.
inline Eigen::Index sin_row(int L, int m, int l) {
  return num_packed(L) - (L + 1) + packed_offset(L, m) + (l - m);
}
}  // namespace

Eigen::MatrixXd gram_matrix(const SpherePoints& pts, int L, const Progress& progress) {
  const int D = 2 * L;
  const LegendreTable tD(D), tL(L);
  // Moments of the point measure: coefficients of rho in the real basis up to degree 2L
  // (column 0 cos parts, column 1 sin parts).
  const Eigen::Matrix<double, Eigen::Dynamic, 2> mom = moments(pts, tD, progress);

  // 2L + 1 Gauss rings integrate u v rho exactly: in z it is (1 - z^2)^(even power) times a
  // polynomial, of total degree <= 4L.
  const int n = D + 1;
  Eigen::VectorXd z, w;
  gauss_legendre(n, z, w);
  const Eigen::VectorXd st = (1 - z.array().square()).sqrt();  // Gauss nodes avoid the poles
  Eigen::MatrixXd PD(n, num_packed(D)), P(n, num_packed(L));
  legendre_block(tD, z.data(), st.data(), n, PD.data(), n);
  legendre_block(tL, z.data(), st.data(), n, P.data(), n);

  // Azimuthal integrals of rho on each ring, times the ring weight:
  // C(r, k) = w_r int rho cos(k phi) dphi, S(r, k) = w_r int rho sin(k phi) dphi, k = 0..2L.
  Eigen::MatrixXd C(n, D + 1), S(n, D + 1);
  for (int k = 0; k <= D; ++k) {
    const Eigen::Index o = packed_offset(D, k), nl = D - k + 1;
    const auto Pk = PD.middleCols(o, nl);
    const double f = k == 0 ? 2 * kPi : kPi * std::sqrt(2.0);  // u_k0 = Pbar; u_km = sqrt2 Pbar cos
    C.col(k) = f * w.cwiseProduct(Pk * mom.col(0).segment(o, nl));
    S.col(k) = f * w.cwiseProduct(Pk * mom.col(1).segment(o, nl));
  }
  S.col(0).setZero();

  // Block (m, m'), m >= m': with a = m - m', b = m + m' the azimuthal products are
  //   cos m cos m' = (cos a + cos b) / 2,  sin m sin m' = (cos a - cos b) / 2,
  //   sin m cos m' = (sin b + sin a) / 2,  cos m sin m' = (sin b - sin a) / 2,
  // so each block is Pm^T [C_a Pm', C_b Pm', S_a Pm', S_b Pm'] (one GEMM over the rings).
  const Eigen::Index K = num_coeffs(L);
  Eigen::MatrixXd G(K, K);
  const double s2 = std::sqrt(2.0);
#pragma omp parallel for schedule(dynamic, 1) num_threads(num_threads())
  for (int m = 0; m <= L; ++m) {
    const Eigen::Index om = packed_offset(L, m), nm = L - m + 1;
    const auto Pm = P.middleCols(om, nm);
    const double fm = m == 0 ? 1.0 : s2;
    Eigen::MatrixXd R, X;
    for (int q = 0; q <= m; ++q) {
      const Eigen::Index oq = packed_offset(L, q), nq = L - q + 1;
      const auto Pq = P.middleCols(oq, nq);
      const double fq = q == 0 ? 1.0 : s2;
      R.resize(n, 4 * nq);
      R.middleCols(0, nq) = C.col(m - q).asDiagonal() * Pq;
      R.middleCols(nq, nq) = C.col(m + q).asDiagonal() * Pq;
      R.middleCols(2 * nq, nq) = S.col(m - q).asDiagonal() * Pq;
      R.middleCols(3 * nq, nq) = S.col(m + q).asDiagonal() * Pq;
      X.noalias() = Pm.transpose() * R;
      const auto Ca = X.middleCols(0, nq), Cb = X.middleCols(nq, nq);
      const auto Sa = X.middleCols(2 * nq, nq), Sb = X.middleCols(3 * nq, nq);
      auto put = [&](Eigen::Index r0, Eigen::Index c0, const Eigen::MatrixXd& B) {
        G.block(r0, c0, B.rows(), B.cols()) = B;
        G.block(c0, r0, B.cols(), B.rows()) = B.transpose();
      };
      put(om, oq, 0.5 * fm * fq * (Ca + Cb));
      if (m > 0) put(sin_row(L, m, m), oq, 0.5 * s2 * fq * (Sb + Sa));
      if (q > 0) put(om, sin_row(L, q, q), 0.5 * fm * s2 * (Sb - Sa));
      if (m > 0 && q > 0) put(sin_row(L, m, m), sin_row(L, q, q), Ca - Cb);
    }
  }
  return G;
}

MatrixX3d solve_spd(Eigen::MatrixXd& G, const Eigen::Ref<const MatrixX3d>& b) {
  if (!cholesky_in_place(G))
    throw std::invalid_argument(
        "the sphere points do not determine the expansion (rank-deficient sampling: points "
        "coincide or cluster); lower the degree or fix the spherical map");
  return cholesky_solve(G, MatrixX3d(b));
}

NormalSolution solve_normal(Eigen::MatrixXd& G, const MatrixX3d& b, double tol) {
  NormalSolution out;
  {
    Eigen::MatrixXf F = G.cast<float>();
    if (cholesky_in_place(F)) {
      auto precondition = [&](const MatrixX3d& r) -> MatrixX3d {
        return cholesky_solve(F, Eigen::Matrix<float, Eigen::Dynamic, 3>(r.cast<float>())).template cast<double>();
      };
      using Row3 = Eigen::Array<double, 1, 3>;
      const Row3 bnorm = b.colwise().norm().array().max(1e-300);
      MatrixX3d x = MatrixX3d::Zero(b.rows(), 3), r = b, z = precondition(r), p = z;
      Row3 rz = r.cwiseProduct(z).colwise().sum().array();
      for (int it = 1; it <= 30; ++it) {
        const MatrixX3d q = G * p;
        const Row3 alpha = rz / p.cwiseProduct(q).colwise().sum().array();
        x += p * alpha.matrix().asDiagonal();
        r -= q * alpha.matrix().asDiagonal();
        const double rel = (r.colwise().norm().array() / bnorm).maxCoeff();
        if (rel <= tol) {
          out.x = x;
          out.iterations = it;
          out.relative_residual = rel;
          return out;
        }
        z = precondition(r);
        const Row3 rz_new = r.cwiseProduct(z).colwise().sum().array();
        p = z + p * (rz_new / rz).matrix().asDiagonal();
        rz = rz_new;
      }
    }
  }
  out.x = solve_spd(G, b);
  return out;
}

MatrixX3d to_gram_order(const Packed& p, int L) {
  MatrixX3d x(num_coeffs(L), 3);
  const Eigen::Index np = num_packed(L);
  x.topRows(np) = p.leftCols<3>();
  x.bottomRows(np - (L + 1)) = p.bottomRightCorner(np - (L + 1), 3);  // m = 0 rows have no sin
  return x;
}

Packed from_gram_order(const Eigen::Ref<const MatrixX3d>& x, int L) {
  const Eigen::Index np = num_packed(L);
  Packed p = Packed::Zero(np, 6);
  p.leftCols<3>() = x.topRows(np);
  p.bottomRightCorner(np - (L + 1), 3) = x.bottomRows(np - (L + 1));
  return p;
}

}  // namespace spharm
