// Units for expansion and reconstruction: exact recovery of band-limited data by every
// method, truncation, sampling-mesh counts, the paper's error measures.
#include <gtest/gtest.h>

#include <functional>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "spharm/basis_pass.hpp"
#include "spharm/expand.hpp"
#include "spharm/gram.hpp"
#include "spharm/reconstruct.hpp"
#include "spharm/sampling.hpp"

namespace {

spharm::MatrixX3d random_sphere(int n, unsigned seed) {
  std::mt19937 g(seed);
  std::normal_distribution<double> d;
  spharm::MatrixX3d S(n, 3);
  for (int i = 0; i < n; ++i) {
    Eigen::RowVector3d v(d(g), d(g), d(g));
    S.row(i) = v.normalized();
  }
  return S;
}

}  // namespace

TEST(Expand, EveryMethodRecoversBandLimitedData) {
  const int L = 12;
  const spharm::MatrixX3d S = random_sphere(900, 1);
  const spharm::MatrixX3d a = spharm::MatrixX3d::Random(spharm::num_coeffs(L), 3);
  const spharm::MatrixX3d V = spharm::reconstruct_real(a, S);
  for (auto m : {spharm::ExpandMethod::Lsf, spharm::ExpandMethod::Irf, spharm::ExpandMethod::Cg,
                 spharm::ExpandMethod::Auto}) {
    spharm::ExpandOptions o;
    o.method = m;
    o.irf_tol = 1e-14;
    o.irf_passes = 1000;
    const auto r = spharm::expand(V, S, L, o);
    EXPECT_LT((r.coeffs - a).cwiseAbs().maxCoeff(), 1e-8) << spharm::to_string(m);
  }
}

TEST(Expand, TruncatedReconstructionDropsHighDegrees) {
  const int L = 6;
  const spharm::MatrixX3d S = random_sphere(200, 2);
  spharm::MatrixX3d a = spharm::MatrixX3d::Random(spharm::num_coeffs(L), 3);
  const spharm::MatrixX3d low = spharm::reconstruct_real(a, S, 3);
  a.bottomRows(spharm::num_coeffs(L) - spharm::num_coeffs(3)).setZero();
  EXPECT_LT((low - spharm::reconstruct_real(a, S)).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_THROW(spharm::reconstruct_real(a, S, L + 1), std::invalid_argument);
}

TEST(Expand, RefusesTooFewPointsAndNonUnitSpheres) {
  const spharm::MatrixX3d S = random_sphere(20, 3);
  EXPECT_THROW(spharm::expand(S, S, 5), std::invalid_argument);
  EXPECT_THROW(spharm::expand(S, S * 2.0, 2), std::invalid_argument);
  EXPECT_THROW(spharm::parse_expand_method("fft"), std::invalid_argument);
}

TEST(Sampling, CountsAndErrorMeasures) {
  for (int k = 0; k <= 3; ++k) {
    const auto m = spharm::icosphere(k);
    EXPECT_EQ(m.V.rows(), 10 * (1 << (2 * k)) + 2);
    EXPECT_EQ(m.F.rows(), 20 * (1 << (2 * k)));
  }
  const auto g = spharm::latlong_grid(5, 8);
  EXPECT_EQ(g.V.rows(), 3 * 8 + 2);
  spharm::MatrixX3d V(2, 3), R(2, 3);
  V << 0, 0, 0, 2, 1, 1;  // bounding box longest side 2
  R << 0, 0, 1, 2, 1, 1;
  const auto e = spharm::reconstruction_error(V, R);
  EXPECT_DOUBLE_EQ(e.max, 0.5);
  EXPECT_DOUBLE_EQ(e.rms, std::sqrt(0.125));
  EXPECT_DOUBLE_EQ(spharm::compression_ratio(100002, 85), 100002.0 * 3 / (7396.0 * 6));
}

TEST(Gram, MomentGramEqualsTheSumOverPoints) {
  // Oracle: B^T B accumulated point by point from the real basis, permuted to gram order.
  for (int L : {0, 1, 7}) {
    const spharm::MatrixX3d S = random_sphere(300, 11 + L);
    const Eigen::Index K = spharm::num_coeffs(L);
    const spharm::LegendreTable t(L);
    const spharm::SpherePoints pts(S);
    Eigen::MatrixXd B(S.rows(), K);
    spharm::real_basis_block(t, pts.z.data(), pts.sint.data(), pts.cphi.data(), pts.sphi.data(),
                             S.rows(), B.data(), S.rows());
    Eigen::VectorXi to_gram(K);  // real index -> gram index
    for (Eigen::Index k = 0; k < K; ++k) {
      spharm::MatrixX3d e = spharm::MatrixX3d::Zero(K, 3);
      e(k, 0) = 1;
      Eigen::Index g;
      spharm::to_gram_order(spharm::pack(e, L), L).col(0).maxCoeff(&g);
      to_gram(k) = int(g);
    }
    const Eigen::MatrixXd direct = B.transpose() * B;
    const Eigen::MatrixXd G = spharm::gram_matrix(pts, L);
    double err = 0;
    for (Eigen::Index i = 0; i < K; ++i)
      for (Eigen::Index j = 0; j < K; ++j) {
        const Eigen::Index gi = std::max(to_gram(i), to_gram(j)), gj = std::min(to_gram(i), to_gram(j));
        err = std::max(err, std::abs(G(gi, gj) - direct(i, j)));  // lower triangle
      }
    EXPECT_LT(err, 1e-11 * direct.diagonal().maxCoeff()) << "L = " << L;
  }
}

TEST(Gram, MomentsPassAlsoGivesTheAnalysisOfTheSurface) {
  // The fused pass (moments at degree 2L and B^T X at L from one recurrence) against the
  // separate passes: analyse (stored basis blocks, per-order GEMMs) and moments alone.
  for (int L : {0, 3, 12}) {
    const spharm::MatrixX3d S = random_sphere(700, 40 + L);
    const spharm::MatrixX3d X = spharm::MatrixX3d::Random(S.rows(), 3);
    const spharm::SpherePoints pts(S);
    const spharm::LegendreTable t2(2 * L), t(L);
    spharm::Packed bx;
    const auto mom = spharm::moments(pts, t2, X, L, bx);
    const spharm::Packed ref = spharm::analyse(pts, t, X);
    EXPECT_LT((bx - ref).cwiseAbs().maxCoeff(), 1e-12 * ref.cwiseAbs().maxCoeff()) << "L = " << L;
    EXPECT_LT((mom - spharm::moments(pts, t2)).cwiseAbs().maxCoeff(), 1e-12 * mom.cwiseAbs().maxCoeff());
  }
}

TEST(Gram, SolveIsExactWhereWellConditionedAndTheTikhonovSolutionWhereNot) {
  // A symmetric matrix of gram size (L = 13) with chosen eigenvalues. kappa = 10: the exact
  // answer. kappa = 1e10 (beyond any single-precision factor): the solution of
  // (G + mu s D) x = b with s the mean diagonal and D = l(l+1)/(L(L+1)), against a dense
  // double LDLT of that matrix.
  const int L = 13, K = spharm::num_coeffs(L);
  std::mt19937 g(5);
  std::normal_distribution<double> d;
  Eigen::MatrixXd A(K, K);
  for (int i = 0; i < K; ++i)
    for (int j = 0; j < K; ++j) A(i, j) = d(g);
  const Eigen::MatrixXd Q = Eigen::HouseholderQR<Eigen::MatrixXd>(A).householderQ();
  Eigen::VectorXd ev(K);
  for (int i = 0; i < K; ++i) ev[i] = std::pow(10.0, -10.0 * i / (K - 1));
  spharm::MatrixX3d deg(K, 3);  // degree of each real index, then in gram order
  for (int l = 0; l <= L; ++l) deg.middleRows(l * l, 2 * l + 1).setConstant(double(l) * (l + 1) / (L * (L + 1.0)));
  const Eigen::VectorXd D = spharm::to_gram_order(spharm::pack(deg, L), L).col(0);
  for (double floor : {0.1, 0.0}) {
    const Eigen::MatrixXd G = Q * ev.cwiseMax(floor).asDiagonal() * Q.transpose();
    const spharm::MatrixX3d x = spharm::MatrixX3d::Random(K, 3), b = G * x;
    const Eigen::Array3d vtv = Eigen::Array3d::Constant(1e3);
    const auto sol = spharm::solve_least_squares(G, b, vtv, L, 1e-11);
    if (floor > 0) {
      EXPECT_EQ(sol.regularization, 0);
      EXPECT_GT(sol.solve.iterations, 0);
      EXPECT_LT((sol.solve.x - x).norm() / x.norm(), 1e-9);
    } else {
      ASSERT_GT(sol.regularization, 0);
      const Eigen::MatrixXd P = G + (sol.regularization * G.diagonal().mean()) * Eigen::MatrixXd(D.asDiagonal());
      const spharm::MatrixX3d oracle = P.ldlt().solve(b);
      EXPECT_LT((sol.solve.x - oracle).norm() / oracle.norm(), 1e-8);
    }
  }
}

TEST(Expand, IllConditionedSamplingGetsTheRegularisedFitNotARefusal) {
  // Points only outside a polar cap (a map whose density drops to nothing there): enough
  // points for degree L, but the Gram matrix is numerically singular, beyond a double
  // Cholesky factor. lsf must return the regularised least-squares fit and say so.
  const int L = 24;
  spharm::MatrixX3d all = random_sphere(20000, 11);
  std::vector<Eigen::Index> keep;
  for (Eigen::Index i = 0; i < all.rows(); ++i)
    if (all(i, 2) < 0.2) keep.push_back(i);
  spharm::MatrixX3d S(keep.size(), 3);
  for (std::size_t k = 0; k < keep.size(); ++k) S.row(k) = all.row(keep[k]);
  ASSERT_GT(S.rows(), 4 * spharm::num_coeffs(L));
  // A smooth surface: an ellipsoid, band-limited at degree 1.
  spharm::MatrixX3d V = S;
  V.col(0) *= 2.0;
  spharm::ExpandOptions o;
  o.method = spharm::ExpandMethod::Lsf;
  const auto r = spharm::expand(V, S, L, o);
  EXPECT_GT(r.regularization, 0);
  EXPECT_TRUE(r.coeffs.allFinite());
  // The fit at the points is as good as exact (the surface lies in the span), and the
  // surface stays near the ellipsoid (extent 2) inside the unsampled cap, where the
  // penalty fills in a smooth surface instead of the exact solve's wild values.
  const spharm::MatrixX3d R = spharm::reconstruct_real(r.coeffs, S);
  EXPECT_LT((R - V).cwiseAbs().maxCoeff(), 1e-3);
  spharm::MatrixX3d cap(all.rows() - S.rows(), 3);
  for (Eigen::Index i = 0, k = 0; i < all.rows(); ++i)
    if (!(all(i, 2) < 0.2)) cap.row(k++) = all.row(i);
  spharm::MatrixX3d cap_v = cap;
  cap_v.col(0) *= 2.0;
  EXPECT_LT((spharm::reconstruct_real(r.coeffs, cap) - cap_v).cwiseAbs().maxCoeff(), 1.0);
  EXPECT_LT(r.coeffs.bottomRows(r.coeffs.rows() - 4).norm(), 0.2 * r.coeffs.topRows(4).norm());
  // A well-spread sampling gets the exact answer, no regularisation.
  const spharm::MatrixX3d S2 = random_sphere(4000, 12);
  EXPECT_EQ(spharm::expand(S2, S2, L, o).regularization, 0);
}

TEST(Expand, CoincidentPointsAreRefusedByEveryMethod) {
  // 400 copies of 10 points: enough rows for degree 5 (36 coefficients), too few distinct.
  const spharm::MatrixX3d base = random_sphere(10, 13);
  spharm::MatrixX3d S(400, 3);
  for (int i = 0; i < 400; ++i) S.row(i) = base.row(i % 10);
  for (auto m : {spharm::ExpandMethod::Lsf, spharm::ExpandMethod::Irf, spharm::ExpandMethod::Cg,
                 spharm::ExpandMethod::Auto}) {
    spharm::ExpandOptions o;
    o.method = m;
    try {
      spharm::expand(S, S, 5, o);
      ADD_FAILURE() << spharm::to_string(m) << " accepted coincident points";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("10 distinct"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("degree <= 2"), std::string::npos) << e.what();
    }
  }
}

TEST(Expand, OptionsOutOfRangeAreRefusedByName) {
  const spharm::MatrixX3d S = random_sphere(200, 14);
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  const std::vector<std::pair<std::string, std::function<void(spharm::ExpandOptions&)>>> bad = {
      {"cg_tol", [&](auto& o) { o.cg_tol = nan; }},
      {"cg_tol", [&](auto& o) { o.cg_tol = 0; }},
      {"cg_max_iter", [](auto& o) { o.cg_max_iter = 0; }},
      {"cg_max_iter", [](auto& o) { o.cg_max_iter = -3; }},
      {"irf_initial_degree", [](auto& o) { o.irf_initial_degree = -5; }},
      {"irf_band", [](auto& o) { o.irf_band = 0; }},
      {"irf_passes", [](auto& o) { o.irf_passes = 0; }},
      {"irf_tol", [&](auto& o) { o.irf_tol = inf; }},
      {"max_gram_bytes", [&](auto& o) { o.max_gram_bytes = nan; }},
  };
  for (const auto& [name, set] : bad)
    for (auto m : {spharm::ExpandMethod::Cg, spharm::ExpandMethod::Lsf}) {
      spharm::ExpandOptions o;
      o.method = m;
      set(o);
      try {
        spharm::expand(S, S, 3, o);
        ADD_FAILURE() << name << " accepted";
      } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
      }
    }
  spharm::ExpandOptions o;
  o.max_gram_bytes = inf;  // no limit
  EXPECT_NO_THROW(o.validate());
}
