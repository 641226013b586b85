// Spherical parameterization: progressive mesh (collapse to a tetrahedron), fold-free
// vertex splits, and vertex-local descent of the area + length energy (see parameterize.hpp).
#include "spharm/parameterize.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>
#include <queue>
#include <stdexcept>
#include <tuple>
#include <vector>

#include <Eigen/Sparse>
#include <Eigen/SparseCholesky>
#ifdef SPHARM_HAVE_CHOLMOD
#include <Eigen/CholmodSupport>
#endif

#include "spharm/distortion.hpp"

namespace spharm {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
// Floors of a face's surface area fraction, times the face count: faces of the coarse
// meshes can be nearly degenerate on the surface, and their sphere area must not follow
// them to zero (the splits inside them need room); at full resolution only true slivers.
constexpr double kCoarseFloor = 0.05, kFineFloor = 1e-4;
// Loops shorter than these run on one thread: OpenMP's start-up and, on a machine shared
// with other work, waiting for a descheduled thread cost more. Chunks are handed out
// dynamically for the same reason (results do not depend on the schedule).
constexpr Eigen::Index kParallelFaces = 16000;
constexpr int kParallelVertices = 2000;
// L-BFGS stops when the mean relative energy decrease of its last kStallSteps steps is
// under kStall (on horse_48k steps lower it by 4e-5 or more, on igea_134k by ~1e-6).
constexpr int kStallSteps = 3;
constexpr double kStall = 1e-6;
using Vec3 = Eigen::Vector3d;
using Tri = std::array<int, 3>;

// ---------------------------------------------------------------------------------------
// Dynamic triangulation with edge collapses and their exact inverse (vertex splits).

struct Collapse {
  int v, u;                  // v was merged into u
  int fa, fb;                // the two faces that held the edge (u, v)
  std::vector<int> changed;  // faces where v became u
};

class ProgressiveMesh {
 public:
  ProgressiveMesh(const Eigen::Ref<const Faces>& F, Eigen::Index n)
      : faces_(F.rows()), face_alive_(F.rows(), 1), vf_(n), vertex_alive_(n, 1), alive_(int(n)) {
    for (Eigen::Index f = 0; f < F.rows(); ++f) {
      faces_[f] = {F(f, 0), F(f, 1), F(f, 2)};
      for (int k = 0; k < 3; ++k) vf_[F(f, k)].push_back(int(f));
    }
  }

  const Tri& face(int f) const { return faces_[f]; }
  bool face_alive(int f) const { return face_alive_[f] != 0; }
  bool vertex_alive(int v) const { return vertex_alive_[v] != 0; }
  int alive_vertices() const { return alive_; }
  int face_count() const { return int(faces_.size()); }

  // Alive faces around v (dead ones are dropped from the list on the way).
  const std::vector<int>& star(int v) {
    auto& s = vf_[v];
    s.erase(std::remove_if(s.begin(), s.end(), [&](int f) { return !face_alive_[f]; }), s.end());
    return s;
  }

  std::vector<int> neighbours(int v) {
    std::vector<int> out;
    for (int f : star(v))
      for (int k = 0; k < 3; ++k)
        if (faces_[f][k] != v) out.push_back(faces_[f][k]);
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
    return out;
  }

  // Collapses v into u if the edge exists and the link condition holds (the result is then
  // again a genus-0 triangulation); returns false otherwise.
  bool collapse(int u, int v, Collapse& rec) {
    if (!vertex_alive_[u] || !vertex_alive_[v] || alive_ <= 4) return false;
    int shared[2], ns = 0;
    for (int f : star(v)) {
      const Tri& t = faces_[f];
      if (t[0] == u || t[1] == u || t[2] == u) {
        if (ns == 2) return false;
        shared[ns++] = f;
      }
    }
    if (ns != 2) return false;
    const std::vector<int> nu = neighbours(u), nv = neighbours(v);
    std::vector<int> common;
    std::set_intersection(nu.begin(), nu.end(), nv.begin(), nv.end(), std::back_inserter(common));
    if (common.size() != 2) return false;
    rec.u = u;
    rec.v = v;
    rec.fa = shared[0];
    rec.fb = shared[1];
    rec.changed.clear();
    face_alive_[rec.fa] = face_alive_[rec.fb] = 0;
    for (int f : star(v)) {
      for (int k = 0; k < 3; ++k)
        if (faces_[f][k] == v) faces_[f][k] = u;
      rec.changed.push_back(f);
      vf_[u].push_back(f);
    }
    vf_[v].clear();
    vertex_alive_[v] = 0;
    --alive_;
    return true;
  }

  void split(const Collapse& rec) {
    for (int f : rec.changed)
      for (int k = 0; k < 3; ++k)
        if (faces_[f][k] == rec.u) faces_[f][k] = rec.v;
    face_alive_[rec.fa] = face_alive_[rec.fb] = 1;
    vertex_alive_[rec.v] = 1;
    ++alive_;
    vf_[rec.v] = rec.changed;
    vf_[rec.v].push_back(rec.fa);
    vf_[rec.v].push_back(rec.fb);
    auto& su = vf_[rec.u];
    su.erase(std::remove_if(su.begin(), su.end(),
                            [&](int f) {
                              const Tri& t = faces_[f];
                              return !face_alive_[f] || (t[0] != rec.u && t[1] != rec.u && t[2] != rec.u);
                            }),
             su.end());
    for (int f : {rec.fa, rec.fb})
      for (int k = 0; k < 3; ++k) {
        auto& s = vf_[faces_[f][k]];
        if (std::find(s.begin(), s.end(), f) == s.end()) s.push_back(f);
      }
  }

 private:
  std::vector<Tri> faces_;
  std::vector<char> face_alive_;
  std::vector<std::vector<int>> vf_;
  std::vector<char> vertex_alive_;
  int alive_;
};

// Shortest surface edge first, down to a tetrahedron. Returns the collapses in order.
std::vector<Collapse> simplify(ProgressiveMesh& pm, const Eigen::Ref<const Points>& V,
                               const Eigen::Ref<const Faces>& F, const Progress& progress) {
  using Item = std::tuple<double, int, int>;
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> queue;
  auto push = [&](int a, int b) {
    if (a > b) std::swap(a, b);
    queue.emplace((V.row(a) - V.row(b)).squaredNorm(), a, b);
  };
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k)
      if (F(f, k) < F(f, (k + 1) % 3)) push(F(f, k), F(f, (k + 1) % 3));
  const int n = int(V.rows());
  std::vector<Collapse> out;
  out.reserve(n);
  Collapse rec;
  bool rescanned = false;
  while (pm.alive_vertices() > 4) {
    if (queue.empty()) {
      // Edges refused by the link condition may have become collapsible since.
      if (rescanned) break;
      rescanned = true;
      for (int v = 0; v < n; ++v)
        if (pm.vertex_alive(v))
          for (int w : pm.neighbours(v))
            if (v < w) push(v, w);
      continue;
    }
    const auto [len, a, b] = queue.top();
    queue.pop();
    (void)len;
    // Keep the vertex with more neighbours: it stays closer to the surface's shape.
    const int da = int(pm.star(a).size()), db = int(pm.star(b).size());
    const int u = da >= db ? a : b, v = da >= db ? b : a;
    if (!pm.collapse(u, v, rec)) continue;
    rescanned = false;
    for (int w : pm.neighbours(u)) push(u, w);
    out.push_back(rec);
    if ((out.size() & 8191) == 0) report(progress, 0.1 * double(out.size()) / n);
  }
  return out;
}

// ---------------------------------------------------------------------------------------
// Energy of one face (P0, P1, P2) on the sphere, and its gradient with respect to each of
// its three vertices. inv_a, inv_b normalise surface and sphere areas to total 1; a_min is
// the floor of the surface area fraction (degenerate faces).

struct EnergyParams {
  double inv_a = 1, inv_b = 1, a_min = 0, lambda = 0, power = 1;
};

// What the energy needs of a surface triangle: twice its area and the cotangents of its
// angles (in the face's vertex order), which give the Dirichlet energy of any linear map of
// it: area * |J|^2 = (1/2) sum_k cot_k |e_k|^2, e_k the image of the edge opposite vertex k.
struct Rest {
  double area2 = 0;
  std::array<double, 3> cot{};
};

Rest rest_of(const Vec3& X0, const Vec3& X1, const Vec3& X2) {
  const Vec3 X[3] = {X0, X1, X2};
  Rest q;
  q.area2 = (X1 - X0).cross(X2 - X0).norm();
  if (q.area2 > 0)
    for (int k = 0; k < 3; ++k) q.cot[k] = (X[(k + 1) % 3] - X[k]).dot(X[(k + 2) % 3] - X[k]) / q.area2;
  return q;
}

// `grad` receives the gradients of the first kGrads vertices (0, 1 or 3; face order). A
// template so the energy-only version (most calls: line searches) and the one-vertex
// version (local descent, with its vertex first) do only their share.
template <int kGrads>
double face_energy(const Vec3& P0, const Vec3& P1, const Vec3& P2, const Rest& rest, const EnergyParams& ep,
                   Vec3* grad) {
  // Two sphere areas: the chord triangle's (what the distortion costs measure) for the
  // expansion term, and det[P0, P1, P2] / 2 (the chord area times the distance of the
  // face's plane to the centre) for the contraction term: equal for small faces, and the
  // latter vanishes exactly when a face folds, so 1/r is a true barrier even for the huge
  // faces of coarse meshes (whose chord area stays large as their plane passes the centre).
  const Vec3 n = (P1 - P0).cross(P2 - P0);
  const double det = P0.dot(n);
  if (!(det > 0)) return kInf;
  const double a0 = 0.5 * rest.area2 * ep.inv_a;
  const double a = std::max(a0, ep.a_min), ia = 1 / a;  // few divisions: they dominate
  const double nn = n.norm(), hb = 0.5 * ep.inv_b;
  const double r = hb * det * ia, ir = 1 / r;
  const double rc = hb * nn * ia, p = ep.power;
  const bool linear = p == 1;
  const double rcp = linear ? rc : std::pow(rc, p), irdp = linear ? ir : std::pow(r, -p);
  double e = linear ? a * (rcp + irdp) : a * (rcp + irdp) / p;
  const Vec3 P[3] = {P0, P1, P2};
  // d(det)/dP_k = P_(k+1) x P_(k+2); d|n|/dP_k = n/|n| x (P_(k+2) - P_(k+1)).
  Vec3 ddet[3], g[3];  // local until the end: no store-to-load round trips through `grad`
  if constexpr (kGrads > 0) {
    const double gc = (linear ? 1.0 : rcp / rc) * hb / nn, gd = irdp * ir;
    for (int k = 0; k < kGrads; ++k) {
      const Vec3& Q = P[(k + 1) % 3];
      const Vec3& R = P[(k + 2) % 3];
      ddet[k] = hb * Q.cross(R);
      g[k] = gc * n.cross(R - Q) - gd * ddet[k];
    }
  }
  if (ep.lambda > 0 && a0 > ep.a_min) {
    // Symmetric Dirichlet with lengths normalised like the areas: D = |J|^2 (a0 = a here).
    const Vec3 E[3] = {P1 - P2, P2 - P0, P0 - P1};  // edge opposite vertex k
    const double c = hb * ia;
    const double D = c * (rest.cot[0] * E[0].squaredNorm() + rest.cot[1] * E[1].squaredNorm() +
                          rest.cot[2] * E[2].squaredNorm());
    const double ir2 = ir * ir, w = 0.5 * ep.lambda * a;
    e += w * D * (1 + ir2);
    if constexpr (kGrads > 0) {
      const double cd = 2 * c * (1 + ir2), cr = 2 * D * ir2 * ir * ia;
      for (int k = 0; k < kGrads; ++k) {
        const int k1 = (k + 1) % 3, k2 = (k + 2) % 3;
        // Vertex k ends the edges opposite k1 (to k2) and opposite k2 (to k1).
        g[k] += w * (cd * (rest.cot[k1] * (P[k] - P[k2]) + rest.cot[k2] * (P[k] - P[k1])) - cr * ddet[k]);
      }
    }
  }
  for (int k = 0; k < kGrads; ++k) grad[k] = g[k];
  return e;
}

// ---------------------------------------------------------------------------------------

class Relaxer {
 public:
  Relaxer(const Eigen::Ref<const Points>& V, ProgressiveMesh& pm, Points& S, double lambda, double power,
          int iterations)
      : V_(V), pm_(pm), S_(S), step_(V.rows(), 0.0), rest_(pm.face_count()), rest_ok_(pm.face_count(), 0),
        iterations_(iterations) {
    ep_.lambda = lambda;
    ep_.power = power;
  }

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

  // Energy of the star of vertex i with i at p (gradient optional).
  double star_energy(int i, const Vec3& p, Vec3* grad) {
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
      for (int tries = 0; tries < 40; ++tries) {
        const Vec3 p1 = (p + h * d).normalized();
        const double e1 = star_energy(i, p1, nullptr);
        if (e1 < e0) {
          // Parabola through e0 (slope -gn) and e1: try its minimiser if it lies further out.
          const double c = (e1 - e0 + gn * h) / (h * h);
          Vec3 pb = p1;
          double eb = e1, hb = h;
          if (c > 0) {
            const double hs = std::min(gn / (2 * c), 4 * h);
            if (hs > 1.2 * h) {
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
        h = std::max(0.1 * h, std::min(0.5 * h, hs));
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
    return c ? 0.1 * s / c : 1e-3;
  }

 private:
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
};

#ifdef SPHARM_HAVE_CHOLMOD
// CHOLMOD's supernodal factorisation (the fastest at these sizes: 0.5 s against 1.3 s
// simplicial at 134K vertices), converted to a simplicial factor for the solves (three
// right-hand sides every L-BFGS step: 5 ms against 10 ms supernodal at 48K, and no BLAS
// threads competing with OpenMP's).
class LaplacianSolver : public Eigen::CholmodSupernodalLLT<Eigen::SparseMatrix<double>> {
 public:
  void compute(const Eigen::SparseMatrix<double>& K) {
    CholmodSupernodalLLT::compute(K);
    if (info() == Eigen::Success &&
        !cholmod_change_factor(CHOLMOD_REAL, 1, 0, 1, 1, m_cholmodFactor, &cholmod()))
      throw std::runtime_error("parameterize: factor conversion failed");
  }
};
#endif

// Global descent steps at full resolution: the gradient of the whole energy smoothed by a
// fixed graph Laplacian (near the optimum the energy's Hessian is close to a combinatorial
// Laplacian: each face contributes O(1) whatever its size), factorised once and reused.
// This moves whole regions at once, which vertex-local sweeps do only slowly.
class GlobalStepper {
 public:
  GlobalStepper(const Eigen::Ref<const Points>& V, const Faces& F) : V_(V), F_(F), n_(int(V.rows())) {
    // Vertex -> (face, slot) lists in CSR form, for a deterministic parallel gradient.
    std::vector<int> count(n_ + 1, 0);
    for (Eigen::Index f = 0; f < F.rows(); ++f)
      for (int k = 0; k < 3; ++k) ++count[F(f, k) + 1];
    for (int i = 0; i < n_; ++i) count[i + 1] += count[i];
    offset_ = count;
    slots_.resize(3 * F.rows());
    for (Eigen::Index f = 0; f < F.rows(); ++f)
      for (int k = 0; k < 3; ++k) slots_[count[F(f, k)]++] = {int(f), k};
    std::vector<Eigen::Triplet<double>> trip;
    trip.reserve(7 * F.rows());
    for (Eigen::Index f = 0; f < F.rows(); ++f)
      for (int k = 0; k < 3; ++k) {
        const int a = F(f, k), b = F(f, (k + 1) % 3);
        // Each interior edge is seen by two faces: weight 1/2 each.
        trip.emplace_back(a, b, -0.5);
        trip.emplace_back(b, a, -0.5);
        trip.emplace_back(a, a, 0.5);
        trip.emplace_back(b, b, 0.5);
      }
    for (int i = 0; i < n_; ++i) trip.emplace_back(i, i, 1e-2);
    K_.resize(n_, n_);
    K_.setFromTriplets(trip.begin(), trip.end());
    solver_.compute(K_);
    if (solver_.info() != Eigen::Success) throw std::runtime_error("parameterize: factorisation failed");
    fe_.resize(F.rows());
    fg_.resize(3 * F.rows());
    rest_.resize(F.rows());
    for (Eigen::Index f = 0; f < F.rows(); ++f) rest_[f] = rest_of(V.row(F(f, 0)), V.row(F(f, 1)), V.row(F(f, 2)));
  }

  double energy(const Points& X, const EnergyParams& ep) {
    const Eigen::Index m = F_.rows();
#pragma omp parallel for schedule(dynamic, 2048) if (m > kParallelFaces)
    for (Eigen::Index f = 0; f < m; ++f)
      fe_[f] = face_energy<0>(X.row(F_(f, 0)), X.row(F_(f, 1)), X.row(F_(f, 2)), rest_[f], ep, nullptr);
    double e = 0;  // summed in face order: the same answer for any thread count
    for (Eigen::Index f = 0; f < m; ++f) e += fe_[f];
    return e;
  }

  // Tangent gradient of the whole energy at X (rows: vertices): each face once, its three
  // vertex gradients gathered per vertex in a fixed order (the same for any thread count).
  Eigen::MatrixXd gradient(const Points& X, const EnergyParams& ep) {
    const Eigen::Index m = F_.rows();
#pragma omp parallel for schedule(dynamic, 2048) if (m > kParallelFaces)
    for (Eigen::Index f = 0; f < m; ++f)
      face_energy<3>(X.row(F_(f, 0)), X.row(F_(f, 1)), X.row(F_(f, 2)), rest_[f], ep, &fg_[3 * f]);
    Eigen::MatrixXd G(n_, 3);
#pragma omp parallel for schedule(dynamic, 1024) if (m > kParallelFaces)
    for (int i = 0; i < n_; ++i) {
      Vec3 g = Vec3::Zero();
      for (int s = offset_[i]; s < offset_[i + 1]; ++s) g += fg_[3 * slots_[s].first + slots_[s].second];
      const Vec3 p = X.row(i);
      G.row(i) = (g - g.dot(p) * p).transpose();
    }
    return G;
  }

  // The smallest t in (0, t_max] where a face folded at t_max by energy() first folds along
  // S + t D (its determinant det[P + t dP, Q + t dQ, R + t dR] is a cubic in t, positive at
  // 0; the normalisation onto the sphere does not change its sign): sampled, then bisected.
  double first_fold(const Points& S, const Eigen::MatrixXd& D, double t_max) const {
    double t_first = t_max;
    for (Eigen::Index f = 0; f < F_.rows(); ++f) {
      if (fe_[f] < kInf) continue;
      const Vec3 A = S.row(F_(f, 0)), B = S.row(F_(f, 1)), C = S.row(F_(f, 2));
      const Vec3 a = D.row(F_(f, 0)), b = D.row(F_(f, 1)), c = D.row(F_(f, 2));
      const double c0 = A.dot(B.cross(C)), c1 = a.dot(B.cross(C)) + A.dot(b.cross(C)) + A.dot(B.cross(c)),
                   c2 = a.dot(b.cross(C)) + a.dot(B.cross(c)) + A.dot(b.cross(c)), c3 = a.dot(b.cross(c));
      auto det = [&](double x) { return ((c3 * x + c2) * x + c1) * x + c0; };
      constexpr int kSamples = 8;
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
      for (int it = 0; it < 40; ++it) {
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
  void run(Points& S, const EnergyParams& ep, int iterations, int memory = 6) {
    std::vector<Eigen::MatrixXd> sv, yv;
    std::vector<double> rho;
    double e0 = energy(S, ep);
    double recent[kStallSteps] = {};
    Eigen::MatrixXd G = gradient(S, ep);
    Points X(n_, 3);
    for (int it = 0; it < iterations; ++it) {
      Eigen::MatrixXd q = G;
      const int k = int(sv.size());
      std::vector<double> alpha(k);
      for (int j = k - 1; j >= 0; --j) {
        alpha[j] = rho[j] * (sv[j].array() * q.array()).sum();
        q -= alpha[j] * yv[j];
      }
      Eigen::MatrixXd r = solver_.solve(q);
      if (k > 0) {
        // Initial scale gamma from the secant condition K s = y / gamma (one sparse
        // product, no second solve).
        const Eigen::MatrixXd Ks = K_ * sv[k - 1];
        const double sKs = (sv[k - 1].array() * Ks.array()).sum();
        if (sKs > 0) r *= sKs * rho[k - 1];
      }
      for (int j = 0; j < k; ++j) {
        const double beta = rho[j] * (yv[j].array() * r.array()).sum();
        r += (alpha[j] - beta) * sv[j];
      }
      Eigen::MatrixXd D = -r;
      for (int i = 0; i < n_; ++i) {
        const Vec3 p = S.row(i);
        Vec3 d = D.row(i);
        D.row(i) = (d - d.dot(p) * p).transpose();
      }
      double slope = (D.array() * G.array()).sum();
      if (!(slope < 0)) {  // not a descent direction: restart from the preconditioned gradient
        sv.clear();
        yv.clear();
        rho.clear();
        D = -solver_.solve(G);
        for (int i = 0; i < n_; ++i) {
          const Vec3 p = S.row(i);
          Vec3 d = D.row(i);
          D.row(i) = (d - d.dot(p) * p).transpose();
        }
        slope = (D.array() * G.array()).sum();
        if (!(slope < 0)) return;
      }
      // With memory the natural step is 1; without, reuse the last accepted scale.
      double t = sv.empty() ? t_ : 1.0;
      bool accepted = false;
      double e1 = e0;
      for (int tries = 0; tries < 30; ++tries) {
#pragma omp parallel for schedule(dynamic, 1024) if (n_ > kParallelFaces / 2)
        for (int i = 0; i < n_; ++i) X.row(i) = (S.row(i) + t * D.row(i)).normalized();
        e1 = energy(X, ep);
        if (e1 <= e0 + 1e-4 * t * slope) {
          accepted = true;
          break;
        }
        // Most rejections at fine levels are folds: back off to half the first fold of the
        // folded faces instead of halving until they clear (several energy evaluations).
        t = e1 < kInf ? 0.5 * t : 0.5 * first_fold(S, D, t);
      }
      if (!accepted) return;
      if (sv.empty()) t_ = 2 * t;
      const Eigen::MatrixXd G1 = gradient(X, ep);
      Eigen::MatrixXd sk = X - S, yk = G1 - G;
      const double sy = (sk.array() * yk.array()).sum();
      if (sy > 1e-12 * sk.squaredNorm()) {
        if (int(sv.size()) == memory) {
          sv.erase(sv.begin());
          yv.erase(yv.begin());
          rho.erase(rho.begin());
        }
        sv.push_back(std::move(sk));
        yv.push_back(std::move(yk));
        rho.push_back(1 / sy);
      }
      S = X;
      G = G1;
      const double de = e0 - e1;
      e0 = e1;
      if (de <= 1e-9 * std::abs(e0)) return;
      // Stalled: the last kStallSteps steps lowered the energy by less than kStall each on
      // average (nearly uniform meshes reach this long before `iterations`).
      recent[it % kStallSteps] = de / std::abs(e0);
      if (it + 1 >= kStallSteps &&
          std::accumulate(std::begin(recent), std::end(recent), 0.0) < kStallSteps * kStall)
        return;
    }
  }

 private:
  const Eigen::Ref<const Points> V_;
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

bool star_valid(ProgressiveMesh& pm, const Points& S, int i) {
  for (int f : pm.star(i)) {
    const Tri& t = pm.face(f);
    const Vec3 a = S.row(t[0]), b = S.row(t[1]), c = S.row(t[2]);
    if (!(a.dot((b - a).cross(c - a)) > 0)) return false;
  }
  return true;
}

// Places the split vertex v next to u, along the bisector of the wedge of faces v takes
// over (seen in u's tangent plane, where det[u, x, y] is the orientation of the directions
// to x and y), close enough that every face around u and v is positively oriented.
bool place_split(ProgressiveMesh& pm, Points& S, const Collapse& rec) {
  const Vec3 pu = S.row(rec.u);
  const Vec3 t1 = pu.unitOrthogonal(), t2 = pu.cross(t1);
  auto angle = [&](int w) {
    const Vec3 x = S.row(w);
    return std::atan2(x.dot(t2), x.dot(t1));
  };
  // The two vertices shared by u and v, and one vertex only v has (if any).
  const std::vector<int> nu = pm.neighbours(rec.u);
  int shared[2] = {-1, -1}, ns = 0, own = -1;
  for (int w : pm.neighbours(rec.v)) {
    if (w == rec.u) continue;
    if (std::binary_search(nu.begin(), nu.end(), w)) {
      if (ns < 2) shared[ns++] = w;
    } else {
      own = w;
    }
  }
  if (ns != 2) return false;
  const double two_pi = 2 * 3.14159265358979323846;
  auto ccw = [&](double from, double to) {  // CCW angle from `from` to `to`, in [0, 2 pi)
    double d = std::fmod(to - from, two_pi);
    return d < 0 ? d + two_pi : d;
  };
  const double ta = angle(shared[0]), tb = angle(shared[1]);
  double start = ta, span = ccw(ta, tb);
  if (own >= 0) {
    // The wedge is the arc between the shared vertices that holds v's own ring.
    if (ccw(ta, angle(own)) > span) {
      start = tb;
      span = ccw(tb, ta);
    }
  } else if (span > 0.5 * two_pi) {
    // v had degree 3: its wedge is the angle of the face (u, a, b), under pi.
    start = tb;
    span = ccw(tb, ta);
  }
  const double th = start + 0.5 * span;
  const Vec3 d = std::cos(th) * t1 + std::sin(th) * t2;
  double len = 0;
  for (int w : pm.neighbours(rec.v)) len = std::max(len, (S.row(w) - S.row(rec.u)).norm());
  double eps = 0.3 * len;
  for (int tries = 0; tries < 80; ++tries, eps *= 0.5) {
    S.row(rec.v) = (pu + eps * d).normalized();
    if (star_valid(pm, S, rec.v) && star_valid(pm, S, rec.u)) {
      return true;
    }
  }
  return false;
}

void place_tetrahedron(ProgressiveMesh& pm, Points& S, int n) {
  std::vector<int> w;
  for (int v = 0; v < n; ++v)
    if (pm.vertex_alive(v)) w.push_back(v);
  const double s = 1 / std::sqrt(3.0);
  const double corners[4][3] = {{s, s, s}, {s, -s, -s}, {-s, s, -s}, {-s, -s, s}};
  for (int k = 0; k < 4; ++k) S.row(w[k]) << corners[k][0], corners[k][1], corners[k][2];
  if (!star_valid(pm, S, w[0])) S.row(w[0]).swap(S.row(w[1]));
  for (int v : w)
    if (!star_valid(pm, S, v)) throw std::runtime_error("parameterize: base tetrahedron is not valid");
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
using Classes = std::vector<std::vector<int>>;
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
void sweep(Relaxer& rx, const Classes& classes, int iterations = 0) {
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
  for (int round = 0; round < 3; ++round) sweep(rx, classes, iterations);
}

}  // namespace

ParameterizeMethod parse_parameterize_method(const std::string& name) {
  if (name == "equal_area") return ParameterizeMethod::EqualArea;
  if (name == "low_stretch") return ParameterizeMethod::LowStretch;
  throw std::invalid_argument("unknown parameterization method '" + name +
                              "' (choose equal_area or low_stretch)");
}

std::string to_string(ParameterizeMethod m) {
  return m == ParameterizeMethod::EqualArea ? "equal_area" : "low_stretch";
}

Points parameterize(const Eigen::Ref<const Points>& V, const Eigen::Ref<const Faces>& F0,
                    const ParameterizeOptions& o, const Progress& progress,
                    const Eigen::Ref<const Points>& initial) {
  require_genus0(V, F0);
  if (!(o.level_growth > 1) || o.level_sweeps < 0 || o.final_sweeps < 0 || o.vertex_iterations < 1 ||
      !(o.tolerance >= 0))
    throw std::invalid_argument("parameterize: invalid options (level_growth > 1, sweeps >= 0, "
                                "vertex_iterations >= 1, tolerance >= 0)");
  const int n = int(V.rows());
  // Work with outward faces; the map's orientation then follows the surface's own.
  Faces F = F0;
  if (signed_volume(F0, V) < 0) F.col(1).swap(F.col(2));
  const double lambda = o.length_weight >= 0 ? o.length_weight
                                             : (o.method == ParameterizeMethod::EqualArea ? 0.3 : 1.0);
  ProgressiveMesh pm(F, n);
  Points S(n, 3);
  Relaxer rx(V, pm, S, lambda, o.area_power, o.vertex_iterations);
  const bool has_initial = initial.rows() > 0;
  if (has_initial) {
    if (initial.rows() != n) throw std::invalid_argument("the initial sphere must have one point per vertex");
    if (!initial.allFinite()) throw std::invalid_argument("the initial sphere has NaN or Inf");
    S = initial;
    S.rowwise().normalize();
    const Certificate c = certify_sphere_map(V, F0, S);
    if (!c.bijective)
      throw std::invalid_argument("the initial sphere is not bijective (" + std::to_string(c.flipped) +
                                  " flipped faces, area sum " + std::to_string(c.area_sum) + ")");
    report(progress, 0.5);
  } else {
    std::vector<Collapse> hist = simplify(pm, V, F, progress);
    if (pm.alive_vertices() != 4)
      throw std::runtime_error("parameterize: the mesh could not be simplified to a tetrahedron");
    place_tetrahedron(pm, S, n);
    rx.renormalise(kCoarseFloor);
    for (int s = 0; s < 4 * o.level_sweeps; ++s) sweep(rx, colour_alive(pm, n));
    double next_level = 4 * o.level_growth;
    const std::size_t K = hist.size();
    for (std::size_t k = K; k-- > 0;) {
      const Collapse& rec = hist[k];
      pm.split(rec);
      rx.faces_changed(rec);
      if (!place_split(pm, S, rec))
        throw std::runtime_error("parameterize: could not place split vertex " + std::to_string(rec.v));
      rx.set_step(rec.v, 0);
      rx.relax(rec.v);
      rx.relax(rec.u);
      rx.relax(rec.v);
      if (pm.alive_vertices() >= next_level || k == 0) {
        rx.renormalise(k == 0 ? kFineFloor : kCoarseFloor);
        if (o.level_global_steps > 0 && pm.alive_vertices() >= 100 && k > 0) {
          level_global(V, pm, S, rx.params(), o.level_global_steps);
          rx.renormalise(kCoarseFloor);
        }
        const Classes classes = colour_alive(pm, n);
        for (int s = 0; s < o.level_sweeps; ++s) sweep(rx, classes);
        next_level = pm.alive_vertices() * o.level_growth;
        report(progress, 0.1 + 0.4 * double(K - k) / K);
      }
    }
  }
  // Final passes at full resolution (a global step, then a local sweep) until the energy
  // stalls.
  GlobalStepper global(V, F);
  const Classes classes = colour_alive(pm, n);
  rx.renormalise(kFineFloor);
  double e_prev = rx.total_energy();
  for (int s = 0; s < o.final_sweeps; ++s) {
    global.run(S, rx.params(), o.global_steps);
    rx.renormalise(kFineFloor);
    sweep(rx, classes);
    polish_worst(rx, pm, n, 3.0, 20);
    rx.renormalise(kFineFloor);
    const double e = rx.total_energy();
    report(progress, 0.5 + 0.5 * double(s + 1) / o.final_sweeps);
    if (e_prev - e <= o.tolerance * e_prev) break;
    e_prev = e;
  }
  const Certificate c = certify_sphere_map(V, F0, S);
  if (!c.bijective)
    throw std::runtime_error("parameterize: the map could not be certified bijective (" +
                             std::to_string(c.flipped) + " flipped faces, area sum " +
                             std::to_string(c.area_sum) + ")");
  report(progress, 1.0);
  return S;
}

}  // namespace spharm
