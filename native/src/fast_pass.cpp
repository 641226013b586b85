#include "spharm/fast_pass.hpp"

#include <cmath>
#include <complex>
#include <stdexcept>
#include <vector>

#ifdef SPHARM_HAVE_DUCC0
#include "ducc0/sht/sphere_interpol.h"
#include "ducc0/math/gl_integrator.h"  // after ducc0's constants (it does not include them)
#endif

namespace spharm {

#ifdef SPHARM_HAVE_DUCC0

namespace {
using ducc0::cmav;
using ducc0::vmav;
// ducc0's NUFFT oversampling range (its own defaults).
constexpr double kSigmaMin = 1.1, kSigmaMax = 2.6;
// Points per cell side of the sort: ducc0's interpolation sorts by cells of this many grid
// steps; ours only has to make its order nearly sequential in memory.
constexpr double kCell = 32;

// ducc0's complex a_lm, m >= 0 only (a real map: a_l,-m = (-1)^m conj(a_lm)), are stored at
// mstart[m] + l, which is our packed row packed_offset(L, m) + (l - m).
std::vector<size_t> mstart_of(int L) {
  std::vector<size_t> s(L + 1);
  for (int m = 0; m <= L; ++m) s[m] = size_t(packed_offset(L, m) - m);
  return s;
}

// Our real basis is u_l0 = Y_l0, u_lm = sqrt(2) Re Y_lm, u_l,-m = sqrt(2) Im Y_lm (m > 0),
// with Condon-Shortley phase as in ducc0's Y_lm; so a real map sum c u_lm + s u_l,-m is
// ducc0's sum_m>0 2 Re(a_lm Y_lm) with a_lm = (c - i s) / sqrt(2), and B^T X follows from
// its adjoint, sum X conj(Y_lm), as cos part sqrt(2) Re, sin part -sqrt(2) Im.
void to_alm(const Packed& c, int k, int L, std::vector<std::complex<double>>& alm) {
  const double h = 1 / std::sqrt(2.0);
  for (int m = 0; m <= L; ++m)
    for (int l = m; l <= L; ++l) {
      const Eigen::Index r = packed_offset(L, m) + (l - m);
      alm[r] = m == 0 ? std::complex<double>(c(r, k), 0) : std::complex<double>(h * c(r, k), -h * c(r, 3 + k));
    }
}
// Coordinate k of `out` from the adjoint's a_lm.
void from_alm(const std::vector<std::complex<double>>& alm, int k, int L, Packed& out) {
  const double s2 = std::sqrt(2.0);
  for (int m = 0; m <= L; ++m)
    for (int l = m; l <= L; ++l) {
      const Eigen::Index r = packed_offset(L, m) + (l - m);
      out(r, k) = m == 0 ? alm[r].real() : s2 * alm[r].real();
      out(r, 3 + k) = m == 0 ? 0.0 : -s2 * alm[r].imag();
    }
}
}  // namespace

// The plan: ducc0's interpolator (grid and kernel chosen once for this point set and
// accuracy) and the points in its cell order. ducc0's synthesis_general and its adjoint make
// all of this anew in every call, one coordinate at a time.
struct FastPass::Plan {
  int L;
  ducc0::SphereInterpol<double> inter;
  std::vector<size_t> mstart;
  std::vector<Eigen::Index> order;  // order[j]: the row of the j-th point in cell order
  std::vector<double> theta, phi;   // of the points in cell order

  Plan(const SpherePoints& pts, int L_, double epsilon)
      : L(L_), inter(size_t(L_), size_t(L_), 0, size_t(pts.size()), kSigmaMin, kSigmaMax, epsilon,
                     size_t(num_threads())) {
    mstart = mstart_of(L);
    const Eigen::Index n = pts.size();
    std::vector<double> t(n), p(n);
    for (Eigen::Index i = 0; i < n; ++i) {
      t[i] = std::atan2(pts.sint[i], pts.z[i]);
      const double f = std::atan2(pts.sphi[i], pts.cphi[i]);
      p[i] = f < 0 ? f + 2 * constants::kPi : f;
    }
    // Counting sort by cell (theta-major, as ducc0's keys).
    const size_t nct = size_t(inter.Ntheta() / kCell) + 1, ncp = size_t(inter.Nphi() / kCell) + 1;
    std::vector<size_t> key(n), start(nct * ncp + 1, 0);
    for (Eigen::Index i = 0; i < n; ++i) {
      const size_t it = std::min(nct - 1, size_t(t[i] / constants::kPi * double(nct)));
      const size_t ip = std::min(ncp - 1, size_t(p[i] / (2 * constants::kPi) * double(ncp)));
      key[i] = it * ncp + ip;
      ++start[key[i] + 1];
    }
    for (size_t c = 0; c < nct * ncp; ++c) start[c + 1] += start[c];
    order.resize(n);
    for (Eigen::Index i = 0; i < n; ++i) order[start[key[i]]++] = i;
    theta.resize(n);
    phi.resize(n);
    for (Eigen::Index j = 0; j < n; ++j) {
      theta[j] = t[order[j]];
      phi[j] = p[order[j]];
    }
  }

  size_t size() const { return order.size(); }

  // Three planes (one per coordinate) of ducc0's padded grid, zeroed; its interpolation wants
  // even strides and a contiguous last axis (as its own build_planes).
  vmav<double, 3> planes() const {
    auto buf = vmav<double, 4>::build_noncritical({3, inter.Ntheta(), (inter.Nphi() + 1) / 2, 2});
    vmav<double, 3> out =
        buf.template reinterpret<3>({3, inter.Ntheta(), inter.Nphi()}, {buf.stride(0), buf.stride(1), 1});
    zero(out);
    return out;
  }
  static void zero(vmav<double, 3>& planes) { ducc0::mav_apply([](double& v) { v = 0; }, 1, planes); }
  static vmav<double, 3> plane(const vmav<double, 3>& planes, size_t k) {
    return ducc0::subarray<3>(planes, {{k, k + 1}, {}, {}});
  }
  cmav<size_t, 1> mst() const { return cmav<size_t, 1>(mstart.data(), {mstart.size()}); }
  cmav<double, 1> th() const { return cmav<double, 1>(theta.data(), {theta.size()}); }
  cmav<double, 1> ph() const { return cmav<double, 1>(phi.data(), {phi.size()}); }

  // Each coordinate's Legendre and phi transforms onto its plane.
  void to_planes(const Packed& c, const vmav<double, 3>& planes) const {
    const size_t nalm = size_t(num_packed(L));
    std::vector<std::complex<double>> alm(nalm);
    ducc0::TimerHierarchy timers;
    for (int k = 0; k < 3; ++k) {
      to_alm(c, k, L, alm);
      inter.getPlane(cmav<std::complex<double>, 2>(alm.data(), {1, nalm}), mst(), 1, plane(planes, size_t(k)),
                     ducc0::STANDARD, timers);
    }
  }
  // The adjoint of to_planes (it overwrites the planes).
  Packed from_planes(const vmav<double, 3>& planes) const {
    const size_t nalm = size_t(num_packed(L));
    std::vector<std::complex<double>> alm(nalm);
    Packed out(Eigen::Index(nalm), 6);
    ducc0::TimerHierarchy timers;
    for (int k = 0; k < 3; ++k) {
      inter.updateAlm(vmav<std::complex<double>, 2>(alm.data(), {1, nalm}), mst(), 1, plane(planes, size_t(k)),
                      ducc0::STANDARD, timers);
      from_alm(alm, k, L, out);
    }
    return out;
  }
  // Values at the points (3 x N, cell order): one interpolation for the three planes.
  std::vector<double> interpolate(const vmav<double, 3>& planes) const {
    std::vector<double> sig(3 * size());
    ducc0::TimerHierarchy timers;
    inter.interpol(planes, 0, 0, th(), ph(), vmav<double, 2>(sig.data(), {3, size()}), timers);
    return sig;
  }
  // Its adjoint, added onto zeroed planes.
  void spread(const std::vector<double>& sig, const vmav<double, 3>& planes) const {
    ducc0::TimerHierarchy timers;
    inter.deinterpol(planes, 0, 0, th(), ph(), cmav<double, 2>(sig.data(), {3, size()}), timers);
  }
};

bool fast_pass_available() { return true; }

FastPass::FastPass(const SpherePoints& pts, int L, double epsilon) {
  if (!(epsilon >= 1e-14 && epsilon <= 1e-1))
    throw std::invalid_argument("fast pass accuracy must be in [1e-14, 1e-1]");
  plan_ = std::make_unique<Plan>(pts, L, epsilon);
}

FastPass::~FastPass() = default;

MatrixX3d FastPass::synthesize(const Packed& c) const {
  const auto planes = plan_->planes();
  plan_->to_planes(c, planes);
  const std::vector<double> sig = plan_->interpolate(planes);
  const size_t n = plan_->size();
  MatrixX3d out(Eigen::Index(n), 3);
  for (int k = 0; k < 3; ++k)
    for (size_t j = 0; j < n; ++j) out(plan_->order[j], k) = sig[k * n + j];
  return out;
}

Packed FastPass::analyse(const Eigen::Ref<const MatrixX3d>& X) const {
  const size_t n = plan_->size();
  if (X.rows() != Eigen::Index(n)) throw std::invalid_argument("fast pass: one row of X per point");
  std::vector<double> sig(3 * n);
  for (int k = 0; k < 3; ++k)
    for (size_t j = 0; j < n; ++j) sig[k * n + j] = X(plan_->order[j], k);
  const auto planes = plan_->planes();
  plan_->spread(sig, planes);
  return plan_->from_planes(planes);
}

// B^T B p stays in cell order between the two halves.
Packed FastPass::normal_apply(const Packed& p) const {
  auto planes = plan_->planes();
  plan_->to_planes(p, planes);
  const std::vector<double> sig = plan_->interpolate(planes);
  Plan::zero(planes);
  plan_->spread(sig, planes);
  return plan_->from_planes(planes);
}

FastGrid::FastGrid(int L, int exact_degree)
    : L_(L), n_lat_(exact_degree / 2 + 1), n_lon_(exact_degree + 1), mstart_(mstart_of(L)) {
  // ducc0's Gauss-Legendre rings, in its order (as its get_ringtheta_2d).
  const auto th = ducc0::GL_Integrator(size_t(n_lat_)).thetas();
  theta_.resize(n_lat_);
  for (int r = 0; r < n_lat_; ++r) theta_[r] = th[n_lat_ - 1 - r];
}

MatrixX3d FastGrid::points() const {
  MatrixX3d X(Eigen::Index(n_lat_) * n_lon_, 3);
  for (int r = 0; r < n_lat_; ++r)
    for (int j = 0; j < n_lon_; ++j) {
      const double ph = 2 * constants::kPi * j / n_lon_;
      X.row(Eigen::Index(r) * n_lon_ + j) << std::sin(theta_[r]) * std::cos(ph), std::sin(theta_[r]) * std::sin(ph),
          std::cos(theta_[r]);
    }
  return X;
}

Packed FastGrid::weighted_projection(const Eigen::VectorXd& g, const Packed& p) const {
  const size_t nalm = size_t(num_packed(L_)), nt = size_t(n_lat_), np = size_t(n_lon_);
  const cmav<size_t, 1> mst(mstart_.data(), {mstart_.size()});
  const auto ones = cmav<double, 1>::build_uniform({nt}, 1.0);
  std::vector<std::complex<double>> alm(nalm);
  std::vector<double> map(nt * np);
  Packed out(Eigen::Index(nalm), 6);
  for (int k = 0; k < 3; ++k) {
    to_alm(p, k, L_, alm);
    ducc0::synthesis_2d(cmav<std::complex<double>, 2>(alm.data(), {1, nalm}), vmav<double, 3>(map.data(), {1, nt, np}),
                        0, size_t(L_), mst, 1, "GL", 0.0, ones, size_t(num_threads()), ducc0::STANDARD);
    Eigen::Map<Eigen::VectorXd>(map.data(), Eigen::Index(map.size())).array() *= g.array();
    // Its analysis on this grid is the exact quadrature, the adjoint of synthesis times the
    // nodes' weights: so this is symmetric, as a preconditioner must be.
    ducc0::analysis_2d(vmav<std::complex<double>, 2>(alm.data(), {1, nalm}), cmav<double, 3>(map.data(), {1, nt, np}),
                       0, size_t(L_), mst, 1, "GL", 0.0, ones, size_t(num_threads()));
    from_alm(alm, k, L_, out);
  }
  return out;
}

#else

struct FastPass::Plan {};

bool fast_pass_available() { return false; }

FastPass::FastPass(const SpherePoints&, int, double) {
  throw std::invalid_argument(
      "this build has no fast pass (built without ducc0's sources): use method 'auto', 'lsf' or 'cg'");
}
FastPass::~FastPass() = default;
MatrixX3d FastPass::synthesize(const Packed&) const { return {}; }
Packed FastPass::analyse(const Eigen::Ref<const MatrixX3d>&) const { return {}; }
Packed FastPass::normal_apply(const Packed&) const { return {}; }
FastGrid::FastGrid(int L, int) : L_(L), n_lat_(0), n_lon_(0) {
  throw std::invalid_argument("this build has no fast transforms (built without ducc0's sources)");
}
MatrixX3d FastGrid::points() const { return {}; }
Packed FastGrid::weighted_projection(const Eigen::VectorXd&, const Packed&) const { return {}; }

#endif

}  // namespace spharm
