// Spherical-harmonic basis (paper section 2).
//
// Conventions, shared with SciPy and SPHARM-MAT:
//   * theta is the polar angle in [0, pi], phi the azimuth, phi = atan2(y, x);
//   * complex orthonormal harmonics with the Condon-Shortley phase,
//     Y_l^m = Pbar_l^m(cos theta) e^{i m phi} for m >= 0, Y_l^{-m} = (-1)^m conj(Y_l^m);
//   * coefficient / column index of (l, m) is l*l + l + m.
//
// Internally the expansion works in the matching *real* orthonormal basis (the data x, y, z
// are real, so the real and complex least-squares problems have the same solution):
//   u_l0 = Pbar_l0,  u_lm = sqrt(2) Pbar_lm cos(m phi),  u_l,-m = sqrt(2) Pbar_lm sin(m phi)
// for m > 0, at the same index l*l + l + m. Conversion: c_lm = (a_lm - i a_l,-m) / sqrt(2),
// c_l,-m = (-1)^m conj(c_lm) (see real_to_complex below).
//
// Pbar is evaluated by the stable fixed-m, increasing-l three-term recurrence (no
// factorials), which stays accurate to degree ~1000 in double precision.
#pragma once
#include <Eigen/Dense>
#include <complex>

#include "spharm/types.hpp"

namespace spharm {


inline Eigen::Index coeff_index(int l, int m) { return Eigen::Index(l) * l + l + m; }

// Complex harmonics Y(i, l*l+l+m) = Y_l^m(theta_i, phi_i), shape (N, (L+1)^2).
Eigen::MatrixXcd sph_harm(int L, const Eigen::Ref<const Eigen::VectorXd>& theta,
                          const Eigen::Ref<const Eigen::VectorXd>& phi);

// Recurrence tables for Pbar_lm with fixed m and increasing l:
//   Pbar_lm = a_lm (z Pbar_(l-1)m - b_lm Pbar_(l-2)m).
// Tables are built once per degree and shared by every evaluation.
struct LegendreTable {
  int L = -1;
  Eigen::VectorXd a, b;   // indexed by l*(l+1)/2 + m, m <= l
  Eigen::VectorXd diag;   // sqrt((2m+1)/(2m)) for the sectoral start P_mm
  explicit LegendreTable(int L);
  Eigen::Index idx(int l, int m) const { return Eigen::Index(l) * (l + 1) / 2 + m; }
};

// Real orthonormal basis (layout above) for a block of points, written column-major into
// `out` with shape (n_points, (L+1)^2), columns [k_begin, k_end) only when given: the
// recurrence still runs from l = m, but only those columns are stored (used by IRF bands).
// z = cos(theta), st = sin(theta) (passed, not derived from z: near a pole z rounds to 1
// and sqrt(1 - z^2) would lose every digit); cos/sin(phi) so no trigonometry is repeated.
void real_basis_block(const LegendreTable& table, const double* z, const double* st, const double* cphi,
                      const double* sphi, Eigen::Index n_points, double* out,
                      Eigen::Index ld_out, int l_begin = 0, int l_end = -1);

// Normalised Legendre values only (no azimuth factor) for a block of points, m-major:
// column packed_index(L, l, m) = packed_offset(L, m) + (l - m), m = 0..L, l = m..L, written
// column-major into `out` (n_points x num_packed(L), leading dimension ld_out). Half the
// values of the real basis: the streaming kernels apply cos(m phi), sin(m phi) on the fly.
void legendre_block(const LegendreTable& table, const double* z, const double* st, Eigen::Index n_points,
                    double* out, Eigen::Index ld_out);
inline Eigen::Index packed_offset(int L, int m) {
  return Eigen::Index(m) * (L + 1) - Eigen::Index(m) * (m - 1) / 2;
}
inline Eigen::Index num_packed(int L) { return Eigen::Index(L + 1) * (L + 2) / 2; }

// Complex coefficients from real ones (both laid out by l*l+l+m) and back.
MatrixX3cd real_to_complex(const Eigen::Ref<const MatrixX3d>& a);
MatrixX3d complex_to_real(const Eigen::Ref<const MatrixX3cd>& c);

}  // namespace spharm
