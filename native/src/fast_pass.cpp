#include "spharm/fast_pass.hpp"

#include <cmath>
#include <complex>
#include <stdexcept>

#ifdef SPHARM_HAVE_DUCC0
#include "ducc0/sht/sht.h"
#endif

namespace spharm {

#ifdef SPHARM_HAVE_DUCC0

namespace {
// ducc0's NUFFT oversampling range (its own defaults).
constexpr double kSigmaMin = 1.1, kSigmaMax = 2.6;

// Its complex a_lm, m >= 0 only (a real map: a_l,-m = (-1)^m conj(a_lm)), are stored at
// mstart[m] + l, which is our packed row packed_offset(L, m) + (l - m).
std::vector<size_t> mstart(int L) {
  std::vector<size_t> s(L + 1);
  for (int m = 0; m <= L; ++m) s[m] = size_t(packed_offset(L, m) - m);
  return s;
}
}  // namespace

bool fast_pass_available() { return true; }

FastPass::FastPass(const SpherePoints& pts, int L, double epsilon) : L_(L), epsilon_(epsilon) {
  if (!(epsilon >= 1e-14 && epsilon <= 1e-1))
    throw std::invalid_argument("fast pass accuracy must be in [1e-14, 1e-1]");
  const Eigen::Index n = pts.size();
  loc_.resize(2 * n);
  for (Eigen::Index i = 0; i < n; ++i) {
    loc_[2 * i] = std::atan2(pts.sint[i], pts.z[i]);
    double phi = std::atan2(pts.sphi[i], pts.cphi[i]);
    loc_[2 * i + 1] = phi < 0 ? phi + 2 * constants::kPi : phi;
  }
}

// Our real basis is u_l0 = Y_l0, u_lm = sqrt(2) Re Y_lm, u_l,-m = sqrt(2) Im Y_lm (m > 0),
// with Condon-Shortley phase as in ducc0's Y_lm; so a real map sum c u_lm + s u_l,-m is
// ducc0's sum_m>0 2 Re(a_lm Y_lm) with a_lm = (c - i s) / sqrt(2), and B^T X follows from
// its adjoint, sum X conj(Y_lm), as cos part sqrt(2) Re, sin part -sqrt(2) Im.
MatrixX3d FastPass::synthesize(const Packed& c) const {
  using ducc0::cmav;
  using ducc0::vmav;
  const size_t n = loc_.size() / 2, nalm = size_t(num_packed(L_));
  const auto ms = mstart(L_);
  const cmav<size_t, 1> mst(ms.data(), {ms.size()});
  const cmav<double, 2> loc(loc_.data(), {n, 2});
  std::vector<std::complex<double>> alm(nalm);
  std::vector<double> map(n);
  MatrixX3d out(n, 3);
  const double h = 1 / std::sqrt(2.0);
  for (int k = 0; k < 3; ++k) {
    for (int m = 0; m <= L_; ++m)
      for (int l = m; l <= L_; ++l) {
        const Eigen::Index r = packed_offset(L_, m) + (l - m);
        alm[r] = m == 0 ? std::complex<double>(c(r, k), 0) : std::complex<double>(h * c(r, k), -h * c(r, 3 + k));
      }
    ducc0::synthesis_general(cmav<std::complex<double>, 2>(alm.data(), {1, nalm}),
                             vmav<double, 2>(map.data(), {1, n}), 0, size_t(L_), mst, 1, loc, epsilon_,
                             kSigmaMin, kSigmaMax, size_t(num_threads()), ducc0::STANDARD);
    out.col(k) = Eigen::Map<const Eigen::VectorXd>(map.data(), Eigen::Index(n));
  }
  return out;
}

Packed FastPass::analyse(const Eigen::Ref<const MatrixX3d>& X) const {
  using ducc0::cmav;
  using ducc0::vmav;
  const size_t n = loc_.size() / 2, nalm = size_t(num_packed(L_));
  if (X.rows() != Eigen::Index(n)) throw std::invalid_argument("fast pass: one row of X per point");
  const auto ms = mstart(L_);
  const cmav<size_t, 1> mst(ms.data(), {ms.size()});
  const cmav<double, 2> loc(loc_.data(), {n, 2});
  std::vector<std::complex<double>> alm(nalm);
  std::vector<double> map(n);
  Packed out = Packed::Zero(Eigen::Index(nalm), 6);
  const double s2 = std::sqrt(2.0);
  for (int k = 0; k < 3; ++k) {
    Eigen::Map<Eigen::VectorXd>(map.data(), Eigen::Index(n)) = X.col(k);
    ducc0::adjoint_synthesis_general(vmav<std::complex<double>, 2>(alm.data(), {1, nalm}),
                                     cmav<double, 2>(map.data(), {1, n}), 0, size_t(L_), mst, 1, loc,
                                     epsilon_, kSigmaMin, kSigmaMax, size_t(num_threads()), ducc0::STANDARD);
    for (int m = 0; m <= L_; ++m)
      for (int l = m; l <= L_; ++l) {
        const Eigen::Index r = packed_offset(L_, m) + (l - m);
        if (m == 0) {
          out(r, k) = alm[r].real();
        } else {
          out(r, k) = s2 * alm[r].real();
          out(r, 3 + k) = -s2 * alm[r].imag();
        }
      }
  }
  return out;
}

#else

bool fast_pass_available() { return false; }

FastPass::FastPass(const SpherePoints&, int L, double epsilon) : L_(L), epsilon_(epsilon) {
  throw std::invalid_argument(
      "this build has no fast pass (built without ducc0's sources): use method 'auto', 'lsf' or 'cg'");
}
MatrixX3d FastPass::synthesize(const Packed&) const { return {}; }
Packed FastPass::analyse(const Eigen::Ref<const MatrixX3d>&) const { return {}; }

#endif

}  // namespace spharm
