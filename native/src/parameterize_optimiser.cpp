// Parameterization optimisers: global L-BFGS steps and vertex-local sweeps.
#include "parameterize_optimiser.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <iterator>
#include <numeric>
#include <stdexcept>

namespace spharm::param {

namespace {
// Loops shorter than these run on one thread: OpenMP's start-up and, on a machine shared
// with other work, waiting for a descheduled thread cost more. Chunks are handed out
// dynamically for the same reason (results do not depend on the schedule). Synchronisations
// are kept few: beside another process each one waits for a descheduled thread
// (bench/results/parameterize_speed.md).
constexpr Eigen::Index kParallelFaces = 16000;
constexpr int kParallelVertices = 2000;
// The L-BFGS trial points and the Laplacian solves (two tasks) run in parallel from
// kParallelVector vertices on.
constexpr int kParallelVector = 8000;
// L-BFGS stops when the mean relative energy decrease of its last kStallSteps steps is
// under kStall (on horse_48k steps lower it by 4e-5 or more, on igea_134k by ~1e-6), or
// when one step lowers it by under kNegligibleDecrease.
constexpr int kStallSteps = 3;
constexpr double kStall = 1e-6, kNegligibleDecrease = 1e-9;
// Line search: sufficient decrease (Armijo) constant and tries; a step pair enters the
// L-BFGS history when its curvature s.y exceeds kCurvature |s|^2.
constexpr double kArmijo = 1e-4, kCurvature = 1e-12;
constexpr int kLineSearchTries = 30;
// first_fold: samples of the determinant's cubic along the step, then bisections.
constexpr int kSamples = 8, kBisections = 40;
// polish_worst: sweeps over the neighbourhood of the worst faces.
constexpr int kPolishRounds = 3;
}  // namespace

#ifdef SPHARM_HAVE_CHOLMOD
void LaplacianSolver::compute(const Eigen::SparseMatrix<double>& K) {
  CholmodSupernodalLLT::compute(K);
  if (info() == Eigen::Success &&
      !cholmod_change_factor(CHOLMOD_REAL, 1, 0, 1, 1, m_cholmodFactor, &cholmod()))
    throw std::runtime_error("parameterize: factor conversion failed");
}

LaplacianSolver::~LaplacianSolver() {
  for (Part& p : part_)
    if (p.started) {
      cholmod_free_dense(&p.x, &p.common);
      cholmod_free_dense(&p.y, &p.common);
      cholmod_free_dense(&p.e, &p.common);
      cholmod_finish(&p.common);
    }
}

void LaplacianSolver::solve3(const Eigen::MatrixXd& B, Eigen::MatrixXd& X, bool split) {
  const int n = int(B.rows());
  X.resize(n, 3);
  // Two tasks if split and there are two threads: the same answer as one pass.
  const int tasks = split && omp_get_max_threads() > 1 ? 2 : 1;
  bool ok = true;
#pragma omp parallel for schedule(static, 1) num_threads(tasks) if (tasks > 1) reduction(&& : ok)
  for (int k = 0; k < tasks; ++k) {
    Part& p = part_[k];
    if (!p.started) {
      cholmod_start(&p.common);
      p.started = true;
    }
    const int first = k == 0 ? 0 : 2, cols = tasks == 1 ? 3 : (k == 0 ? 2 : 1);
    cholmod_dense b{};
    b.nrow = b.d = std::size_t(n);
    b.ncol = std::size_t(cols);
    b.nzmax = b.nrow * b.ncol;
    b.x = const_cast<double*>(B.data()) + std::size_t(first) * n;
    b.xtype = CHOLMOD_REAL;
    b.dtype = CHOLMOD_DOUBLE;
    if (!cholmod_solve2(CHOLMOD_A, m_cholmodFactor, &b, nullptr, &p.x, nullptr, &p.y, &p.e, &p.common)) {
      ok = false;
      continue;
    }
    const double* x = static_cast<const double*>(p.x->x);
    for (int c = 0; c < cols; ++c)
      std::copy(x + std::size_t(c) * p.x->d, x + std::size_t(c) * p.x->d + n, X.data() + std::size_t(first + c) * n);
  }
  if (!ok) throw std::runtime_error("parameterize: Laplacian solve failed");
}
#endif

GlobalStepper::GlobalStepper(const Eigen::Ref<const Points>& V, const Faces& F) : F_(F), n_(int(V.rows())) {
  // Set up serially: inside an OpenMP region CHOLMOD's factorisation ran slowly, even on one
  // thread (bench/results/parameterize_speed.md).
  const Eigen::Index m = F.rows();
  std::vector<Eigen::Triplet<double>> trip;
  trip.reserve(12 * m + n_);
  for (Eigen::Index f = 0; f < m; ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = F(f, k), b = F(f, (k + 1) % 3);
      // Each interior edge is seen by two faces: weight 1/2 each.
      trip.emplace_back(a, b, -0.5);
      trip.emplace_back(b, a, -0.5);
      trip.emplace_back(a, a, 0.5);
      trip.emplace_back(b, b, 0.5);
    }
  for (int i = 0; i < n_; ++i) trip.emplace_back(i, i, kLaplacianShift);
  K_.resize(n_, n_);
  K_.setFromTriplets(trip.begin(), trip.end());
  solver_.compute(K_);
  if (solver_.info() != Eigen::Success) throw std::runtime_error("parameterize: factorisation failed");
  // Vertex -> (face, slot) lists in CSR form, for a deterministic parallel gradient.
  std::vector<int> count(n_ + 1, 0);
  for (Eigen::Index f = 0; f < m; ++f)
    for (int k = 0; k < 3; ++k) ++count[F(f, k) + 1];
  for (int i = 0; i < n_; ++i) count[i + 1] += count[i];
  offset_ = count;
  slots_.resize(3 * m);
  for (Eigen::Index f = 0; f < m; ++f)
    for (int k = 0; k < 3; ++k) slots_[count[F(f, k)]++] = {int(f), k};
  fe_.resize(m);
  fg_.resize(3 * m);
  rest_.resize(m);
  for (Eigen::Index f = 0; f < m; ++f) rest_[f] = rest_of(V.row(F(f, 0)), V.row(F(f, 1)), V.row(F(f, 2)));
}

double GlobalStepper::energy(const Points& X, const EnergyParams& ep) {
  const Eigen::Index m = F_.rows();
  const bool team = m > kParallelFaces;
#pragma omp parallel for schedule(dynamic, 2048) if (team)
  for (Eigen::Index f = 0; f < m; ++f)
    fe_[f] = face_energy<0>(X.row(F_(f, 0)), X.row(F_(f, 1)), X.row(F_(f, 2)), rest_[f], ep, nullptr);
  double e = 0;  // summed in face order: the same answer for any thread count
  for (Eigen::Index f = 0; f < m; ++f) e += fe_[f];
  return e;
}

// Tangent gradient of the whole energy at X (rows: vertices): each face once, its three
// vertex gradients gathered per vertex in a fixed order (the same for any thread count).
void GlobalStepper::gradient(const Points& X, const EnergyParams& ep, Eigen::MatrixXd& G) {
  const Eigen::Index m = F_.rows();
  const bool team = m > kParallelFaces;
#pragma omp parallel for schedule(dynamic, 2048) if (team)
  for (Eigen::Index f = 0; f < m; ++f)
    face_energy<3>(X.row(F_(f, 0)), X.row(F_(f, 1)), X.row(F_(f, 2)), rest_[f], ep, &fg_[3 * f]);
  G.resize(n_, 3);
#pragma omp parallel for schedule(dynamic, 1024) if (team)
  for (int i = 0; i < n_; ++i) {
    Vec3 g = Vec3::Zero();
    for (int s = offset_[i]; s < offset_[i + 1]; ++s) g += fg_[3 * slots_[s].first + slots_[s].second];
    const Vec3 p = X.row(i);
    G.row(i) = (g - g.dot(p) * p).transpose();
  }
}

void GlobalStepper::precondition(const Eigen::MatrixXd& q, Eigen::MatrixXd& r) {
#ifdef SPHARM_HAVE_CHOLMOD
  solver_.solve3(q, r, n_ > kParallelVector);
#else
  r = solver_.solve(q);
#endif
}

// The smallest t in (0, t_max] where a face folded at t_max by energy() first folds along
// S + t D (its determinant det[P + t dP, Q + t dQ, R + t dR] is a cubic in t, positive at
// 0; the normalisation onto the sphere does not change its sign): sampled, then bisected.
double GlobalStepper::first_fold(const Points& S, const Eigen::MatrixXd& D, double t_max) const {
  double t_first = t_max;  // a minimum: the same for any thread count
  const Eigen::Index m = F_.rows();
#pragma omp parallel for schedule(dynamic, 4096) if (m > kParallelFaces) reduction(min : t_first)
  for (Eigen::Index f = 0; f < m; ++f) {
    if (fe_[f] < kInf) continue;
    const Vec3 A = S.row(F_(f, 0)), B = S.row(F_(f, 1)), C = S.row(F_(f, 2));
    const Vec3 a = D.row(F_(f, 0)), b = D.row(F_(f, 1)), c = D.row(F_(f, 2));
    const double c0 = A.dot(B.cross(C)), c1 = a.dot(B.cross(C)) + A.dot(b.cross(C)) + A.dot(B.cross(c)),
                 c2 = a.dot(b.cross(C)) + a.dot(B.cross(c)) + A.dot(b.cross(c)), c3 = a.dot(b.cross(c));
    auto det = [&](double x) { return ((c3 * x + c2) * x + c1) * x + c0; };
    double lo = 0, hi = t_max;
    for (int k = 1; k <= kSamples; ++k) {
      const double x = t_max * k / kSamples;
      if (!(det(x) > 0)) {
        hi = x;
        break;
      }
      lo = x;
    }
    if (lo >= hi) continue;  // no sign change seen: leave it to the energy check
    for (int it = 0; it < kBisections; ++it) {
      const double mid = 0.5 * (lo + hi);
      (det(mid) > 0 ? lo : hi) = mid;
    }
    t_first = std::min(t_first, lo);
  }
  return t_first;
}

// `iterations` steps of L-BFGS (memory `memory`) with the Laplacian as the initial inverse
// Hessian, each with a backtracking line search that never accepts a fold (the energy is
// infinite there) or an increase. Positions are kept on the sphere by normalising.
void GlobalStepper::run(Points& S, const EnergyParams& ep, int iterations, int memory) {
  const int n = n_;
  // History: entries 0..k-1, oldest first, in buffers reused for the whole run. The
  // reductions are Eigen's whole-array sums: a blocked or parallel order changes the last
  // bits, and the map's worst faces follow them (bench/results/parameterize_speed.md).
  std::vector<Eigen::MatrixXd> sv(memory), yv(memory);
  std::vector<double> rho(memory), alpha(memory);
  int k = 0;
  double e0 = energy(S, ep);
  double recent[kStallSteps] = {};
  Eigen::MatrixXd G, G1, q(n, 3), r(n, 3), D(n, 3), Ks(n, 3), sk(n, 3), yk(n, 3);
  gradient(S, ep, G);
  Points X(n, 3);
  // D = -r projected on the tangent planes of S.
  auto project = [&]() {
    for (int i = 0; i < n; ++i) {
      const Vec3 p = S.row(i);
      Vec3 d = -r.row(i).transpose();
      D.row(i) = (d - d.dot(p) * p).transpose();
    }
    return (D.array() * G.array()).sum();
  };
  for (int it = 0; it < iterations; ++it) {
    q = G;
    for (int j = k - 1; j >= 0; --j) {
      alpha[j] = rho[j] * (sv[j].array() * q.array()).sum();
      q -= alpha[j] * yv[j];
    }
    precondition(q, r);
    if (k > 0) {
      // Initial scale gamma from the secant condition K s = y / gamma (one sparse
      // product, no second solve).
      Ks.noalias() = K_ * sv[k - 1];
      const double sKs = (sv[k - 1].array() * Ks.array()).sum();
      if (sKs > 0) r *= sKs * rho[k - 1];
    }
    for (int j = 0; j < k; ++j) {
      const double beta = rho[j] * (yv[j].array() * r.array()).sum();
      r += (alpha[j] - beta) * sv[j];
    }
    double slope = project();
    if (!(slope < 0)) {  // not a descent direction: restart from the preconditioned gradient
      k = 0;
      precondition(G, r);
      slope = project();
      if (!(slope < 0)) return;
    }
    // With memory the natural step is 1; without, reuse the last accepted scale.
    double t = k == 0 ? t_ : 1.0;
    bool accepted = false;
    double e1 = e0;
    for (int tries = 0; tries < kLineSearchTries; ++tries) {
#pragma omp parallel for schedule(dynamic, 1024) if (n > kParallelVector)
      for (int i = 0; i < n; ++i) X.row(i) = (S.row(i) + t * D.row(i)).normalized();
      e1 = energy(X, ep);
      if (e1 <= e0 + kArmijo * t * slope) {
        accepted = true;
        break;
      }
      // Most rejections at fine levels are folds: back off to half the first fold of the
      // folded faces instead of halving until they clear (several energy evaluations).
      t = e1 < kInf ? 0.5 * t : 0.5 * first_fold(S, D, t);
    }
    if (!accepted) return;
    if (k == 0) t_ = 2 * t;
    gradient(X, ep, G1);
    sk = X - S;
    yk = G1 - G;
    const double sy = (sk.array() * yk.array()).sum();
    if (sy > kCurvature * sk.squaredNorm()) {
      if (k == memory) {
        std::rotate(sv.begin(), sv.begin() + 1, sv.end());
        std::rotate(yv.begin(), yv.begin() + 1, yv.end());
        std::rotate(rho.begin(), rho.begin() + 1, rho.end());
        --k;
      }
      sv[k].swap(sk);
      yv[k].swap(yk);
      rho[k++] = 1 / sy;
    }
    S.swap(X);
    G.swap(G1);
    const double de = e0 - e1;
    e0 = e1;
    if (de <= kNegligibleDecrease * std::abs(e0)) return;
    // Stalled: the last kStallSteps steps lowered the energy by less than kStall each on
    // average (nearly uniform meshes reach this long before `iterations`).
    recent[it % kStallSteps] = de / std::abs(e0);
    if (it + 1 >= kStallSteps &&
        std::accumulate(std::begin(recent), std::end(recent), 0.0) < kStallSteps * kStall)
      return;
  }
}

// L-BFGS on the current level's mesh (alive vertices and faces, compacted).
void level_global(const Eigen::Ref<const Points>& V, ProgressiveMesh& pm, Points& S, const EnergyParams& ep,
                  int iterations) {
  const int n = int(V.rows());
  std::vector<int> idx(n, -1), verts;
  for (int v = 0; v < n; ++v)
    if (pm.vertex_alive(v)) {
      idx[v] = int(verts.size());
      verts.push_back(v);
    }
  int m = 0;
  for (int f = 0; f < pm.face_count(); ++f) m += pm.face_alive(f);
  Faces Fl(m, 3);
  m = 0;
  for (int f = 0; f < pm.face_count(); ++f)
    if (pm.face_alive(f)) {
      const Tri& t = pm.face(f);
      Fl.row(m++) << idx[t[0]], idx[t[1]], idx[t[2]];
    }
  Points Vl(verts.size(), 3), Sl(verts.size(), 3);
  for (std::size_t i = 0; i < verts.size(); ++i) {
    Vl.row(i) = V.row(verts[i]);
    Sl.row(i) = S.row(verts[i]);
  }
  GlobalStepper gs(Vl, Fl);
  gs.run(Sl, ep, iterations);
  for (std::size_t i = 0; i < verts.size(); ++i) S.row(verts[i]) = Sl.row(i);
}

// Vertices of `verts` in colour classes: greedy, in the given order, so that no two
// vertices of one class share a face (are neighbours). One class's vertices can then move
// at once, each seeing the others' stars unchanged: the same result for any thread count.
Classes colour_classes(ProgressiveMesh& pm, const std::vector<int>& verts, int n) {
  std::vector<int> colour(n, -1);
  std::vector<char> taken;
  Classes out;
  for (int v : verts) {
    taken.assign(out.size() + 1, 0);
    for (int w : pm.neighbours(v))
      if (colour[w] >= 0) taken[colour[w]] = 1;
    const int c = int(std::find(taken.begin(), taken.end(), 0) - taken.begin());
    if (c == int(out.size())) out.emplace_back();
    colour[v] = c;
    out[c].push_back(v);
  }
  return out;
}

Classes colour_alive(ProgressiveMesh& pm, int n) {
  std::vector<int> verts;
  for (int v = 0; v < n; ++v)
    if (pm.vertex_alive(v)) verts.push_back(v);
  return colour_classes(pm, verts, n);
}

// One Gauss-Seidel pass, class by class (`iterations` descent steps per vertex; 0: the
// relaxer's default). Relaxing a vertex touches only its own position, step and star.
void sweep(Relaxer& rx, const Classes& classes, int iterations) {
  for (const std::vector<int>& c : classes) {
    const int m = int(c.size());
#pragma omp parallel for schedule(dynamic, 64) if (m > kParallelVertices)
    for (int j = 0; j < m; ++j) {
      if (iterations > 0) {
        rx.relax(c[j], iterations);
      } else {
        rx.relax(c[j]);
      }
    }
  }
}

// Extra local iterations around the most distorted faces (distortion above `threshold`):
// their vertices and those vertices' neighbours.
void polish_worst(Relaxer& rx, ProgressiveMesh& pm, int n, double threshold, int iterations) {
  std::vector<int> verts;
  for (int f = 0; f < pm.face_count(); ++f)
    if (pm.face_alive(f) && rx.face_distortion(f) > threshold)
      for (int v : pm.face(f)) {
        verts.push_back(v);
        for (int w : pm.neighbours(v)) verts.push_back(w);
      }
  std::sort(verts.begin(), verts.end());
  verts.erase(std::unique(verts.begin(), verts.end()), verts.end());
  const Classes classes = colour_classes(pm, verts, n);
  for (int round = 0; round < kPolishRounds; ++round) sweep(rx, classes, iterations);
}

}  // namespace spharm::param
