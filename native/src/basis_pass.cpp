#include "spharm/basis_pass.hpp"

#include <cmath>
#include <stdexcept>

namespace spharm {

namespace {
using constants::kPi;
}

SpherePoints::SpherePoints(const Eigen::Ref<const MatrixX3d>& S) {
  const Eigen::Index n = S.rows();
  z.resize(n);
  sint.resize(n);
  cphi.resize(n);
  sphi.resize(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double r = S.row(i).norm(), x = S(i, 0) / r, y = S(i, 1) / r;
    const double rho = std::hypot(x, y);
    z[i] = std::clamp(S(i, 2) / r, -1.0, 1.0);
    sint[i] = std::min(rho, 1.0);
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

Packed pack(const Eigen::Ref<const MatrixX3d>& a, int L) {
  Packed p = Packed::Zero(num_packed(L), 6);
  for (int m = 0; m <= L; ++m)
    for (int l = m; l <= L; ++l) {
      const Eigen::Index r = packed_offset(L, m) + (l - m);
      p.block<1, 3>(r, 0) = a.row(coeff_index(l, m));
      if (m > 0) p.block<1, 3>(r, 3) = a.row(coeff_index(l, -m));
    }
  return p;
}

MatrixX3d unpack(const Packed& p, int L) {
  MatrixX3d a(num_coeffs(L), 3);
  for (int m = 0; m <= L; ++m)
    for (int l = m; l <= L; ++l) {
      const Eigen::Index r = packed_offset(L, m) + (l - m);
      a.row(coeff_index(l, m)) = p.block<1, 3>(r, 0);
      if (m > 0) a.row(coeff_index(l, -m)) = p.block<1, 3>(r, 3);
    }
  return a;
}

namespace {

using Block6 = Eigen::Matrix<double, Eigen::Dynamic, 6>;

// Walks m = 0..L for one block of points, keeping sqrt(2) cos(m phi), sqrt(2) sin(m phi)
// per point by rotation, and calls f(m, Pm, wc, ws) with Pm the (rows x (L-m+1)) Legendre
// columns of order m.
template <class F>
void for_each_order(const LegendreTable& t, const SpherePoints& pts, Eigen::Index r0,
                    const Eigen::MatrixXd& P, F&& f) {
  const Eigen::Index rows = P.rows();
  const int L = t.L;
  const double s2 = std::sqrt(2.0);
  Eigen::ArrayXd c = Eigen::ArrayXd::Constant(rows, s2), s = Eigen::ArrayXd::Zero(rows);
  const auto cp = pts.cphi.segment(r0, rows).array(), sp = pts.sphi.segment(r0, rows).array();
  for (int m = 0; m <= L; ++m) {
    if (m > 0) {
      const Eigen::ArrayXd cn = c * cp - s * sp;
      s = s * cp + c * sp;
      c = cn;
    }
    const Eigen::Map<const Eigen::MatrixXd> Pm(P.data() + packed_offset(L, m) * rows, rows, L - m + 1);
    f(m, Pm, c, s);
  }
}

// t = B c for one block (rows x 3).
MatrixX3d block_synthesize(const LegendreTable& t, const SpherePoints& pts, Eigen::Index r0,
                           const Eigen::MatrixXd& P, const Packed& cf) {
  MatrixX3d out = MatrixX3d::Zero(P.rows(), 3);
  Block6 T(P.rows(), 6);
  for_each_order(t, pts, r0, P, [&](int m, const auto& Pm, const auto& c, const auto& s) {
    T.noalias() = Pm * cf.middleRows(packed_offset(t.L, m), Pm.cols());
    if (m == 0) {
      out += T.leftCols<3>();  // u_l0 = Pbar_l0: no sqrt(2)
    } else {
      out.array() += T.leftCols<3>().array().colwise() * c + T.rightCols<3>().array().colwise() * s;
    }
  });
  return out;
}

// acc += B^T X for one block.
void block_analyse(const LegendreTable& t, const SpherePoints& pts, Eigen::Index r0,
                   const Eigen::MatrixXd& P, const MatrixX3d& X, Packed& acc) {
  Block6 X6(P.rows(), 6);
  for_each_order(t, pts, r0, P, [&](int m, const auto& Pm, const auto& c, const auto& s) {
    if (m == 0) {
      X6.leftCols<3>() = X;
      X6.rightCols<3>().setZero();
    } else {
      X6.leftCols<3>() = X.array().colwise() * c;
      X6.rightCols<3>() = X.array().colwise() * s;
    }
    acc.middleRows(packed_offset(t.L, m), Pm.cols()).noalias() += Pm.transpose() * X6;
  });
}

template <class Fn>
void for_each_legendre_block(const SpherePoints& pts, const LegendreTable& t, Fn&& fn,
                             const Progress& progress = {}) {
  detail::for_each_block(
      pts.size(), num_packed(t.L),
      [&](Eigen::Index r0, Eigen::Index rows, Eigen::MatrixXd& buf) {
        legendre_block(t, pts.z.data() + r0, pts.sint.data() + r0, rows, buf.data(), rows);
      },
      fn, progress, 0, 1);
}

}  // namespace

MatrixX3d synthesize(const SpherePoints& pts, const LegendreTable& t, const Packed& c,
                     const Progress& progress) {
  MatrixX3d R(pts.size(), 3);
  for_each_legendre_block(
      pts, t,
      [&](int, Eigen::Index r0, const Eigen::MatrixXd& P) {
        R.middleRows(r0, P.rows()) = block_synthesize(t, pts, r0, P, c);
      },
      progress);
  return R;
}

Packed analyse(const SpherePoints& pts, const LegendreTable& t, const Eigen::Ref<const MatrixX3d>& X,
               const Progress& progress) {
  std::vector<Packed> acc(num_threads(), Packed::Zero(num_packed(t.L), 6));
  for_each_legendre_block(
      pts, t,
      [&](int tid, Eigen::Index r0, const Eigen::MatrixXd& P) {
        block_analyse(t, pts, r0, P, X.middleRows(r0, P.rows()), acc[tid]);
      },
      progress);
  return reduce(acc);
}

namespace {
// The moments pass, and with kWithX also B^T X at degree LX <= t.L from the same recurrence
// (the Legendre values of degree <= LX are a subset of those of degree t.L).
//
// A pass of its own (it runs at degree 2L for the Gram matrix, where generic passes are
// dominated by storing basis values): for a chunk of points, order by order and degree by
// degree, the recurrence runs over the chunk's points in vectors and the sums stay in
// registers, so no basis value is ever stored.
template <bool kWithX>
Eigen::Matrix<double, Eigen::Dynamic, 2> moments_pass(const SpherePoints& pts, const LegendreTable& t,
                                                      const Eigen::Ref<const MatrixX3d>* X, int LX, Packed* bx,
                                                      const Progress& progress) {
  using Moments = Eigen::Matrix<double, Eigen::Dynamic, 2>;
  constexpr Eigen::Index kChunk = 256;
  const int L = t.L;
  const int nt = num_threads();
  std::vector<Moments> acc(nt, Moments::Zero(num_packed(L), 2));
  std::vector<Packed> accx(kWithX ? nt : 0, Packed::Zero(kWithX ? num_packed(LX) : 0, 6));
  detail::for_each_block(
      pts.size(), 1, [](Eigen::Index, Eigen::Index, Eigen::MatrixXd&) {},
      [&](int tid, Eigen::Index r0, const Eigen::MatrixXd& chunk) {
        const Eigen::Index n = chunk.rows();
        alignas(64) double z[kChunk], st[kChunk], pmm[kChunk], c[kChunk], s[kChunk];
        alignas(64) double wc[kChunk], ws[kChunk], p0[kChunk], p1[kChunk];
        // With X: wc, ws times each coordinate, wx[0..2] cos parts and wx[3..5] sin parts.
        alignas(64) double wx[kWithX ? 6 : 1][kWithX ? kChunk : 1];
        for (Eigen::Index v = 0; v < n; ++v) {
          z[v] = pts.z[r0 + v];
          st[v] = pts.sint[r0 + v];
          pmm[v] = 1.0 / std::sqrt(4 * kPi);
          c[v] = 1;  // cos(m phi), sin(m phi) by rotation
          s[v] = 0;
        }
        Moments& out = acc[tid];
        for (int m = 0; m <= L; ++m) {
          const double f = m == 0 ? 1.0 : std::sqrt(2.0);
          for (Eigen::Index v = 0; v < n; ++v) {
            if (m > 0) {
              pmm[v] *= -t.diag[m] * st[v];
              const double cn = c[v] * pts.cphi[r0 + v] - s[v] * pts.sphi[r0 + v];
              s[v] = s[v] * pts.cphi[r0 + v] + c[v] * pts.sphi[r0 + v];
              c[v] = cn;
            }
            wc[v] = f * c[v];
            ws[v] = f * s[v];
            p0[v] = 0;
            p1[v] = pmm[v];
          }
          const bool with_x = kWithX && m <= LX;
          if constexpr (kWithX) {
            if (with_x)
              for (int k = 0; k < 3; ++k)
                for (Eigen::Index v = 0; v < n; ++v) {
                  wx[k][v] = wc[v] * (*X)(r0 + v, k);
                  wx[3 + k][v] = ws[v] * (*X)(r0 + v, k);
                }
          }
          const Eigen::Index o = packed_offset(L, m);
          // Adds degree l's values q (over the chunk) to the moments and, for l <= LX, to B^T X.
          auto add_x = [&](int l, const double* sums) {
            if constexpr (kWithX)
              for (int k = 0; k < 6; ++k) accx[tid](packed_offset(LX, m) + (l - m), k) += sums[k];
          };
          {
            double sc = 0, ss = 0;
            double sx[6] = {0, 0, 0, 0, 0, 0};
            if (with_x) {
              if constexpr (kWithX) {
                double s0 = 0, s1 = 0, s2 = 0, s3 = 0, s4 = 0, s5 = 0;
#pragma omp simd reduction(+ : sc, ss, s0, s1, s2, s3, s4, s5)
                for (Eigen::Index v = 0; v < n; ++v) {
                  sc += p1[v] * wc[v];
                  ss += p1[v] * ws[v];
                  s0 += p1[v] * wx[0][v];
                  s1 += p1[v] * wx[1][v];
                  s2 += p1[v] * wx[2][v];
                  s3 += p1[v] * wx[3][v];
                  s4 += p1[v] * wx[4][v];
                  s5 += p1[v] * wx[5][v];
                }
                sx[0] = s0, sx[1] = s1, sx[2] = s2, sx[3] = s3, sx[4] = s4, sx[5] = s5;
                add_x(m, sx);
              }
            } else {
#pragma omp simd reduction(+ : sc, ss)
              for (Eigen::Index v = 0; v < n; ++v) {
                sc += p1[v] * wc[v];
                ss += p1[v] * ws[v];
              }
            }
            out(o, 0) += sc;
            out(o, 1) += ss;
          }
          int l = m + 1;
          if (with_x) {
            if constexpr (kWithX) {
              // One degree per sweep while l <= LX, with the six sums of B^T X.
              for (; l <= LX; ++l) {
                const double a = t.a[t.idx(l, m)], ab = a * t.b[t.idx(l, m)];
                double sc1 = 0, ss1 = 0, s0 = 0, s1 = 0, s2 = 0, s3 = 0, s4 = 0, s5 = 0;
#pragma omp simd reduction(+ : sc1, ss1, s0, s1, s2, s3, s4, s5)
                for (Eigen::Index v = 0; v < n; ++v) {
                  const double q = a * z[v] * p1[v] - ab * p0[v];
                  p0[v] = p1[v];
                  p1[v] = q;
                  sc1 += q * wc[v];
                  ss1 += q * ws[v];
                  s0 += q * wx[0][v];
                  s1 += q * wx[1][v];
                  s2 += q * wx[2][v];
                  s3 += q * wx[3][v];
                  s4 += q * wx[4][v];
                  s5 += q * wx[5][v];
                }
                out(o + (l - m), 0) += sc1;
                out(o + (l - m), 1) += ss1;
                const double sx[6] = {s0, s1, s2, s3, s4, s5};
                add_x(l, sx);
              }
            }
          }
          // Two degrees per sweep over the chunk: half the loads and stores per value.
          for (; l + 1 <= L; l += 2) {
            const double a1 = t.a[t.idx(l, m)], ab1 = a1 * t.b[t.idx(l, m)];
            const double a2 = t.a[t.idx(l + 1, m)], ab2 = a2 * t.b[t.idx(l + 1, m)];
            double sc1 = 0, ss1 = 0, sc2 = 0, ss2 = 0;
#pragma omp simd reduction(+ : sc1, ss1, sc2, ss2)
            for (Eigen::Index v = 0; v < n; ++v) {
              const double q1 = a1 * z[v] * p1[v] - ab1 * p0[v];
              const double q2 = a2 * z[v] * q1 - ab2 * p1[v];
              p0[v] = q1;
              p1[v] = q2;
              sc1 += q1 * wc[v];
              ss1 += q1 * ws[v];
              sc2 += q2 * wc[v];
              ss2 += q2 * ws[v];
            }
            out(o + (l - m), 0) += sc1;
            out(o + (l - m), 1) += ss1;
            out(o + (l + 1 - m), 0) += sc2;
            out(o + (l + 1 - m), 1) += ss2;
          }
          if (l == L) {
            const double a = t.a[t.idx(l, m)], ab = a * t.b[t.idx(l, m)];
            double sc1 = 0, ss1 = 0;
#pragma omp simd reduction(+ : sc1, ss1)
            for (Eigen::Index v = 0; v < n; ++v) {
              const double q = a * z[v] * p1[v] - ab * p0[v];
              sc1 += q * wc[v];
              ss1 += q * ws[v];
            }
            out(o + (l - m), 0) += sc1;
            out(o + (l - m), 1) += ss1;
          }
        }
      },
      progress, 0, 1, kChunk);
  if constexpr (kWithX) *bx = reduce(accx);
  return reduce(acc);
}
}  // namespace

Eigen::Matrix<double, Eigen::Dynamic, 2> moments(const SpherePoints& pts, const LegendreTable& t,
                                                 const Progress& progress) {
  return moments_pass<false>(pts, t, nullptr, -1, nullptr, progress);
}

Eigen::Matrix<double, Eigen::Dynamic, 2> moments(const SpherePoints& pts, const LegendreTable& t,
                                                 const Eigen::Ref<const MatrixX3d>& X, int LX, Packed& bx,
                                                 const Progress& progress) {
  if (LX < 0 || LX > t.L || X.rows() != pts.size())
    throw std::invalid_argument("moments: B^T X needs 0 <= LX <= L and one row of X per point");
  return moments_pass<true>(pts, t, &X, LX, &bx, progress);
}

Packed normal_apply(const SpherePoints& pts, const LegendreTable& t, const Packed& p) {
  std::vector<Packed> acc(num_threads(), Packed::Zero(num_packed(t.L), 6));
  for_each_legendre_block(pts, t, [&](int tid, Eigen::Index r0, const Eigen::MatrixXd& P) {
    block_analyse(t, pts, r0, P, block_synthesize(t, pts, r0, P, p), acc[tid]);
  });
  return reduce(acc);
}

}  // namespace spharm
