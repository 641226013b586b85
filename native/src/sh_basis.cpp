#include "spharm/sh_basis.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

namespace spharm {

using constants::kPi;

namespace {
// Largest table sph_harm builds (bytes): it returns an (N, (L+1)^2) dense matrix.
constexpr double kMaxResultBytes = 8e9;
}  // namespace

LegendreTable::LegendreTable(int L_) : L(L_) {
  if (L < 0) throw std::invalid_argument("degree L must be >= 0");
  const Eigen::Index n = Eigen::Index(L + 1) * (L + 2) / 2;
  a = Eigen::VectorXd::Zero(n);
  b = Eigen::VectorXd::Zero(n);
  diag = Eigen::VectorXd::Zero(L + 1);
  for (int m = 1; m <= L; ++m) diag[m] = std::sqrt((2.0 * m + 1) / (2.0 * m));
  for (int m = 0; m <= L; ++m)
    for (int l = m + 1; l <= L; ++l) {
      const double ll = double(l) * l, mm = double(m) * m, l1 = double(l - 1) * (l - 1);
      a[idx(l, m)] = std::sqrt((4 * ll - 1) / (ll - mm));
      b[idx(l, m)] = std::sqrt((l1 - mm) / (4 * l1 - 1));
    }
}

void real_basis_block(const LegendreTable& t, const double* z, const double* st, const double* cphi,
                      const double* sphi, Eigen::Index n, double* out, Eigen::Index ld,
                      int l_begin, int l_end) {
  if (l_end < 0) l_end = t.L;
  if (l_end > t.L || l_begin < 0 || l_begin > l_end)
    throw std::invalid_argument("real_basis_block: degree band out of range");
  const Eigen::Index k0 = Eigen::Index(l_begin) * l_begin;
  const double sqrt2 = std::sqrt(2.0);
  // Per point state carried across m: sectoral Pbar_mm, sqrt(2) cos(m phi), sqrt(2) sin(m phi).
  std::vector<double> pmm(n, 1.0 / std::sqrt(4 * kPi)), sint(n), cm(n, 1.0), sm(n, 0.0);
  for (Eigen::Index i = 0; i < n; ++i) sint[i] = st[i];
  auto col = [&](int l, int m) { return out + (coeff_index(l, m) - k0) * ld; };

  // The l-recurrence runs on W points at once held in registers (fixed-size loops the
  // compiler vectorises); only the stores touch memory. W = 16 keeps two to four independent
  // vector chains in flight, which hides the latency of the recurrence (2x over W = 8).
  constexpr int W = 16;
  for (int m = 0; m <= l_end; ++m) {
    if (m > 0) {
      const double d = -t.diag[m];  // Condon-Shortley phase
      for (Eigen::Index i = 0; i < n; ++i) {
        pmm[i] *= d * sint[i];
        const double c = cm[i] * cphi[i] - sm[i] * sphi[i];
        sm[i] = sm[i] * cphi[i] + cm[i] * sphi[i];
        cm[i] = c;
      }
    }
    const double* am = t.a.data() + t.idx(m, m);  // a, b of (l, m) sit at idx(l, m)
    const double* bm = t.b.data() + t.idx(m, m);
    for (Eigen::Index c0 = 0; c0 < n; c0 += W) {
      const int w = int(std::min<Eigen::Index>(W, n - c0));
      double zz[W] = {}, p1[W] = {}, p0[W] = {}, wc[W] = {}, ws[W] = {};
      for (int v = 0; v < w; ++v) {
        zz[v] = z[c0 + v];
        p1[v] = pmm[c0 + v];
        wc[v] = sqrt2 * cm[c0 + v];
        ws[v] = sqrt2 * sm[c0 + v];
      }
      for (int l = m; l <= l_end; ++l) {
        if (l > m) {
          // idx(l, m) - idx(m, m) grows by l each step: walk it incrementally.
          const Eigen::Index off = t.idx(l, m) - t.idx(m, m);
          const double a = am[off], ab = a * bm[off];
          for (int v = 0; v < W; ++v) {
            const double next = a * zz[v] * p1[v] - ab * p0[v];
            p0[v] = p1[v];
            p1[v] = next;
          }
        }
        if (l < l_begin) continue;
        if (m == 0) {
          double* o = col(l, 0) + c0;
          if (w == W)
            for (int v = 0; v < W; ++v) o[v] = p1[v];
          else
            for (int v = 0; v < w; ++v) o[v] = p1[v];
        } else {
          double* oc = col(l, m) + c0;
          double* os = col(l, -m) + c0;
          if (w == W) {
            for (int v = 0; v < W; ++v) {
              oc[v] = p1[v] * wc[v];
              os[v] = p1[v] * ws[v];
            }
          } else {
            for (int v = 0; v < w; ++v) {
              oc[v] = p1[v] * wc[v];
              os[v] = p1[v] * ws[v];
            }
          }
        }
      }
    }
  }
}

void legendre_block(const LegendreTable& t, const double* z, const double* sint, Eigen::Index n, double* out,
                    Eigen::Index ld) {
  const int L = t.L;
  constexpr int W = 16;  // points per register group, as in real_basis_block
  for (Eigen::Index c0 = 0; c0 < n; c0 += W) {
    const int w = int(std::min<Eigen::Index>(W, n - c0));
    double zz[W] = {}, st[W] = {}, pmm[W];
    for (int v = 0; v < W; ++v) pmm[v] = 1.0 / std::sqrt(4 * kPi);
    for (int v = 0; v < w; ++v) {
      zz[v] = z[c0 + v];
      st[v] = sint[c0 + v];
    }
    for (int m = 0; m <= L; ++m) {
      if (m > 0)
        for (int v = 0; v < W; ++v) pmm[v] *= -t.diag[m] * st[v];
      double p1[W], p0[W] = {};
      for (int v = 0; v < W; ++v) p1[v] = pmm[v];
      double* o = out + packed_offset(L, m) * ld + c0;
      for (int l = m; l <= L; ++l, o += ld) {
        if (l > m) {
          const double a = t.a[t.idx(l, m)], ab = a * t.b[t.idx(l, m)];
          for (int v = 0; v < W; ++v) {
            const double next = a * zz[v] * p1[v] - ab * p0[v];
            p0[v] = p1[v];
            p1[v] = next;
          }
        }
        if (w == W)
          for (int v = 0; v < W; ++v) o[v] = p1[v];
        else
          for (int v = 0; v < w; ++v) o[v] = p1[v];
      }
    }
  }
}

Eigen::MatrixXcd sph_harm(int L, const Eigen::Ref<const Eigen::VectorXd>& theta,
                          const Eigen::Ref<const Eigen::VectorXd>& phi) {
  if (theta.size() != phi.size())
    throw std::invalid_argument("sph_harm: theta and phi must have the same length");
  if (L < 0) throw std::invalid_argument("sph_harm: degree L must be >= 0, got " + std::to_string(L));
  const Eigen::Index n = theta.size(), K = num_coeffs(L);
  for (Eigen::Index i = 0; i < n; ++i)
    if (!std::isfinite(theta[i]) || !std::isfinite(phi[i]))
      throw std::invalid_argument("sph_harm: " + std::string(std::isfinite(theta[i]) ? "phi" : "theta") + "[" +
                                  std::to_string(i) + "] is NaN or Inf");
  // The result and its real twin take 24 bytes per entry: refuse sizes no machine here holds
  // instead of failing in the allocator.
  const double bytes = 24.0 * double(n) * double(K);
  if (bytes > kMaxResultBytes)
    throw std::invalid_argument("sph_harm: " + std::to_string(n) + " points x " + std::to_string(K) +
                                " harmonics (L = " + std::to_string(L) + ") need " +
                                std::to_string(bytes / 1e9).substr(0, 6) + " GB (limit " +
                                std::to_string(kMaxResultBytes / 1e9).substr(0, 4) +
                                " GB): evaluate fewer points per call or a lower L");
  LegendreTable table(L);
  Eigen::VectorXd z(n), st(n), c(n), s(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    z[i] = std::cos(theta[i]);
    st[i] = std::abs(std::sin(theta[i]));
    c[i] = std::cos(phi[i]);
    s[i] = std::sin(phi[i]);
  }
  Eigen::MatrixXd R(n, K);
  real_basis_block(table, z.data(), st.data(), c.data(), s.data(), n, R.data(), n);
  // Back from the real basis: for m > 0, Y_lm = (u_lm + i u_l,-m)/sqrt(2) and
  // Y_l,-m = (-1)^m conj(Y_lm).
  Eigen::MatrixXcd Y(n, K);
  const double r2 = 1.0 / std::sqrt(2.0);
  for (int l = 0; l <= L; ++l) {
    Y.col(coeff_index(l, 0)) = R.col(coeff_index(l, 0)).cast<std::complex<double>>();
    for (int m = 1; m <= l; ++m) {
      const double sign = (m % 2) ? -1.0 : 1.0;
      for (Eigen::Index i = 0; i < n; ++i) {
        const std::complex<double> y(r2 * R(i, coeff_index(l, m)), r2 * R(i, coeff_index(l, -m)));
        Y(i, coeff_index(l, m)) = y;
        Y(i, coeff_index(l, -m)) = sign * std::conj(y);
      }
    }
  }
  return Y;
}

MatrixX3cd real_to_complex(const Eigen::Ref<const MatrixX3d>& a) {
  const Eigen::Index K = a.rows();
  const int L = degree_of_rows(K);
  if (L < 0) throw std::invalid_argument("coefficients must have (L+1)^2 rows, got " + std::to_string(K));
  MatrixX3cd c(K, 3);
  const double r2 = 1.0 / std::sqrt(2.0);
  for (int l = 0; l <= L; ++l) {
    c.row(coeff_index(l, 0)) = a.row(coeff_index(l, 0)).cast<std::complex<double>>();
    for (int m = 1; m <= l; ++m) {
      const double sign = (m % 2) ? -1.0 : 1.0;
      for (int j = 0; j < 3; ++j) {
        const std::complex<double> v(r2 * a(coeff_index(l, m), j), -r2 * a(coeff_index(l, -m), j));
        c(coeff_index(l, m), j) = v;
        c(coeff_index(l, -m), j) = sign * std::conj(v);
      }
    }
  }
  return c;
}

MatrixX3d complex_to_real(const Eigen::Ref<const MatrixX3cd>& c) {
  const Eigen::Index K = c.rows();
  const int L = degree_of_rows(K);
  if (L < 0) throw std::invalid_argument("coefficients must have (L+1)^2 rows, got " + std::to_string(K));
  MatrixX3d a(K, 3);
  const double s2 = std::sqrt(2.0);
  for (int l = 0; l <= L; ++l) {
    a.row(coeff_index(l, 0)) = c.row(coeff_index(l, 0)).real();
    for (int m = 1; m <= l; ++m) {
      // Average the two stored halves so a slightly non-Hermitian input is projected onto
      // the real surfaces rather than half ignored.
      const double sign = (m % 2) ? -1.0 : 1.0;
      for (int j = 0; j < 3; ++j) {
        const std::complex<double> v =
            0.5 * (c(coeff_index(l, m), j) + sign * std::conj(c(coeff_index(l, -m), j)));
        a(coeff_index(l, m), j) = s2 * v.real();
        a(coeff_index(l, -m), j) = -s2 * v.imag();
      }
    }
  }
  return a;
}

}  // namespace spharm
