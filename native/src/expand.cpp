#include "spharm/expand.hpp"

#include <cmath>
#include <sstream>
#include <stdexcept>
#include <vector>

#include "spharm/basis_pass.hpp"

namespace spharm {

namespace {

constexpr double kPi = 3.14159265358979323846;

void validate(const Eigen::Ref<const MatrixX3d>& V, const Eigen::Ref<const MatrixX3d>& S, int L) {
  if (L < 0) throw std::invalid_argument("degree L must be >= 0");
  if (V.rows() != S.rows()) {
    std::ostringstream os;
    os << "surface has " << V.rows() << " vertices but the sphere map has " << S.rows()
       << " points: they must correspond one to one";
    throw std::invalid_argument(os.str());
  }
  const Eigen::Index K = num_coeffs(L);
  if (S.rows() < K) {
    std::ostringstream os;
    os << "degree " << L << " has " << K << " coefficients per coordinate but only " << S.rows()
       << " points are given; use degree <= " << int(std::floor(std::sqrt(double(S.rows())))) - 1;
    throw std::invalid_argument(os.str());
  }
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
}

// Sums per-thread accumulators into the first.
template <class M>
M reduce(std::vector<M>& parts) {
  for (size_t t = 1; t < parts.size(); ++t) parts[0] += parts[t];
  return parts[0];
}

// Exact least squares over degrees [l_begin, l_end] against right-hand side `rhs_points`
// (N x 3): normal equations accumulated block by block, Cholesky solve.
MatrixX3d solve_band(const SpherePoints& pts, const LegendreTable& table, int l_begin, int l_end,
                     const Eigen::Ref<const MatrixX3d>& rhs_points, const Progress& progress,
                     double p0, double p1) {
  const Eigen::Index k = num_coeffs(l_end) - Eigen::Index(l_begin) * l_begin;
  const int nt = num_threads();
  std::vector<Eigen::MatrixXd> G(nt, Eigen::MatrixXd::Zero(k, k));
  std::vector<MatrixX3d> b(nt, MatrixX3d::Zero(k, 3));
  for_each_basis_block(
      pts, table, l_begin, l_end,
      [&](int tid, Eigen::Index r0, const Eigen::MatrixXd& B) {
        G[tid].selfadjointView<Eigen::Lower>().rankUpdate(B.transpose());
        b[tid].noalias() += B.transpose() * rhs_points.middleRows(r0, B.rows());
      },
      progress, p0, p1);
  Eigen::MatrixXd Gs = reduce(G);
  MatrixX3d bs = reduce(b);
  Eigen::LLT<Eigen::MatrixXd, Eigen::Lower> llt(Gs);
  if (llt.info() != Eigen::Success)
    throw std::invalid_argument(
        "the sphere points do not determine the expansion (rank-deficient sampling: points "
        "coincide or cluster); lower the degree or fix the spherical map");
  return llt.solve(bs);
}

MatrixX3d expand_lsf(const SpherePoints& pts, const LegendreTable& table, int L,
                     const Eigen::Ref<const MatrixX3d>& V, const ExpandOptions& opt,
                     const Progress& progress) {
  const double K = double(num_coeffs(L));
  const double bytes = K * K * 8.0 * (num_threads() + 1);
  if (bytes > opt.max_gram_bytes) {
    std::ostringstream os;
    os << "method 'lsf' at degree " << L << " needs " << bytes / 1e9
       << " GB for its Gram matrices (limit " << opt.max_gram_bytes / 1e9
       << " GB); use method 'auto', 'cg' or 'irf', which stream the basis";
    throw std::invalid_argument(os.str());
  }
  return solve_band(pts, table, 0, L, V, progress, 0, 1);
}

// B^T B P for the three columns of P, one streaming pass.
MatrixX3d normal_apply(const SpherePoints& pts, const LegendreTable& table, int L,
                       const MatrixX3d& P) {
  const int nt = num_threads();
  std::vector<MatrixX3d> acc(nt, MatrixX3d::Zero(P.rows(), 3));
  for_each_basis_block(pts, table, 0, L, [&](int tid, Eigen::Index, const Eigen::MatrixXd& B) {
    const MatrixX3d t = B * P;
    acc[tid].noalias() += B.transpose() * t;
  });
  return reduce(acc);
}

// B^T X for point data X (N x 3).
MatrixX3d analyse(const SpherePoints& pts, const LegendreTable& table, int L,
                  const Eigen::Ref<const MatrixX3d>& X) {
  const int nt = num_threads();
  std::vector<MatrixX3d> acc(nt, MatrixX3d::Zero(num_coeffs(L), 3));
  for_each_basis_block(pts, table, 0, L, [&](int tid, Eigen::Index r0, const Eigen::MatrixXd& B) {
    acc[tid].noalias() += B.transpose() * X.middleRows(r0, B.rows());
  });
  return reduce(acc);
}

// Conjugate gradients on B^T B a = B^T V, each coordinate its own recurrence.
// Returns false if max_iter passed without reaching the tolerance.
bool expand_cg(const SpherePoints& pts, const LegendreTable& table, int L,
               const Eigen::Ref<const MatrixX3d>& V, const ExpandOptions& opt,
               const Progress& progress, ExpandResult& out) {
  const Eigen::Index n = pts.size();
  const MatrixX3d b = analyse(pts, table, L, V);
  MatrixX3d x;
  if (opt.weights.size() == n) {
    x = analyse(pts, table, L, opt.weights.asDiagonal() * V);
  } else {
    x = b * (4 * kPi / double(n));  // uniform quadrature guess
  }
  MatrixX3d r = b - normal_apply(pts, table, L, x);
  MatrixX3d p = r;
  Eigen::Array3d rr = r.colwise().squaredNorm().transpose().array();
  const Eigen::Array3d bnorm = b.colwise().norm().transpose().array().max(1e-300);
  int it = 0;
  auto rel = [&]() { return (rr.sqrt() / bnorm).maxCoeff(); };
  while (rel() > opt.cg_tol && it < opt.cg_max_iter) {
    report(progress, std::log(std::max(rel(), 1e-300)) / std::log(opt.cg_tol));
    const MatrixX3d q = normal_apply(pts, table, L, p);
    for (int j = 0; j < 3; ++j) {
      if (rr[j] == 0) continue;
      const double alpha = rr[j] / p.col(j).dot(q.col(j));
      x.col(j) += alpha * p.col(j);
      r.col(j) -= alpha * q.col(j);
      const double rr_new = r.col(j).squaredNorm();
      p.col(j) = r.col(j) + (rr_new / rr[j]) * p.col(j);
      rr[j] = rr_new;
    }
    ++it;
  }
  out.coeffs = x;
  out.iterations = it;
  out.relative_residual = rel();
  out.method_used = ExpandMethod::Cg;
  return out.relative_residual <= opt.cg_tol;
}

// The paper's IRF: degrees [0, L0] first, then bands of `band` degrees fitted to the
// residual. Each band's pass also applies the previous band's update to the residual, so
// one sweep costs one basis pass per band.
MatrixX3d expand_irf(const SpherePoints& pts, const LegendreTable& table, int L,
                     const Eigen::Ref<const MatrixX3d>& V, const ExpandOptions& opt,
                     const Progress& progress) {
  if (opt.irf_band < 1) throw std::invalid_argument("irf band must be >= 1 degree");
  if (opt.irf_passes < 1) throw std::invalid_argument("irf passes must be >= 1");
  const int L0 = std::max(0, std::min(opt.irf_initial_degree, L));
  std::vector<std::pair<int, int>> bands{{0, L0}};
  for (int l = L0 + 1; l <= L; l += opt.irf_band) bands.push_back({l, std::min(L, l + opt.irf_band - 1)});

  const int nt = num_threads();
  MatrixX3d a = MatrixX3d::Zero(num_coeffs(L), 3);
  MatrixX3d r = V;  // residual, updated lazily (see `pending`)
  int pending = -1;  // band whose update is not yet subtracted from r
  MatrixX3d pending_delta;
  const double steps = double(bands.size()) * opt.irf_passes;
  for (int pass = 0; pass < opt.irf_passes; ++pass) {
    for (size_t j = 0; j < bands.size(); ++j) {
      const auto [lb, le] = bands[j];
      const Eigen::Index kb0 = Eigen::Index(lb) * lb, kb = num_coeffs(le) - kb0;
      int gen_lo = lb, gen_hi = le;
      if (pending >= 0) {
        gen_lo = std::min(gen_lo, bands[pending].first);
        gen_hi = std::max(gen_hi, bands[pending].second);
      }
      const Eigen::Index g0 = Eigen::Index(gen_lo) * gen_lo;
      Eigen::Index pk0 = 0, pk = 0;
      if (pending >= 0) {
        pk0 = Eigen::Index(bands[pending].first) * bands[pending].first;
        pk = num_coeffs(bands[pending].second) - pk0;
      }
      std::vector<Eigen::MatrixXd> G(nt, Eigen::MatrixXd::Zero(kb, kb));
      std::vector<MatrixX3d> rhs(nt, MatrixX3d::Zero(kb, 3));
      const double done = double(pass * bands.size() + j);
      for_each_basis_block(
          pts, table, gen_lo, gen_hi,
          [&](int tid, Eigen::Index r0, const Eigen::MatrixXd& B) {
            auto rb = r.middleRows(r0, B.rows());
            if (pk > 0) rb.noalias() -= B.middleCols(pk0 - g0, pk) * pending_delta;
            const auto Bb = B.middleCols(kb0 - g0, kb);
            G[tid].selfadjointView<Eigen::Lower>().rankUpdate(Bb.transpose());
            rhs[tid].noalias() += Bb.transpose() * rb;
          },
          progress, done / steps, (done + 1) / steps);
      Eigen::LLT<Eigen::MatrixXd, Eigen::Lower> llt(reduce(G));
      if (llt.info() != Eigen::Success)
        throw std::invalid_argument(
            "the sphere points do not determine the expansion (rank-deficient sampling); "
            "lower the degree or fix the spherical map");
      pending_delta = llt.solve(reduce(rhs));
      a.middleRows(kb0, kb) += pending_delta;
      pending = int(j);
    }
  }
  return a;
}

}  // namespace

ExpandMethod parse_expand_method(const std::string& name) {
  if (name == "auto") return ExpandMethod::Auto;
  if (name == "lsf") return ExpandMethod::Lsf;
  if (name == "irf") return ExpandMethod::Irf;
  if (name == "cg") return ExpandMethod::Cg;
  throw std::invalid_argument("unknown expansion method '" + name +
                              "': choose 'auto', 'lsf', 'irf' or 'cg'");
}

std::string to_string(ExpandMethod m) {
  switch (m) {
    case ExpandMethod::Auto: return "auto";
    case ExpandMethod::Lsf: return "lsf";
    case ExpandMethod::Irf: return "irf";
    case ExpandMethod::Cg: return "cg";
  }
  return "?";
}

ExpandResult expand(const Eigen::Ref<const MatrixX3d>& V, const Eigen::Ref<const MatrixX3d>& S,
                    int L, const ExpandOptions& opt, const Progress& progress) {
  validate(V, S, L);
  if (opt.weights.size() != 0 && opt.weights.size() != S.rows())
    throw std::invalid_argument("weights must have one entry per sphere point");
  const SpherePoints pts(S);
  const LegendreTable table(L);
  ExpandResult out;
  switch (opt.method) {
    case ExpandMethod::Lsf:
      out.coeffs = expand_lsf(pts, table, L, V, opt, progress);
      out.method_used = ExpandMethod::Lsf;
      break;
    case ExpandMethod::Irf:
      out.coeffs = expand_irf(pts, table, L, V, opt, progress);
      out.method_used = ExpandMethod::Irf;
      out.iterations = opt.irf_passes;
      break;
    case ExpandMethod::Cg:
      expand_cg(pts, table, L, V, opt, progress, out);
      break;
    case ExpandMethod::Auto: {
      // Small problems: the direct solve is both exact and quick.
      const double K = double(num_coeffs(L));
      if (K <= 256) {
        out.coeffs = expand_lsf(pts, table, L, V, opt, progress);
        out.method_used = ExpandMethod::Lsf;
        break;
      }
      if (!expand_cg(pts, table, L, V, opt, progress, out) &&
          K * K * 8.0 * (num_threads() + 1) <= opt.max_gram_bytes) {
        out.coeffs = expand_lsf(pts, table, L, V, opt, progress);
        out.method_used = ExpandMethod::Lsf;
        out.relative_residual = 0;
      }
      break;
    }
  }
  return out;
}

}  // namespace spharm
