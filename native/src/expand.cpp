#include "spharm/expand.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <vector>

#include "spharm/basis_pass.hpp"
#include "spharm/fast_pass.hpp"
#include "spharm/gram.hpp"
#include "spharm/sphere_grid.hpp"

namespace spharm {

namespace {

using constants::kPi;
// Rows per Gram update: rank-512 products run near GEMM speed (a 16-row update of a
// 7396^2 Gram matrix is memory bound and ~10x slower).
constexpr Eigen::Index kGramRows = 512;

// Distinct rows of S (exact comparison).
Eigen::Index count_distinct(const Eigen::Ref<const MatrixX3d>& S) {
  std::vector<Eigen::Index> idx(S.rows());
  std::iota(idx.begin(), idx.end(), Eigen::Index(0));
  auto row = [&](Eigen::Index i) { return std::array<double, 3>{S(i, 0), S(i, 1), S(i, 2)}; };
  std::sort(idx.begin(), idx.end(), [&](Eigen::Index a, Eigen::Index b) { return row(a) < row(b); });
  Eigen::Index n = S.rows() > 0 ? 1 : 0;
  for (std::size_t k = 1; k < idx.size(); ++k) n += row(idx[k]) != row(idx[k - 1]);
  return n;
}

void validate(const Eigen::Ref<const MatrixX3d>& V, const Eigen::Ref<const MatrixX3d>& S, int L) {
  if (L < 0) throw std::invalid_argument("degree L must be >= 0");
  if (V.rows() != S.rows()) {
    std::ostringstream os;
    os << "surface has " << V.rows() << " vertices but the sphere map has " << S.rows()
       << " points: they must correspond one to one";
    throw std::invalid_argument(os.str());
  }
  // Fewer (distinct) points than coefficients leave the fit undetermined for every method;
  // the message names the highest degree the points do determine.
  const Eigen::Index K = num_coeffs(L);
  auto refuse_count = [&](Eigen::Index n, const char* what) {
    std::ostringstream os;
    os << "degree " << L << " has " << K << " coefficients per coordinate but only " << n << what
       << "; use degree <= " << int(std::floor(std::sqrt(double(n)))) - 1;
    throw std::invalid_argument(os.str());
  };
  if (S.rows() < K) refuse_count(S.rows(), " points are given");
  if (!V.allFinite()) throw std::invalid_argument("surface vertices contain NaN or Inf");
  if (!S.allFinite()) throw std::invalid_argument("sphere points contain NaN or Inf");
  for (Eigen::Index i = 0; i < S.rows(); ++i) {
    const double r = S.row(i).norm();
    if (std::abs(r - 1) > 1e-6) {
      std::ostringstream os;
      os << "sphere point " << i << " has norm " << r
         << "; sphere points must be unit vectors (divide by their norms)";
      throw std::invalid_argument(os.str());
    }
  }
  const Eigen::Index distinct = count_distinct(S);
  if (distinct < K) refuse_count(distinct, " distinct sphere points are given (points coincide)");
}


// lsf memory: the Gram matrix in double plus its single-precision factor.
double gram_bytes(int L) {
  const double K = double(num_coeffs(L));
  return K * K * 12.0;
}

// Cost of the direct solve (the moments pass with B^T V, Gram matrix, factor and refinement)
// in units of one CG pass over the N points, from single-thread CPU times at L = 85 on 60K and
// 134K points (bench/results/expand_compare.md, "auto's cost model"). Only the ratios matter
// (both scale alike on 2 cores).
double lsf_cost_in_passes(Eigen::Index N, int L) {
  const double n = double(N), K = double(num_coeffs(L));
  const double pass = 8.7e-10 * n * K;
  const double lsf = 3.9e-10 * n * double(num_packed(2 * L)) + 4.1e-11 * (2 * L + 1) * K * K +
                     3.1e-12 * K * K * K;
  return lsf / pass;
}

// Exact least squares over all degrees <= L: the normal equations G a = b (b = B^T V) with
// the Gram matrix from the points' moments (gram.hpp), solved to cg_tol. b_known = nullptr:
// b comes from the moments' pass.
void expand_lsf(const SpherePoints& pts, const Eigen::Ref<const MatrixX3d>& V, int L, const Packed* b_known,
                const ExpandOptions& opt, const Progress& progress, ExpandResult& out) {
  if (gram_bytes(L) > opt.max_gram_bytes) {
    std::ostringstream os;
    os << "method 'lsf' at degree " << L << " needs " << gram_bytes(L) / 1e9
       << " GB for its Gram matrix (limit " << opt.max_gram_bytes / 1e9
       << " GB); use method 'auto', 'cg' or 'irf', which stream the basis";
    throw std::invalid_argument(os.str());
  }
  Packed b;
  const Eigen::MatrixXd G = b_known ? gram_matrix(pts, L, sub_progress(progress, 0, 0.6))
                                    : gram_matrix(pts, L, V, b, sub_progress(progress, 0, 0.6));
  if (b_known) b = *b_known;
  report(progress, 0.65);
  const LeastSquares x =
      solve_least_squares(G, to_gram_order(b, L), V.colwise().squaredNorm().transpose().array(), L, opt.cg_tol);
  out.coeffs = unpack(from_gram_order(x.solve.x, L), L);
  out.iterations = x.solve.iterations;
  out.relative_residual = x.solve.relative_residual;
  out.regularization = x.regularization;
  out.method_used = ExpandMethod::Lsf;
}


// Preconditioner for the normal equations: for points of density rho (per unit area),
// B^T B ~ T_rho (the band-limited projection of multiplication by rho), so
// M = T_{1/rho} ~ (B^T B)^{-1} when rho varies slowly. rho is the point measure low-pass
// filtered at degree `smooth_degree` (a cheap pass), 1/rho is applied on an exact
// Gauss-Legendre grid: O(L^3) per application against O(N L^2) for a pass over the points.
class DensityPreconditioner {
 public:
  DensityPreconditioner(const SpherePoints& pts, int L, int smooth_degree) {
    // ducc0's transforms where built (the same grid and operator, faster), else SphereGrid's.
    if (fast_pass_available())
      fast_grid_.emplace(L, 2 * L + smooth_degree);
    else
      grid_.emplace(L, 2 * L + smooth_degree);
    const int Lg = std::min(L, smooth_degree);
    const LegendreTable tg(Lg);
    Packed rho = Packed::Zero(num_packed(Lg), 6);
    const auto mom = moments(pts, tg);
    rho.col(0) = mom.col(0);
    rho.col(3) = mom.col(1);
    // A smooth taper of the degrees keeps the filtered density free of ringing.
    for (int m = 0; m <= Lg; ++m)
      for (int l = m; l <= Lg; ++l) {
        const double t = double(l) / (Lg + 1);
        rho.row(packed_offset(Lg, m) + (l - m)) *= (1 - t * t) * (1 - t * t);
      }
    const MatrixX3d g = fast_grid_ ? fast_grid_->points() : grid_->points();
    const Eigen::VectorXd r = synthesize(SpherePoints(g), tg, rho).col(0);
    const double mean = double(pts.size()) / (4 * kPi);
    min_relative_density_ = r.minCoeff() / mean;
    inv_rho_ = r.array().max(0.05 * mean).inverse().matrix();
  }
  // The filtered density's minimum over the sphere, relative to its mean.
  double min_relative_density() const { return min_relative_density_; }
  Packed apply(const Packed& p) const {
    if (fast_grid_) return fast_grid_->weighted_projection(inv_rho_, p);
    return grid_->integrate(inv_rho_.asDiagonal() * grid_->synthesize(p));
  }

 private:
  std::optional<SphereGrid> grid_;
  std::optional<FastGrid> fast_grid_;
  Eigen::VectorXd inv_rho_;
  double min_relative_density_;
};


// Whether the fast CG, with relative residuals `history` so far, can still reduce log(rel) by
// `need` within `passes_left` iterations, at the rate of its last iterations. With
// `decelerating` (uneven samplings, where CG slows down window after window and then never
// gets there: Praun-Hoppe maps), that rate is taken to keep worsening as it did against the
// window before (log-rate shrinking by that ratio per window), which gives up within a few
// iterations where the plain projection takes dozens to see it. Quasi-uniform samplings
// (random points with few per coefficient) slow down early too but then converge: the plain
// projection, over the last 4 iterations.
bool fast_may_finish(const std::vector<double>& history, double need, double passes_left, bool decelerating) {
  const int it = int(history.size());
  const int w = decelerating ? 3 : std::min(it - 1, 4);
  if (it < w + 1) return true;
  const double last = std::log(history[it - 1] / history[it - 1 - w]) / w;  // log-rate
  if (!(last < 0)) return false;
  double q = 1;
  // (The first iteration starts from rel = 1, not from a window's rate: skipped.)
  if (decelerating && it >= 2 * w + 1) {
    const double prev = std::log(history[it - 1 - w] / history[it - 1 - 2 * w]) / w;
    if (prev < 0) q = std::min(1.0, last / prev);
  }
  const double g = std::pow(q, 1.0 / w);  // per iteration
  const double reach = g < 1 ? g * (1 - std::pow(g, passes_left)) / (1 - g) : passes_left;
  return -last * reach >= need;
}

// Cost of one fast iteration (fast_pass.hpp: B^T B p for the three coordinates) in units of
// one streaming CG pass, fitted to the two passes' 2-thread CPU times at L = 85 on 20K and
// 134K points (bench/results/expand_peers.md, "the fast pass's cost model").
double fast_cost_in_passes(Eigen::Index N, int L) {
  const double n = double(N), K = double(num_coeffs(L)), l1 = L + 1.0;
  return (1.8e-7 * n + 1.4e-8 * l1 * l1 * l1) / (8.7e-10 * n * K);
}

// Preconditioned conjugate gradients on B^T B a = B^T V, one pass `apply` (B^T B, streaming or
// fast) per iteration. With pass_budget > 0 it gives up as soon as the observed convergence
// rate projects more passes still to go than that (auto then takes another method). With V
// (the fast passes, which cannot reach cg_tol where the transforms' accuracy limits them) it
// also stops once r^T M r, the error's B^T B-norm as far as M ~ (B^T B)^-1, which is the
// excess of ||V - B a||^2 over its least-squares minimum, is below fast_excess of
// ||V - B a||^2 = ||V||^2 - a.b - a.r (r = b - B^T B a) in every coordinate. Returns whether
// it converged (to cg_tol, or so).
template <class Apply>
bool expand_cg(int L, const Packed& b, Apply&& apply, const DensityPreconditioner& M,
               const MatrixX3d* V, const ExpandOptions& opt, const Progress& progress,
               double pass_budget, bool decelerating, ExpandResult& out) {
  report(progress, 0);
  const MatrixX3d bu = unpack(b, L);
  Eigen::Array<double, 1, 3> v2 = Eigen::Array<double, 1, 3>::Zero();
  if (V) v2 = V->colwise().squaredNorm().array();
  bool excess_met = false;
  std::vector<double> history;  // relative residual after each iteration
  const PcgResult cg = pcg(
      bu, [&](const MatrixX3d& p) { return unpack(apply(pack(p, L)), L); },
      [&](const MatrixX3d& r) { return unpack(M.apply(pack(r, L)), L); }, opt.cg_tol, opt.cg_max_iter,
      [&](int it, double rel, const MatrixX3d& x, const MatrixX3d& r, const Eigen::Array<double, 1, 3>& rz) {
        report(progress, std::log(std::max(rel, 1e-300)) / std::log(opt.cg_tol));
        // The log-reduction of rel still needed: to cg_tol, or (fast) to the excess bound,
        // rz falling as the residual's square.
        double need = std::log(rel / opt.cg_tol);
        if (V) {
          const Eigen::Array<double, 1, 3> res2 =
              v2 - x.cwiseProduct(bu).colwise().sum().array() - x.cwiseProduct(r).colwise().sum().array();
          excess_met = (rz <= opt.fast_excess * res2).all();
          if (excess_met) return false;
          need = std::min(need, 0.5 * (rz / (opt.fast_excess * res2.max(1e-300))).log().maxCoeff());
        }
        history.push_back(rel);
        if (pass_budget <= 0 || it < 2) return true;
        if (!V) {
          // The streaming rule: the mean rate since the start (rel started at 1) against the
          // whole budget, as tuned.
          const double rate = std::pow(rel, 1.0 / it);
          return rate < 1 && need / -std::log(rate) <= pass_budget;
        }
        return fast_may_finish(history, need, pass_budget - it, decelerating);
      });
  out.coeffs = cg.x;
  out.iterations = cg.iterations;
  out.relative_residual = cg.relative_residual;
  out.method_used = V ? ExpandMethod::Fast : ExpandMethod::Cg;
  return cg.converged || excess_met;
}

int smooth_degree(int L) { return std::max(4, std::min(32, L / 3)); }

// cg through the streaming passes.
bool expand_cg_streaming(const SpherePoints& pts, const LegendreTable& table, int L, const Packed& b,
                         const DensityPreconditioner& M, const ExpandOptions& opt, const Progress& progress,
                         double pass_budget, ExpandResult& out) {
  return expand_cg(
      L, b, [&](const Packed& p) { return normal_apply(pts, table, p); }, M, nullptr, opt, progress,
      pass_budget, false, out);
}

// cg through the fast passes; pass_budget counts fast iterations.
bool expand_fast(const SpherePoints& pts, const Eigen::Ref<const MatrixX3d>& V, int L, const DensityPreconditioner& M,
                 const ExpandOptions& opt, const Progress& progress, double pass_budget, ExpandResult& out) {
  // Where the preconditioner's density falls below half the mean somewhere, the sampling is
  // uneven at scales it models only in part.
  constexpr double kUneven = 0.5;
  const FastPass fast(pts, L, opt.fast_eps);
  const MatrixX3d Vc = V;
  return expand_cg(
      L, fast.analyse(V), [&](const Packed& p) { return fast.normal_apply(p); }, M, &Vc, opt, progress,
      pass_budget, M.min_relative_density() < kUneven, out);
}

// The paper's IRF: degrees [0, L0] first, then bands of `band` degrees fitted to the
// residual of all before (block Gauss-Seidel over degree bands). Each band's pass also
// applies the previous band's update to the residual, so a sweep costs one basis pass per
// band; sweeps repeat until the residual norm drops by less than irf_tol over a sweep.
MatrixX3d expand_irf(const SpherePoints& pts, const LegendreTable& table, int L,
                     const Eigen::Ref<const MatrixX3d>& V, const ExpandOptions& opt,
                     const Progress& progress, int& sweeps) {
  const int L0 = std::max(0, std::min(opt.irf_initial_degree, L));
  std::vector<std::pair<int, int>> bands{{0, L0}};
  for (int l = L0 + 1; l <= L; l += opt.irf_band) bands.push_back({l, std::min(L, l + opt.irf_band - 1)});

  const int nt = num_threads();
  MatrixX3d a = MatrixX3d::Zero(num_coeffs(L), 3);
  MatrixX3d r = V;   // residual, updated lazily (see `pending`)
  int pending = -1;  // band whose update is not yet subtracted from r
  MatrixX3d pending_delta;
  double last_norm = -1;
  sweeps = 0;
  for (int pass = 0; pass < opt.irf_passes; ++pass) {
    for (size_t j = 0; j < bands.size(); ++j) {
      const auto [lb, le] = bands[j];
      const Eigen::Index kb0 = Eigen::Index(lb) * lb, kb = num_coeffs(le) - kb0;
      int gen_lo = lb, gen_hi = le;
      Eigen::Index pk0 = 0, pk = 0;
      if (pending >= 0) {
        gen_lo = std::min(gen_lo, bands[pending].first);
        gen_hi = std::max(gen_hi, bands[pending].second);
        pk0 = Eigen::Index(bands[pending].first) * bands[pending].first;
        pk = num_coeffs(bands[pending].second) - pk0;
      }
      const Eigen::Index g0 = Eigen::Index(gen_lo) * gen_lo;
      std::vector<Eigen::MatrixXd> G(nt, Eigen::MatrixXd::Zero(kb, kb));
      std::vector<MatrixX3d> rhs(nt, MatrixX3d::Zero(kb, 3));
      std::vector<double> rnorm(nt, 0.0);
      // Progress assumes the sweep budget; convergence usually ends earlier.
      const double steps = double(bands.size()) * opt.irf_passes, done = double(pass * bands.size() + j);
      for_each_basis_block(
          pts, table, gen_lo, gen_hi,
          [&](int tid, Eigen::Index r0, const Eigen::MatrixXd& B) {
            auto rb = r.middleRows(r0, B.rows());
            if (pk > 0) rb.noalias() -= B.middleCols(pk0 - g0, pk) * pending_delta;
            if (j == 0) rnorm[tid] += rb.squaredNorm();  // residual after the last full sweep
            const auto Bb = B.middleCols(kb0 - g0, kb);
            G[tid].selfadjointView<Eigen::Lower>().rankUpdate(Bb.transpose());
            rhs[tid].noalias() += Bb.transpose() * rb;
          },
          progress, done / steps, (done + 1) / steps, kGramRows);
      const MatrixX3d rhs_sum = reduce(rhs);
      pending_delta = solve_spd(reduce(G), rhs_sum);
      a.middleRows(kb0, kb) += pending_delta;
      pending = int(j);
      if (j == 0 && pass > 0) {
        const double norm = std::sqrt(reduce(rnorm));
        const bool settled = last_norm > 0 && (last_norm - norm) <= opt.irf_tol * norm;
        last_norm = norm;
        if (settled) return a;  // this band-0 refit is still an improvement: keep it
      }
    }
    sweeps = pass + 1;
  }
  return a;
}

}  // namespace

void ExpandOptions::validate() const {
  auto refuse = [](const char* name, const std::string& rule, double value) {
    std::ostringstream os;
    os << "expand option " << name << " must be " << rule << ", got " << value;
    throw std::invalid_argument(os.str());
  };
  if (irf_initial_degree < 0) refuse("irf_initial_degree", ">= 0", irf_initial_degree);
  if (irf_band < 1) refuse("irf_band", ">= 1", irf_band);
  if (irf_passes < 1) refuse("irf_passes", ">= 1", irf_passes);
  if (!(irf_tol >= 0) || !std::isfinite(irf_tol)) refuse("irf_tol", "a finite number >= 0", irf_tol);
  if (!(cg_tol > 0) || !std::isfinite(cg_tol)) refuse("cg_tol (Python: tol)", "a finite number > 0", cg_tol);
  if (cg_max_iter < 1) refuse("cg_max_iter (Python: max_iter)", ">= 1", cg_max_iter);
  if (!(fast_eps >= 1e-14 && fast_eps <= 1e-1)) refuse("fast_eps", "in [1e-14, 1e-1]", fast_eps);
  if (!(fast_excess > 0 && fast_excess < 1)) refuse("fast_excess", "in (0, 1)", fast_excess);
  // +inf is allowed: no limit.
  if (!(max_gram_bytes > 0)) refuse("max_gram_bytes (Python: max_gram_gb)", "> 0", max_gram_bytes);
}

ExpandMethod parse_expand_method(const std::string& name) {
  if (name == "auto") return ExpandMethod::Auto;
  if (name == "lsf") return ExpandMethod::Lsf;
  if (name == "irf") return ExpandMethod::Irf;
  if (name == "cg") return ExpandMethod::Cg;
  if (name == "fast") return ExpandMethod::Fast;
  throw std::invalid_argument("unknown expansion method '" + name +
                              "': choose 'auto', 'lsf', 'irf', 'cg' or 'fast'");
}

std::string to_string(ExpandMethod m) {
  switch (m) {
    case ExpandMethod::Auto: return "auto";
    case ExpandMethod::Lsf: return "lsf";
    case ExpandMethod::Irf: return "irf";
    case ExpandMethod::Cg: return "cg";
    case ExpandMethod::Fast: return "fast";
  }
  return "?";
}

ExpandResult expand(const Eigen::Ref<const MatrixX3d>& V, const Eigen::Ref<const MatrixX3d>& S,
                    int L, const ExpandOptions& opt, const Progress& progress) {
  opt.validate();
  validate(V, S, L);
  const SpherePoints pts(S);
  const LegendreTable table(L);
  ExpandResult out;
  if (opt.method == ExpandMethod::Irf) {
    out.coeffs = expand_irf(pts, table, L, V, opt, progress, out.iterations);
    out.method_used = ExpandMethod::Irf;
    return out;
  }
  switch (opt.method) {
    case ExpandMethod::Lsf:
      expand_lsf(pts, V, L, nullptr, opt, progress, out);
      break;
    case ExpandMethod::Cg:
      expand_cg_streaming(pts, table, L, analyse(pts, table, V), DensityPreconditioner(pts, L, smooth_degree(L)),
                          opt, progress, 0, out);
      break;
    case ExpandMethod::Fast:
      expand_fast(pts, V, L, DensityPreconditioner(pts, L, smooth_degree(L)), opt, progress, 0, out);
      break;
    default: {
      // Costs in streaming passes. The fast passes run first (where built) while the
      // iterations their observed rate projects cost less than the exact methods would.
      // Then CG runs while the passes its observed rate projects cost less than the direct
      // solve (quasi-uniform maps: 4-10 passes); uneven samplings hand over to it. Where the
      // direct solve costs less than a typical CG run, 7 passes (low degrees, many points),
      // CG is not worth a try.
      const bool lsf_fits = gram_bytes(L) <= opt.max_gram_bytes;
      const double lsf = lsf_fits ? lsf_cost_in_passes(S.rows(), L) : 0;
      const double exact = lsf_fits ? lsf : double(opt.cg_max_iter);
      // Built only where an iterative method runs (not for the small direct solve), once.
      std::optional<DensityPreconditioner> M;
      bool fast_tried = false;
      if (fast_pass_available()) {
        const double budget = exact / fast_cost_in_passes(S.rows(), L);
        // Fewer than the dozen iterations random points take: not worth a try.
        fast_tried = budget >= 12;
        if (fast_tried) {
          M.emplace(pts, L, smooth_degree(L));
          if (expand_fast(pts, V, L, *M, opt, sub_progress(progress, 0, 0.5), budget, out)) break;
        }
      }
      // Where the fast CG gave up, the streaming one (the same iterates) would too.
      if (lsf_fits && (lsf < 7 || fast_tried)) {
        expand_lsf(pts, V, L, nullptr, opt, progress, out);
        break;
      }
      const Packed b = analyse(pts, table, V);  // B^T V, shared with lsf if CG hands over
      if (!M) M.emplace(pts, L, smooth_degree(L));
      if (!expand_cg_streaming(pts, table, L, b, *M, opt, progress, lsf, out) && lsf_fits)
        expand_lsf(pts, V, L, &b, opt, progress, out);
      break;
    }
  }
  return out;
}

}  // namespace spharm
