// Optimisers of the parameterization (parameterize.hpp, steps 2 to 4): the vertex-local
// descent (Relaxer) with its Gauss-Seidel sweeps by colour class, and the global
// Laplacian-preconditioned L-BFGS (GlobalStepper). No step ever folds a face: the energy is
// infinite there. Internal to parameterize*.cpp.
#pragma once
#include <Eigen/Dense>
#include <Eigen/Sparse>
#include <Eigen/SparseCholesky>
#include <vector>
#ifdef SPHARM_HAVE_CHOLMOD
#include <Eigen/CholmodSupport>
#endif

#include "parameterize_energy.hpp"
#include "parameterize_progressive_mesh.hpp"

namespace spharm::param {

// Vertex-local descent: a step is taken only if it lowers the star's energy; a failed
// step is retried up to kRelaxTries times, shrunk towards the parabola's minimiser by a
// factor in [kShrinkMin, kShrinkMax]; an accepted step is stretched to the parabola's
// minimiser if that lies over kParabolaMinGain times (and at most kParabolaMaxStretch times)
// further out. A vertex's first step is kInitialStepFraction of its mean edge (kLoneStep
// without neighbours).
constexpr int kRelaxTries = 40;
constexpr double kShrinkMin = 0.1, kShrinkMax = 0.5;
constexpr double kParabolaMinGain = 1.2, kParabolaMaxStretch = 4;
constexpr double kInitialStepFraction = 0.1, kLoneStep = 1e-3;
// L-BFGS: history length, a small diagonal shift that makes the graph Laplacian definite.
constexpr int kLbfgsMemory = 6;
constexpr double kLaplacianShift = 1e-2;

class Relaxer {
 public:
  // terms: the energy's weights (lambda, forward, power); renormalise() sets the rest.
  Relaxer(const Eigen::Ref<const Points>& V, ProgressiveMesh& pm, Points& S, const EnergyParams& terms,
          int iterations)
      : V_(V), pm_(pm), S_(S), step_(V.rows(), 0.0), rest_(pm.face_count()), rest_ok_(pm.face_count(), 0),
        ep_(terms), iterations_(iterations) {}

  // A split changed these faces' vertices: their cached rest data is stale.
  void faces_changed(const Collapse& rec) {
    for (int f : rec.changed) rest_ok_[f] = 0;
    rest_ok_[rec.fa] = rest_ok_[rec.fb] = 0;
  }

  // Surface and sphere totals over the alive faces (normalisation of the energy).
  void renormalise(double floor) {
    double sa = 0, sb = 0;
    int m = 0;
    for (int f = 0; f < pm_.face_count(); ++f) {
      if (!pm_.face_alive(f)) continue;
      const Tri& t = pm_.face(f);
      sa += 0.5 * rest(f).area2;
      sb += 0.5 * (S_.row(t[1]) - S_.row(t[0])).cross(S_.row(t[2]) - S_.row(t[0])).norm();
      ++m;
    }
    ep_.inv_a = 1 / sa;
    ep_.inv_b = 1 / sb;
    ep_.a_min = floor / m;
  }

  double total_energy() {
    double e = 0;
    for (int f = 0; f < pm_.face_count(); ++f)
      if (pm_.face_alive(f)) {
        const Tri& t = pm_.face(f);
        e += face_energy<0>(S_.row(t[0]), S_.row(t[1]), S_.row(t[2]), rest(f), ep_, nullptr);
      }
    return e;
  }

  // Caches the stars of all alive vertices (per face: the other two vertices in order and
  // the rest data rotated to the vertex, in the order star() gives them) for sweeps over an
  // unchanging mesh: star_energy then reads the cache (the same numbers in the same order:
  // the same results) until thaw(). The mesh must not change meanwhile.
  void freeze() {
    const int n = int(V_.rows());
    star_begin_.assign(n + 1, 0);
    corners_.clear();
    for (int v = 0; v < n; ++v) {
      star_begin_[v] = int(corners_.size());
      if (!pm_.vertex_alive(v)) continue;
      for (int f : pm_.star(v)) {
        const Tri& t = pm_.face(f);
        const int k = t[0] == v ? 0 : (t[1] == v ? 1 : 2), k1 = (k + 1) % 3, k2 = (k + 2) % 3;
        const Rest& r0 = rest(f);
        corners_.push_back({t[k1], t[k2], Rest{r0.area2, {r0.cot[k], r0.cot[k1], r0.cot[k2]}}});
      }
    }
    star_begin_[n] = int(corners_.size());
    frozen_ = true;
  }
  void thaw() {
    frozen_ = false;
    corners_ = {};
    star_begin_ = {};
  }

  // Energy of the star of vertex i with i at p (gradient optional).
  double star_energy(int i, const Vec3& p, Vec3* grad) {
    if (frozen_) return frozen_star_energy(i, p, grad);
    double e = 0;
    if (grad) grad->setZero();
    Vec3 g;
    for (int f : pm_.star(i)) {
      // The face with i first (a cyclic rotation: same orientation, same energy).
      const Tri& t = pm_.face(f);
      const int k = t[0] == i ? 0 : (t[1] == i ? 1 : 2), k1 = (k + 1) % 3, k2 = (k + 2) % 3;
      const Rest& r0 = rest(f);
      const Rest r{r0.area2, {r0.cot[k], r0.cot[k1], r0.cot[k2]}};
      const Vec3 Q = S_.row(t[k1]), R = S_.row(t[k2]);
      e += grad ? face_energy<1>(p, Q, R, r, ep_, &g) : face_energy<0>(p, Q, R, r, ep_, nullptr);
      if (!(e < kInf)) return kInf;
      if (grad) *grad += g;
    }
    return e;
  }

  void set_step(int i, double s) { step_[i] = s; }
  const EnergyParams& params() const { return ep_; }

  // A few descent steps of vertex i on the sphere; a step is taken only if it lowers the
  // star's energy (which is infinite for any folded face).
  void relax(int i) { relax(i, iterations_); }

  // Area distortion max(r, 1/r) of an alive face, as the costs measure it.
  double face_distortion(int f) {
    const Tri& t = pm_.face(f);
    const Vec3 P = S_.row(t[0]), Q = S_.row(t[1]), R = S_.row(t[2]);
    const double a = std::max(0.5 * rest(f).area2 * ep_.inv_a, ep_.a_min);
    const double b = 0.5 * (Q - P).cross(R - P).norm() * ep_.inv_b;
    return std::max(b / a, a / b);
  }

  void relax(int i, int iterations) {
    Vec3 p = S_.row(i), g;
    double e0 = star_energy(i, p, &g);
    if (!(e0 < kInf)) return;
    double& h = step_[i];
    if (!(h > 0)) h = initial_step(i);
    for (int it = 0; it < iterations; ++it) {
      const Vec3 gt = g - g.dot(p) * p;
      const double gn = gt.norm();
      if (!(gn > 0)) return;
      const Vec3 d = -gt / gn;
      bool moved = false;
      for (int tries = 0; tries < kRelaxTries; ++tries) {
        const Vec3 p1 = (p + h * d).normalized();
        const double e1 = star_energy(i, p1, nullptr);
        if (e1 < e0) {
          // Parabola through e0 (slope -gn) and e1: try its minimiser if it lies further out.
          const double c = (e1 - e0 + gn * h) / (h * h);
          Vec3 pb = p1;
          double eb = e1, hb = h;
          if (c > 0) {
            const double hs = std::min(gn / (2 * c), kParabolaMaxStretch * h);
            if (hs > kParabolaMinGain * h) {
              const Vec3 p2 = (p + hs * d).normalized();
              const double e2 = star_energy(i, p2, nullptr);
              if (e2 < eb) {
                pb = p2;
                eb = e2;
                hb = hs;
              }
            }
          }
          p = pb;
          h = hb;
          moved = true;
          break;
        }
        // Shrink towards the parabola's minimiser, at least halving.
        const double c = (e1 - e0 + gn * h) / (h * h);
        const double hs = (c > 0 && e1 < kInf) ? gn / (2 * c) : 0.5 * h;
        h = std::max(kShrinkMin * h, std::min(kShrinkMax * h, hs));
      }
      if (!moved) return;
      S_.row(i) = p;
      e0 = star_energy(i, p, &g);
    }
  }

  double initial_step(int i) {
    double s = 0;
    int c = 0;
    for (int f : pm_.star(i)) {
      const Tri& t = pm_.face(f);
      for (int k = 0; k < 3; ++k)
        if (t[k] != i) {
          s += (S_.row(t[k]) - S_.row(i)).norm();
          ++c;
        }
    }
    return c ? kInitialStepFraction * s / c : kLoneStep;
  }

 private:
  struct Corner {
    int q, r;   // the face's other vertices, in its order after the star's vertex
    Rest rest;  // rotated to start at the star's vertex
  };

  double frozen_star_energy(int i, const Vec3& p, Vec3* grad) const {
    double e = 0;
    if (grad) grad->setZero();
    Vec3 g;
    for (int c = star_begin_[i]; c < star_begin_[i + 1]; ++c) {
      const Corner& k = corners_[c];
      const Vec3 Q = S_.row(k.q), R = S_.row(k.r);
      e += grad ? face_energy<1>(p, Q, R, k.rest, ep_, &g) : face_energy<0>(p, Q, R, k.rest, ep_, nullptr);
      if (!(e < kInf)) return kInf;
      if (grad) *grad += g;
    }
    return e;
  }

  // Rest data of an alive face, computed when first needed after it last changed.
  const Rest& rest(int f) {
    if (!rest_ok_[f]) {
      const Tri& t = pm_.face(f);
      rest_[f] = rest_of(V_.row(t[0]), V_.row(t[1]), V_.row(t[2]));
      rest_ok_[f] = 1;
    }
    return rest_[f];
  }

  const Eigen::Ref<const Points>& V_;
  ProgressiveMesh& pm_;
  Points& S_;
  std::vector<double> step_;
  std::vector<Rest> rest_;
  std::vector<char> rest_ok_;
  EnergyParams ep_;
  int iterations_;
  bool frozen_ = false;
  std::vector<int> star_begin_;  // freeze(): vertex i's corners are [star_begin_[i], star_begin_[i + 1])
  std::vector<Corner> corners_;
};

#ifdef SPHARM_HAVE_CHOLMOD
// CHOLMOD's supernodal factorisation (the fastest at these sizes: 0.5 s against 1.3 s
// simplicial at 134K vertices), converted to a simplicial factor for the solves (three
// right-hand sides every L-BFGS step: 5 ms against 10 ms supernodal at 48K, and no BLAS
// threads competing with OpenMP's).
class LaplacianSolver : public Eigen::CholmodSupernodalLLT<Eigen::SparseMatrix<double>> {
 public:
  ~LaplacianSolver();
  void compute(const Eigen::SparseMatrix<double>& K);
  // X = K^-1 B for the three columns of B. With two or more OpenMP threads and `split`, as
  // two tasks side by side (columns 0-1 and column 2, each with its own CHOLMOD workspace,
  // the factor shared read-only); otherwise in one pass over the factor.
  void solve3(const Eigen::MatrixXd& B, Eigen::MatrixXd& X, bool split);

 private:
  struct Part {
    cholmod_common common;
    cholmod_dense *x = nullptr, *y = nullptr, *e = nullptr;
    bool started = false;
  };
  Part part_[2];
};
#endif

// Global descent steps at full resolution: the gradient of the whole energy smoothed by a
// fixed graph Laplacian (near the optimum the energy's Hessian is close to a combinatorial
// Laplacian: each face contributes O(1) whatever its size), factorised once and reused.
// This moves whole regions at once, which vertex-local sweeps do only slowly.
class GlobalStepper {
 public:
  GlobalStepper(const Eigen::Ref<const Points>& V, const Faces& F);

  double energy(const Points& X, const EnergyParams& ep);

  // Tangent gradient of the whole energy at X (rows: vertices): each face once, its three
  // vertex gradients gathered per vertex in a fixed order (the same for any thread count).
  void gradient(const Points& X, const EnergyParams& ep, Eigen::MatrixXd& G);

  // The smallest t in (0, t_max] where a face folded at t_max by energy() first folds along
  // S + t D (its determinant det[P + t dP, Q + t dQ, R + t dR] is a cubic in t, positive at
  // 0; the normalisation onto the sphere does not change its sign): sampled, then bisected.
  double first_fold(const Points& S, const Eigen::MatrixXd& D, double t_max) const;

  // `iterations` steps of L-BFGS (memory `memory`) with the Laplacian as the initial inverse
  // Hessian, each with a backtracking line search that never accepts a fold (the energy is
  // infinite there) or an increase. Positions are kept on the sphere by normalising.
  void run(Points& S, const EnergyParams& ep, int iterations, int memory = kLbfgsMemory);

 private:
  // r = K^-1 q (three columns).
  void precondition(const Eigen::MatrixXd& q, Eigen::MatrixXd& r);

  const Faces& F_;
  int n_;
  std::vector<int> offset_;
  std::vector<std::pair<int, int>> slots_;
  std::vector<double> fe_;
  std::vector<Vec3> fg_;    // per face, the gradients of its three vertices
  std::vector<Rest> rest_;  // per face
  Eigen::SparseMatrix<double> K_;
  double t_ = 1;
#ifdef SPHARM_HAVE_CHOLMOD
  LaplacianSolver solver_;
#else
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> solver_;
#endif
};

// L-BFGS on the current level's mesh (alive vertices and faces, compacted).
void level_global(const Eigen::Ref<const Points>& V, ProgressiveMesh& pm, Points& S, const EnergyParams& ep,
                  int iterations);

// Vertices of `verts` in colour classes: greedy, in the given order, so that no two
// vertices of one class share a face (are neighbours). One class's vertices can then move
// at once, each seeing the others' stars unchanged: the same result for any thread count.
using Classes = std::vector<std::vector<int>>;
Classes colour_classes(ProgressiveMesh& pm, const std::vector<int>& verts, int n);
// The classes of all alive vertices.
Classes colour_alive(ProgressiveMesh& pm, int n);

// One Gauss-Seidel pass, class by class (`iterations` descent steps per vertex; 0: the
// relaxer's default). Relaxing a vertex touches only its own position, step and star.
void sweep(Relaxer& rx, const Classes& classes, int iterations = 0);

// Extra local iterations (kPolishRounds sweeps of `iterations` steps) around the most
// distorted faces (distortion above `threshold`): their vertices and those vertices'
// neighbours.
void polish_worst(Relaxer& rx, ProgressiveMesh& pm, int n, double threshold, int iterations);

}  // namespace spharm::param
