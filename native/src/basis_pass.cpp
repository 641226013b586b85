#include "spharm/basis_pass.hpp"

#include <cmath>

namespace spharm {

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

Eigen::Matrix<double, Eigen::Dynamic, 2> moments(const SpherePoints& pts, const LegendreTable& t,
                                                 const Progress& progress) {
  using Moments = Eigen::Matrix<double, Eigen::Dynamic, 2>;
  std::vector<Moments> acc(num_threads(), Moments::Zero(num_packed(t.L), 2));
  for_each_legendre_block(
      pts, t,
      [&](int tid, Eigen::Index r0, const Eigen::MatrixXd& P) {
        Eigen::Matrix<double, Eigen::Dynamic, 2> cs(P.rows(), 2);
        for_each_order(t, pts, r0, P, [&](int m, const auto& Pm, const auto& c, const auto& s) {
          auto rows = acc[tid].middleRows(packed_offset(t.L, m), Pm.cols());
          if (m == 0) {
            rows.col(0).noalias() += Pm.transpose() * Eigen::VectorXd::Ones(P.rows());
          } else {
            cs.col(0) = c.matrix();
            cs.col(1) = s.matrix();
            rows.noalias() += Pm.transpose() * cs;
          }
        });
      },
      progress);
  return reduce(acc);
}

Packed normal_apply(const SpherePoints& pts, const LegendreTable& t, const Packed& p) {
  std::vector<Packed> acc(num_threads(), Packed::Zero(num_packed(t.L), 6));
  for_each_legendre_block(pts, t, [&](int tid, Eigen::Index r0, const Eigen::MatrixXd& P) {
    block_analyse(t, pts, r0, P, block_synthesize(t, pts, r0, P, p), acc[tid]);
  });
  return reduce(acc);
}

}  // namespace spharm
