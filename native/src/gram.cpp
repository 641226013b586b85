#include "spharm/gram.hpp"

#include <array>
#include <cmath>
#include <stdexcept>
#include <type_traits>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "spharm/sphere_grid.hpp"

namespace spharm {

namespace {
using constants::kPi;

#ifdef SPHARM_HAVE_LAPACK
// LAPACK's Cholesky (OpenBLAS's is multithreaded and ~1.6x faster than Eigen's on one core).
extern "C" void spotrf_(const char* uplo, const int* n, float* a, const int* lda, int* info);
extern "C" void dpotrf_(const char* uplo, const int* n, double* a, const int* lda, int* info);
extern "C" void spotrs_(const char* uplo, const int* n, const int* nrhs, const float* a, const int* lda,
                        float* b, const int* ldb, int* info);
extern "C" void dpotrs_(const char* uplo, const int* n, const int* nrhs, const double* a, const int* lda,
                        double* b, const int* ldb, int* info);
template <class Scalar>
int potrf(int n, Scalar* a) {
  int info = 0;
  if constexpr (std::is_same_v<Scalar, float>) spotrf_("L", &n, a, &n, &info);
  else dpotrf_("L", &n, a, &n, &info);
  return info;
}
template <class Scalar>
void potrs(int n, int nrhs, const Scalar* a, Scalar* b) {
  int info = 0;
  if constexpr (std::is_same_v<Scalar, float>) spotrs_("L", &n, &nrhs, a, &n, b, &n, &info);
  else dpotrs_("L", &n, &nrhs, a, &n, b, &n, &info);
}
#endif

// G x for the symmetric G stored in its lower triangle, each column read once for all three
// right-hand sides (memory bound; BLAS's dsymm packs the matrix first, which for 3 columns
// costs more than the product, see bench/results/expand_regularised.md). Columns are split into equal shares of the triangle, one per
// thread, each with its own accumulator.
MatrixX3d symmetric_product(const Eigen::MatrixXd& G, const MatrixX3d& x) {
  const Eigen::Index K = G.rows();
  const int nt = int(std::min<Eigen::Index>(num_threads(), std::max<Eigen::Index>(1, K / 256)));
  std::vector<MatrixX3d> acc(nt);
#pragma omp parallel num_threads(nt)
  {
    int t = 0;
#ifdef _OPENMP
    t = omp_get_thread_num();
#endif
    // Column j holds K - j entries; share t covers the columns where the area before them
    // passes t / nt of the triangle's.
    auto split = [&](int s) {
      const double f = double(s) / nt;
      return Eigen::Index(std::round(double(K) * (1 - std::sqrt(1 - f))));
    };
    MatrixX3d& y = acc[t];
    y = MatrixX3d::Zero(K, 3);
    const double *x0 = x.col(0).data(), *x1 = x.col(1).data(), *x2 = x.col(2).data();
    double *y0 = y.col(0).data(), *y1 = y.col(1).data(), *y2 = y.col(2).data();
    for (Eigen::Index j = split(t), j1 = split(t + 1); j < j1; ++j) {
      const double* g = G.col(j).data();
      const double a0 = x0[j], a1 = x1[j], a2 = x2[j];
      double s0 = g[j] * a0, s1 = g[j] * a1, s2 = g[j] * a2;
#pragma omp simd reduction(+ : s0, s1, s2)
      for (Eigen::Index i = j + 1; i < K; ++i) {
        s0 += g[i] * x0[i];
        s1 += g[i] * x1[i];
        s2 += g[i] * x2[i];
        y0[i] += g[i] * a0;
        y1[i] += g[i] * a1;
        y2[i] += g[i] * a2;
      }
      y0[j] += s0;
      y1[j] += s1;
      y2[j] += s2;
    }
  }
  return reduce(acc);
}

// x = (F F^T)^{-1} r for the lower single-precision factor F, the unknowns in double: forward
// then back substitution by columns, each column of F read once per sweep (memory bound, as
// above: LAPACK's spotrs goes through the packing of strsm).
MatrixX3d single_factor_solve(const Eigen::MatrixXf& F, MatrixX3d x) {
  const Eigen::Index K = F.rows();
  double *x0 = x.col(0).data(), *x1 = x.col(1).data(), *x2 = x.col(2).data();
  for (Eigen::Index j = 0; j < K; ++j) {  // F y = r
    const float* f = F.col(j).data();
    const double d = 1.0 / f[j], a0 = x0[j] *= d, a1 = x1[j] *= d, a2 = x2[j] *= d;
#pragma omp simd
    for (Eigen::Index i = j + 1; i < K; ++i) {
      const double fi = f[i];
      x0[i] -= fi * a0;
      x1[i] -= fi * a1;
      x2[i] -= fi * a2;
    }
  }
  for (Eigen::Index j = K - 1; j >= 0; --j) {  // F^T x = y
    const float* f = F.col(j).data();
    double s0 = 0, s1 = 0, s2 = 0;
#pragma omp simd reduction(+ : s0, s1, s2)
    for (Eigen::Index i = j + 1; i < K; ++i) {
      const double fi = f[i];
      s0 += fi * x0[i];
      s1 += fi * x1[i];
      s2 += fi * x2[i];
    }
    const double d = 1.0 / f[j];
    x0[j] = (x0[j] - s0) * d;
    x1[j] = (x1[j] - s1) * d;
    x2[j] = (x2[j] - s2) * d;
  }
  return x;
}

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
#ifdef SPHARM_HAVE_LAPACK
  potrs(int(A.rows()), int(x.cols()), A.data(), x.data());
#else
  A.template triangularView<Eigen::Lower>().solveInPlace(x);
  A.template triangularView<Eigen::Lower>().transpose().solveInPlace(x);
#endif
  return x;
}

// Gram order: the (m, cos) block at packed_offset(L, m), the (m, sin) block after all cos
// blocks; inside a block the degrees with l - m even first, then the odd ones (the two
// parities of P_lm under z -> -z, which halve the rings needed below).
inline Eigen::Index cos_base(int L, int m) { return packed_offset(L, m); }
inline Eigen::Index sin_base(int L, int m) { return num_packed(L) - (L + 1) + packed_offset(L, m); }
inline Eigen::Index n_even(int L, int m) { return (L - m) / 2 + 1; }
inline Eigen::Index local(int L, int m, int l) {
  const int d = l - m;
  return d % 2 == 0 ? d / 2 : n_even(L, m) + d / 2;
}
}  // namespace

namespace {
// G from the moments of the point measure: coefficients of rho in the real basis up to
// degree 2L (column 0 cos parts, column 1 sin parts).
Eigen::MatrixXd gram_from_moments(const Eigen::Matrix<double, Eigen::Dynamic, 2>& mom, int L) {
  const int D = 2 * L;
  const LegendreTable tD(D), tL(L);

  // 2L + 1 Gauss rings integrate u v rho exactly: in z it is (1 - z^2)^(even power) times a
  // polynomial, of total degree <= 4L. The rings are symmetric about the equator and
  // Pbar_lm(-z) = (-1)^(l-m) Pbar_lm(z), so each product is summed over the h = L + 1 rings
  // with z >= 0 against rho(z) + rho(-z) (equal parities) or rho(z) - rho(-z) (unequal);
  // the equator ring, its own mirror, counts half.
  const int n = D + 1, h = L + 1;
  Eigen::VectorXd zn, wn;
  gauss_legendre(n, zn, wn);
  Eigen::VectorXd z(h), w(h);
  for (int j = 0; j < h; ++j) {  // exact mirror pairs: the parities are then exact too
    z[j] = j == 0 ? 0.0 : 0.5 * (zn[L + j] - zn[L - j]);
    w[j] = (j == 0 ? 0.5 : 1.0) * 0.5 * (wn[L + j] + wn[L - j]);
  }
  const Eigen::VectorXd st = (1 - z.array().square()).sqrt();  // Gauss nodes avoid the poles
  Eigen::MatrixXd PD(h, num_packed(D)), P(h, num_packed(L));
  legendre_block(tD, z.data(), st.data(), h, PD.data(), h);
  legendre_block(tL, z.data(), st.data(), h, P.data(), h);

  // Azimuthal integrals of rho on each ring, times the ring weight, folded over the mirror:
  // C[s](r, k) = w_r int (rho(z_r) + s rho(-z_r)) cos(k phi) dphi, S[s] likewise with sin,
  // s = + (index 0) or - (index 1), k = 0..2L.
  Eigen::MatrixXd C[2], S[2];
  for (int s = 0; s < 2; ++s) C[s] = S[s] = Eigen::MatrixXd::Zero(h, D + 1);
  for (int k = 0; k <= D; ++k) {
    const double f = 2 * (k == 0 ? 2 * kPi : kPi * std::sqrt(2.0));  // u_k0 = Pbar; u_km = sqrt2 Pbar cos
    for (int l = k; l <= D; ++l) {
      const Eigen::Index c = packed_offset(D, k) + (l - k);
      const int s = (l - k) % 2;
      C[s].col(k) += mom(c, 0) * PD.col(c);
      S[s].col(k) += mom(c, 1) * PD.col(c);
    }
    for (int s = 0; s < 2; ++s) {
      C[s].col(k) = f * w.cwiseProduct(C[s].col(k));
      S[s].col(k) = f * w.cwiseProduct(S[s].col(k));
    }
  }
  for (int s = 0; s < 2; ++s) S[s].col(0).setZero();

  // Legendre columns of each order split by parity: Q[m][0] l - m even, Q[m][1] odd.
  std::vector<std::array<Eigen::MatrixXd, 2>> Q(L + 1);
  for (int m = 0; m <= L; ++m) {
    const Eigen::Index ne = n_even(L, m), nm = L - m + 1;
    Q[m][0].resize(h, ne);
    Q[m][1].resize(h, nm - ne);
    for (int l = m; l <= L; ++l) Q[m][(l - m) % 2].col(local(L, m, l) - ((l - m) % 2 ? ne : 0)) = P.col(packed_offset(L, m) + (l - m));
  }

  // Block (m, m'), m >= m': with a = m - m', b = m + m' the azimuthal products are
  //   cos m cos m' = (cos a + cos b) / 2,  sin m sin m' = (cos a - cos b) / 2,
  //   sin m cos m' = (sin b + sin a) / 2,  cos m sin m' = (sin b - sin a) / 2,
  // so each parity sub-block is Qm^T [C_a Qm', C_b Qm', S_a Qm', S_b Qm'] (one GEMM).
  const Eigen::Index K = num_coeffs(L);
  Eigen::MatrixXd G(K, K);
  const double s2 = std::sqrt(2.0);
#pragma omp parallel for schedule(dynamic, 1) num_threads(num_threads())
  for (int m = 0; m <= L; ++m) {
    const double fm = m == 0 ? 1.0 : s2;
    Eigen::MatrixXd R, X;
    for (int q = 0; q <= m; ++q) {
      const double fq = q == 0 ? 1.0 : s2;
      for (int pr = 0; pr < 2; ++pr)
        for (int pc = 0; pc < 2; ++pc) {
          const Eigen::MatrixXd &Qm = Q[m][pr], &Qq = Q[q][pc];
          const Eigen::Index nr = Qm.cols(), nc = Qq.cols();
          if (nr == 0 || nc == 0) continue;
          const int s = pr == pc ? 0 : 1;
          R.resize(h, 4 * nc);
          R.middleCols(0, nc) = C[s].col(m - q).asDiagonal() * Qq;
          R.middleCols(nc, nc) = C[s].col(m + q).asDiagonal() * Qq;
          R.middleCols(2 * nc, nc) = S[s].col(m - q).asDiagonal() * Qq;
          R.middleCols(3 * nc, nc) = S[s].col(m + q).asDiagonal() * Qq;
          X.noalias() = Qm.transpose() * R;
          const auto Ca = X.middleCols(0, nc), Cb = X.middleCols(nc, nc);
          const auto Sa = X.middleCols(2 * nc, nc), Sb = X.middleCols(3 * nc, nc);
          const Eigen::Index ro = pr ? n_even(L, m) : 0, co = pc ? n_even(L, q) : 0;
          // Only the lower triangle is stored: blocks above the diagonal go in transposed.
          // Diagonal blocks (m = m', same trig part) are symmetric, written whole.
          auto put = [&](Eigen::Index r0, Eigen::Index c0, const Eigen::MatrixXd& B) {
            if (r0 >= c0)
              G.block(r0 + ro, c0 + co, nr, nc) = B;
            else
              G.block(c0 + co, r0 + ro, nc, nr) = B.transpose();
          };
          put(cos_base(L, m), cos_base(L, q), 0.5 * fm * fq * (Ca + Cb));
          if (m > 0) put(sin_base(L, m), cos_base(L, q), 0.5 * s2 * fq * (Sb + Sa));
          if (q > 0) put(cos_base(L, m), sin_base(L, q), 0.5 * fm * s2 * (Sb - Sa));
          if (m > 0 && q > 0) put(sin_base(L, m), sin_base(L, q), Ca - Cb);
        }
    }
  }
  return G;
}
}  // namespace

Eigen::MatrixXd gram_matrix(const SpherePoints& pts, int L, const Progress& progress) {
  return gram_from_moments(moments(pts, LegendreTable(2 * L), progress), L);
}

Eigen::MatrixXd gram_matrix(const SpherePoints& pts, int L, const Eigen::Ref<const MatrixX3d>& X, Packed& btx,
                            const Progress& progress) {
  return gram_from_moments(moments(pts, LegendreTable(2 * L), X, L, btx, progress), L);
}

namespace {
// A single-precision Cholesky factor of G + diag(shift): half the work of a double one, and
// sound as a preconditioner while that matrix's condition stays well inside 1 / eps_float.
class SingleFactor {
 public:
  bool factor(const Eigen::MatrixXd& G, const Eigen::VectorXd& shift) {
    const Eigen::Index K = G.rows();
    F_.resize(K, K);
#pragma omp parallel for schedule(dynamic, 64) num_threads(num_threads())
    for (Eigen::Index j = 0; j < K; ++j) {
      F_.col(j).tail(K - j) = G.col(j).tail(K - j).cast<float>();
      F_(j, j) = float(G(j, j) + shift[j]);
    }
    return cholesky_in_place(F_);
  }
  MatrixX3d solve(const MatrixX3d& r) const {
    return single_factor_solve(F_, r);
  }

 private:
  Eigen::MatrixXf F_;
};

// CG in double on (G + diag(shift)) x = b preconditioned by F, from x0, at most max_iter
// steps. A sound factor gains digits by the handful each step; slower than a factor 2 a step
// (after the first 3) means the matrix is too ill-conditioned for it, and CG stops.
PcgResult refine(const Eigen::MatrixXd& G, const Eigen::VectorXd& shift, const SingleFactor& F,
                 const MatrixX3d& b, double tol, int max_iter, const MatrixX3d& x0 = MatrixX3d()) {
  double last = 1;
  return pcg(
      b, [&](const MatrixX3d& p) -> MatrixX3d { return symmetric_product(G, p) + shift.asDiagonal() * p; },
      [&](const MatrixX3d& r) { return F.solve(r); }, tol, max_iter,
      [&](int it, double rel, const auto&...) {
        const bool gaining = it < 3 || rel <= 0.5 * last;
        last = rel;
        return gaining;
      },
      x0);
}

// Weights mu of the penalty, relative to G's mean diagonal (about N / 4pi: the points per
// unit area). The first is the smallest with which a single-precision factor of G + mu D is
// sound where G itself is too ill-conditioned for one (its condition ~ 1 / mu); the ladder
// climbs only where that factor is still unsound. Above the last the penalty no longer
// regularises a fit but replaces it (all points on a few spots), and the sampling is refused.
constexpr double kFirstWeight = 1e-6, kLastWeight = 1e-3, kWeightStep = 10;
// A larger weight is taken while the fit's residual stays within this fraction of the
// residual at the smallest weight that solves stably (it damps the unsampled directions
// further at no visible cost to the fit), at most kExtraRungs rungs up.
constexpr double kResidualSlack = 1e-3;
constexpr int kExtraRungs = 2;
constexpr int kMaxSteps = 30;  // CG steps per solve with one factor
// A next-weight CG iterate this close (relative residual) whose residual already exceeds the
// slack ends the climb without a new factor: CG moves it from the lower weight's answer,
// whose residual is smaller, toward the next's (a heuristic: where checked, on camel_10k,
// the iterate's residual lay between the two).
constexpr double kEstimateTol = 1e-4;

// l(l+1) / (L(L+1)) in gram order: the Laplace-Beltrami eigenvalues, 1 at degree L.
Eigen::VectorXd laplace_weights(int L) {
  Packed deg(num_packed(L), 6);
  for (int m = 0; m <= L; ++m)
    for (int l = m; l <= L; ++l) deg.row(packed_offset(L, m) + (l - m)).setConstant(L > 0 ? double(l) * (l + 1) / (double(L) * (L + 1)) : 0.0);
  return to_gram_order(deg, L).col(0);
}

[[noreturn]] void refuse_rank_deficient() {
  throw std::invalid_argument(
      "the sphere points do not determine the expansion (rank-deficient sampling: points "
      "coincide or cluster); lower the degree or fix the spherical map");
}
}  // namespace

MatrixX3d solve_spd(Eigen::MatrixXd& G, const Eigen::Ref<const MatrixX3d>& b) {
  if (!cholesky_in_place(G)) refuse_rank_deficient();
  return cholesky_solve(G, MatrixX3d(b));
}

LeastSquares solve_least_squares(const Eigen::MatrixXd& G, const MatrixX3d& b, const Eigen::Array3d& vtv,
                                 int L, double tol) {
  // ||V - B x||^2 = V^T V - 2 x^T b + x^T G x, summed over x, y, z.
  auto residual = [&](const MatrixX3d& x) {
    return (vtv - 2 * x.cwiseProduct(b).colwise().sum().transpose().array() +
            x.cwiseProduct(symmetric_product(G, x)).colwise().sum().transpose().array())
        .sum();
  };
  const Eigen::VectorXd D = laplace_weights(L), none = Eigen::VectorXd::Zero(G.rows());
  const double scale = G.diagonal().mean();
  LeastSquares out;
  SingleFactor F;
  bool tried_exact = false;
  MatrixX3d start;
  for (double w = kFirstWeight; w <= kLastWeight * (1 + 1e-9); w *= kWeightStep) {
    // One factor per rung, of the penalised matrix: it preconditions the exact normal
    // equations (the penalty is far below every eigenvalue of a well-conditioned G, so CG
    // converges as on G itself) and, where that stalls, the penalised ones.
    const Eigen::VectorXd shift = w * scale * D;
    if (!F.factor(G, shift)) continue;
    if (!tried_exact) {
      tried_exact = true;
      out.solve = refine(G, none, F, b, tol, kMaxSteps);
      if (out.solve.converged) return out;
      start = out.solve.x;
    }
    const PcgResult penalised = refine(G, shift, F, b, tol, kMaxSteps, start);
    if (!penalised.converged) continue;  // the factor is unsound at this weight: climb
    out.solve = penalised;
    out.regularization = w;
    // Larger weights: CG on G + 10^k mu D preconditioned by the factor at hand. Its iterate
    // decides where it already lies beyond the slack (the usual case); otherwise the weight is
    // factored and solved like the first, to decide on the converged residual.
    const double first = residual(penalised.x);
    double up = w;
    for (int k = 0; k < kExtraRungs; ++k) {
      up *= kWeightStep;
      if (up > kLastWeight * (1 + 1e-9)) break;
      const Eigen::VectorXd up_shift = up * scale * D;
      PcgResult next = refine(G, up_shift, F, b, tol, kMaxSteps, out.solve.x);
      if (!next.converged) {
        if (next.relative_residual <= kEstimateTol && residual(next.x) > (1 + kResidualSlack) * first) break;
        if (!F.factor(G, up_shift)) break;
        next = refine(G, up_shift, F, b, tol, kMaxSteps, next.x);
        if (!next.converged) break;
      }
      if (residual(next.x) > (1 + kResidualSlack) * first) break;
      out.solve = next;
      out.regularization = up;
    }
    return out;
  }
  refuse_rank_deficient();
}

MatrixX3d to_gram_order(const Packed& p, int L) {
  MatrixX3d x(num_coeffs(L), 3);
  for (int m = 0; m <= L; ++m)
    for (int l = m; l <= L; ++l) {
      const Eigen::Index r = packed_offset(L, m) + (l - m), j = local(L, m, l);
      x.row(cos_base(L, m) + j) = p.block<1, 3>(r, 0);
      if (m > 0) x.row(sin_base(L, m) + j) = p.block<1, 3>(r, 3);
    }
  return x;
}

Packed from_gram_order(const Eigen::Ref<const MatrixX3d>& x, int L) {
  Packed p = Packed::Zero(num_packed(L), 6);
  for (int m = 0; m <= L; ++m)
    for (int l = m; l <= L; ++l) {
      const Eigen::Index r = packed_offset(L, m) + (l - m), j = local(L, m, l);
      p.block<1, 3>(r, 0) = x.row(cos_base(L, m) + j);
      if (m > 0) p.block<1, 3>(r, 3) = x.row(sin_base(L, m) + j);
    }
  return p;
}

}  // namespace spharm
