#include "spharm/register.hpp"

#include "spharm/orientation.hpp"
#include "spharm/rigid.hpp"
#include "spharm/untangle.hpp"

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

namespace spharm {

using constants::kPi;
namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();

double angle_between(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

// Rows of X rotated by R.
Points rotate_rows(const Eigen::Ref<const Points>& X, const Eigen::Matrix3d& R) {
  return X * R.transpose();
}

Points normalized_rows(const Eigen::Ref<const Points>& X) {
  Points Y = X;
  for (Eigen::Index i = 0; i < Y.rows(); ++i) Y.row(i).normalize();
  return Y;
}

Eigen::Vector3d slerp(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double t) {
  const double w = angle_between(a, b);
  if (w < 1e-9) return ((1 - t) * a + t * b).normalized();
  return ((std::sin((1 - t) * w) * a + std::sin(t * w) * b) / std::sin(w)).normalized();
}

// Progress of a loop of unknown cost per pass: reports the fraction at most every 0.05 s of
// work (the callback is cheap, but a pass of a small mesh is microseconds), so a long warp
// answers a cancel within ~0.1 s.
class Ticker {
 public:
  Ticker(const Progress& progress, double p0, double p1) : progress_(progress), p0_(p0), p1_(p1) {}
  void operator()(double fraction) {
    if (!progress_) return;
    const auto now = std::chrono::steady_clock::now();
    if (now - last_ < std::chrono::milliseconds(50)) return;
    last_ = now;
    report(progress_, p0_ + (p1_ - p0_) * fraction);
  }

 private:
  const Progress& progress_;
  double p0_, p1_;
  std::chrono::steady_clock::time_point last_ = std::chrono::steady_clock::now();
};

// The warp of one candidate: rotate by G, then `steps` STPS warps along the landmark
// geodesics from G P to Q. Applied to X (rows). `tick`, if given, hears the fraction of steps.
Points warp(const Eigen::Matrix3d& G, const Points& P, const Points& Q, const Points& X, int steps,
            StpsScheme scheme, Ticker* tick = nullptr) {
  const Points start = rotate_rows(P, G);
  Points cur = start, Y = rotate_rows(X, G);
  for (int j = 1; j <= steps; ++j) {
    if (tick) (*tick)(double(j - 1) / steps);
    Points next = Q;
    if (j < steps)
      for (Eigen::Index i = 0; i < P.rows(); ++i)
        next.row(i) = slerp(start.row(i).transpose(), Q.row(i).transpose(), double(j) / steps).transpose();
    Y = Stps(cur, next, scheme)(Y);
    cur = next;
  }
  return Y;
}

// Landmark pairs (i, j) whose targets coincide while their sources do not: no bijection takes
// two points to one. Angles below 1e-9 rad count as coincident.
std::vector<std::pair<int, int>> coincident_targets(const Points& P, const Points& Q) {
  std::vector<std::pair<int, int>> out;
  for (Eigen::Index i = 0; i < Q.rows(); ++i)
    for (Eigen::Index j = i + 1; j < Q.rows(); ++j)
      if (angle_between(Q.row(i), Q.row(j)) < 1e-9 && angle_between(P.row(i), P.row(j)) >= 1e-9)
        out.push_back({int(i), int(j)});
  return out;
}

// The landmark pairs whose arrangement differs between the spheres: for each pair (i, j) the
// number of third landmarks k on the other side of the great circle through them (orientation
// of (i, j, k) on the individual's sphere against the template's). A smooth warp moves a few
// landmarks across such circles; a swapped or misnumbered pair moves most of them. So the
// pairs of the largest count (at most 5) are named only when it exceeds half the others.
std::vector<std::pair<int, int>> order_conflicts(const Points& P, const Points& Q) {
  const Eigen::Index n = P.rows();
  std::vector<std::pair<int, std::pair<int, int>>> counts;
  for (Eigen::Index i = 0; i < n; ++i)
    for (Eigen::Index j = i + 1; j < n; ++j) {
      int c = 0;
      for (Eigen::Index k = 0; k < n; ++k)
        if (k != i && k != j &&
            orientation(P.row(i), P.row(j), P.row(k)) != orientation(Q.row(i), Q.row(j), Q.row(k)))
          ++c;
      if (2 * c > n - 2) counts.push_back({c, {int(i), int(j)}});
    }
  std::stable_sort(counts.begin(), counts.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
  std::vector<std::pair<int, int>> out;
  for (const auto& c : counts)
    if (out.size() < 5 && c.first == counts.front().first) out.push_back(c.second);
  return out;
}

DistortionCosts failed_costs(Eigen::Index faces) {
  DistortionCosts c;
  c.adc_avg = c.adc_worst = c.ldc_avg = c.ldc_worst = kInf;
  c.flipped = faces;
  return c;
}

struct Candidate {
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();  // sample sent to the north pole
  Eigen::Matrix3d G = Eigen::Matrix3d::Identity();
  DistortionCosts costs;
  int steps = 1;
};

// Kernel matrices up to this many entries are kept (8 bytes each).
constexpr Eigen::Index kKernelEntries = Eigen::Index(1) << 24;

struct Scorer {
  Faces F;
  Points X;  // the scoring mesh in the (pre-rotated) frame
  const Points& P;
  const Points& Q;
  StpsScheme scheme;
  // stps_kernel_matrix(X, P): a one-step warp rotates X and P alike, which leaves it unchanged,
  // so every candidate's one-step warp reuses it (empty until prepare(), or when too large).
  Eigen::MatrixXd K;

  void prepare() {
    if (K.size() == 0 && X.rows() * P.rows() <= kKernelEntries)
      K = stps_kernel_matrix(X, P.rowwise().normalized());
  }
  // warp(G, P, Q, X, steps, scheme), through K when it can.
  Points warped(const Eigen::Matrix3d& G, int steps, Ticker* tick = nullptr) const {
    if (steps != 1 || K.size() == 0) return warp(G, P, Q, X, steps, scheme, tick);
    const Stps s(rotate_rows(P, G), Q, scheme);
    return s.apply(rotate_rows(X, G), s.field_from_kernel(K));
  }
  DistortionCosts operator()(const Candidate& c) const {
    try {
      return distortion_costs(X, warped(c.G, c.steps), F);
    } catch (const std::invalid_argument&) {
      return failed_costs(F.rows());  // e.g. a landmark rotated antipodal to its target
    }
  }
  void score(std::vector<Candidate>& cs) {
    prepare();
#pragma omp parallel for schedule(dynamic, 1)
    for (size_t i = 0; i < cs.size(); ++i) cs[i].costs = (*this)(cs[i]);
  }
};

void sort_candidates(std::vector<Candidate>& cs) {
  std::stable_sort(cs.begin(), cs.end(),
                   [](const Candidate& a, const Candidate& b) { return selection_better(a.costs, b.costs); });
}

// Largest edge angle of an icosphere: "one coarse spacing" of the hierarchical sampling.
double max_edge_angle(const SphereMesh& m) {
  double w = 0;
  for (Eigen::Index f = 0; f < m.F.rows(); ++f)
    for (int k = 0; k < 3; ++k)
      w = std::max(w, angle_between(m.V.row(m.F(f, k)).transpose(), m.V.row(m.F(f, (k + 1) % 3)).transpose()));
  return w;
}

}  // namespace

LandmarkAlignment align_landmarks(const Eigen::Ref<const Points>& A, const Eigen::Ref<const Points>& B,
                                  bool scale) {
  const Eigen::Index n = A.rows();
  if (B.rows() != n) throw std::invalid_argument("individual and template need the same number of landmarks");
  if (n < 3) throw std::invalid_argument("a rigid landmark fit needs at least 3 landmarks");
  if (!A.allFinite() || !B.allFinite()) throw std::invalid_argument("landmarks contain NaN or Inf");
  const Eigen::RowVector3d ca = A.colwise().mean(), cb = B.colwise().mean();
  const Points A0 = A.rowwise() - ca, B0 = B.rowwise() - cb;
  const double sa = A0.squaredNorm(), sb = B0.squaredNorm();
  if (!(sa > 0) || !(sb > 0)) throw std::invalid_argument("landmarks all coincide");
  const Eigen::Matrix3d H = A0.transpose() * B0;
  const KabschRotation rot = kabsch_rotation(H);
  const Eigen::Vector3d sv = rot.singular_values;
  if (sv[1] <= 1e-12 * sv[0]) throw std::invalid_argument("landmarks are collinear: the rotation is undetermined");
  LandmarkAlignment out;
  out.R = rot.R;
  out.scale = scale ? std::sqrt(sb / sa) : 1.0;
  out.t = cb.transpose() - out.scale * out.R * ca.transpose();
  out.T.topLeftCorner<3, 3>() = out.scale * out.R;
  out.T.topRightCorner<3, 1>() = out.t;
  const Points fit = ((A * out.R.transpose()) * out.scale).rowwise() + out.t.transpose();
  out.rms = std::sqrt((fit - B).squaredNorm() / double(n));
  return out;
}

double pole_objective(const Eigen::Vector3d& P, const Eigen::Ref<const Points>& L) {
  return (L * P).cwiseAbs().maxCoeff();
}

Eigen::Vector3d pole_point(const Eigen::Ref<const Points>& Lraw) {
  if (Lraw.rows() < 1) throw std::invalid_argument("no landmarks");
  const Points L = normalized_rows(Lraw);
  const Eigen::Index n = L.rows();
  Eigen::Vector3d best = rotation_between(L.row(0).transpose(), Eigen::Vector3d::UnitZ()).transpose() *
                         Eigen::Vector3d::UnitX();  // orthogonal to the first landmark
  double fbest = pole_objective(best, L);
  auto consider = [&](const Eigen::Vector3d& v) {
    const double nv = v.norm();
    if (!(nv > 1e-12)) return;
    const Eigen::Vector3d p = v / nv;
    const double f = pole_objective(p, L);
    if (f < fbest) fbest = f, best = p;
  };
  if (n <= 60) {
    // Local minima of a max of |linear| terms on the sphere: two terms vanish, or three are
    // equal in modulus (P orthogonal to L_a - s L_b and L_a - t L_c).
    for (Eigen::Index a = 0; a < n; ++a)
      for (Eigen::Index b = a + 1; b < n; ++b) {
        const Eigen::Vector3d la = L.row(a).transpose(), lb = L.row(b).transpose();
        consider(la.cross(lb));
        for (Eigen::Index c = b + 1; c < n; ++c) {
          const Eigen::Vector3d lc = L.row(c).transpose();
          for (double s : {1.0, -1.0})
            for (double t : {1.0, -1.0}) consider((la - s * lb).cross(la - t * lc));
        }
      }
  } else {
    const SphereMesh ico = icosphere(5);
    for (Eigen::Index i = 0; i < ico.V.rows(); ++i) consider(ico.V.row(i).transpose());
  }
  // Pattern search polish (needed after sampling; harmless after enumeration).
  for (double h = 0.02; h > 1e-13;) {
    const Eigen::Matrix3d R = rotation_between(Eigen::Vector3d::UnitZ(), best);
    const Eigen::Vector3d e1 = R.col(0), e2 = R.col(1);
    bool moved = false;
    for (int k = 0; k < 16 && !moved; ++k) {
      const double a = k * kPi / 8;
      const Eigen::Vector3d p = std::cos(h) * best + std::sin(h) * (std::cos(a) * e1 + std::sin(a) * e2);
      if (pole_objective(p.normalized(), L) < fbest) {
        best = p.normalized(), fbest = pole_objective(best, L), moved = true;
      }
    }
    if (!moved) h *= 0.5;
  }
  return best;
}

Eigen::Matrix3d best_spin(const Eigen::Ref<const Points>& A, const Eigen::Ref<const Points>& B) {
  double c = 0, s = 0;
  for (Eigen::Index i = 0; i < A.rows(); ++i) {
    c += A(i, 0) * B(i, 0) + A(i, 1) * B(i, 1);
    s += A(i, 0) * B(i, 1) - A(i, 1) * B(i, 0);
  }
  return Eigen::AngleAxisd(std::atan2(s, c), Eigen::Vector3d::UnitZ()).toRotationMatrix();
}

bool selection_better(const DistortionCosts& a, const DistortionCosts& b) {
  if (a.flipped != b.flipped) return a.flipped < b.flipped;
  if (a.adc_worst != b.adc_worst) return a.adc_worst < b.adc_worst;
  if (a.adc_avg != b.adc_avg) return a.adc_avg < b.adc_avg;
  if (a.ldc_worst != b.ldc_worst) return a.ldc_worst < b.ldc_worst;
  return a.ldc_avg < b.ldc_avg;
}

namespace {

// The method names for messages: "bstps, hstps, r-bstps or r-hstps".
std::string method_choices() {
  std::string s;
  for (size_t i = 0; i < kRegisterMethods.size(); ++i)
    s += (i == 0 ? "" : i + 1 < kRegisterMethods.size() ? ", " : " or ") + to_string(kRegisterMethods[i]);
  return s;
}

}  // namespace

RegisterMethod parse_register_method(const std::string& name) {
  for (const RegisterMethod m : kRegisterMethods)
    if (name == to_string(m)) return m;
  throw std::invalid_argument("unknown registration method '" + name + "': choose " + method_choices());
}

std::string to_string(RegisterMethod m) {
  switch (m) {
    case RegisterMethod::Bstps: return "bstps";
    case RegisterMethod::Hstps: return "hstps";
    case RegisterMethod::RBstps: return "r-bstps";
    case RegisterMethod::RHstps: return "r-hstps";
  }
  return "?";
}

std::string spin_name(bool fit_spin) { return fit_spin ? "fit" : "zero"; }

bool parse_spin(const std::string& name) {
  for (const bool fit : {true, false})
    if (name == spin_name(fit)) return fit;
  throw std::invalid_argument("unknown spin '" + name + "': choose fit or zero");
}

void RegisterOptions::validate() const {
  auto need = [](bool ok, const char* name, const std::string& rule, int value) {
    if (!ok)
      throw std::invalid_argument(std::string("register_landmarks: ") + name + " must be " + rule + ", got " +
                                  std::to_string(value));
  };
  const bool known_method =
      std::find(kRegisterMethods.begin(), kRegisterMethods.end(), method) != kRegisterMethods.end();
  need(known_method, "method", "one of " + method_choices(), int(method));
  const bool known_scheme = scheme == StpsScheme::Tangent || scheme == StpsScheme::Chord || scheme == StpsScheme::Angles;
  need(known_scheme, "scheme", "tangent, chord or angles", int(scheme));
  need(top_k >= 1, "top_k (candidates kept per HSTPS level)", ">= 1", top_k);
  need(max_level >= 1 && max_level <= 7, "max_level (finest icosphere level of rotation axes)", "in 1..7", max_level);
  need(max_steps >= 1, "max_steps (most STPS steps of the fold avoidance)", ">= 1", max_steps);
  need(search_faces >= 20, "search_faces (faces of the scoring mesh)", ">= 20", search_faces);
  need(repair_faces >= -1, "repair_faces (most flipped faces untangled locally)", ">= 0 (or -1 for max(64, M/200))",
       repair_faces);
}

namespace {

// ---- the stages of register_landmarks, in the order it runs them ----

// Input: the individual's map S (N, 3), its faces F (M, 3), landmarks P on S and targets Q on
// the template's sphere (n, 3 each, any length). Gives S, P, Q as unit vectors and F's
// orientation sign; refuses faces outside S, unequal or empty landmark sets, and with
// fold_free a starting map that is not a bijection (no certified warp of it exists).
struct UnitMaps {
  Points S, P, Q;
  int orient = 1;
};
UnitMaps unit_maps(const Eigen::Ref<const Points>& S, const Eigen::Ref<const Faces>& F,
                   const Eigen::Ref<const Points>& P, const Eigen::Ref<const Points>& Q, bool fold_free) {
  if (P.rows() != Q.rows() || P.rows() < 1)
    throw std::invalid_argument("individual and template need the same number of landmarks (at least one)");
  if (F.rows() == 0 || F.minCoeff() < 0 || F.maxCoeff() >= S.rows())
    throw std::invalid_argument("faces are empty or index outside the sphere's vertices");
  UnitMaps u{normalized_rows(S), normalized_rows(P), normalized_rows(Q), 1};
  u.orient = surface_orientation(u.S, F);
  if (fold_free) {
    const SphereCertificate own = certify_sphere(u.S, F, u.orient);
    if (!own.bijective)
      throw std::invalid_argument("the individual's map S is not bijective (" + std::to_string(own.flipped) +
                                  " flipped faces, covers the sphere " + std::to_string(own.coverings()) +
                                  " times): a fold-free registration needs a bijective map; "
                                  "repair the parameterization (sp.parameterize)");
  }
  return u;
}

// Refusal before any search: targets that coincide while their sources do not (`pairs`, from
// coincident_targets). Gives the unchanged map S with its costs (4.2) and area, uncertified.
RegisterResult coincident_refusal(const UnitMaps& u, const Eigen::Ref<const Faces>& F,
                                  std::vector<std::pair<int, int>> pairs) {
  RegisterResult out;
  out.fault_pairs = std::move(pairs);
  out.sphere = u.S;
  out.costs = distortion_costs(u.S, u.S, F);
  out.area_sum = certify_sphere(u.S, F, u.orient).area_sum;
  out.folded = true;
  out.fault = "coincident_targets";
  return out;
}

// Landmark rotation (4.3.3), for the R-variants: Rt takes the template's pole point (the
// minimiser of max_i |P . Q_i|) to the north pole; Ri does the same for the individual's,
// with the sign of its pole point and (fit_spin) the spin about the pole chosen to bring the
// rotated individual landmarks closest to the rotated template's. Identities for BSTPS and
// HSTPS. Takes the unit landmarks P0 (individual), Q0 (template).
struct PoleRotations {
  Eigen::Matrix3d Rt = Eigen::Matrix3d::Identity(), Ri = Eigen::Matrix3d::Identity();
};
PoleRotations landmark_rotation(const Points& P0, const Points& Q0, const RegisterOptions& o) {
  PoleRotations r;
  if (o.method != RegisterMethod::RBstps && o.method != RegisterMethod::RHstps) return r;
  r.Rt = rotation_between(pole_point(Q0), Eigen::Vector3d::UnitZ());
  const Points Qt = rotate_rows(Q0, r.Rt);
  const Eigen::Vector3d pi = pole_point(P0);
  double best = kInf;
  for (double sgn : {1.0, -1.0}) {
    const Eigen::Matrix3d R0 = rotation_between(sgn * pi, Eigen::Vector3d::UnitZ());
    const Points Pr = rotate_rows(P0, R0);
    const Eigen::Matrix3d R = o.fit_spin ? Eigen::Matrix3d(best_spin(Pr, Qt) * R0) : R0;
    const double miss = (rotate_rows(P0, R) - Qt).squaredNorm();
    if (miss < best) best = miss, r.Ri = R;
  }
  return r;
}

// The mesh the rotation search scores candidates on: the individual's own (pre-rotated) map
// Sr with faces F when F has at most search_faces faces, else an icosphere of about
// search_faces faces (the distortion of a warp does not depend on the mesh measuring it, up to
// sampling). P, Q: the landmarks in the frames of Sr and of the rotated template.
Scorer search_mesh(const Eigen::Ref<const Faces>& F, const Points& Sr, const Points& P, const Points& Q,
                   const RegisterOptions& o) {
  Scorer search{F, Sr, P, Q, o.scheme, {}};
  if (F.rows() > o.search_faces) {
    int level = 2;
    while (level < 10 && 20.0 * std::pow(4.0, level + 1) <= o.search_faces) ++level;
    const SphereMesh ico = icosphere(level);
    search.F = ico.F;
    search.X = ico.V;
  }
  return search;
}

// A rotation sample (Alg. 2, step 3): the net rotated so that `axis` becomes the north pole,
// then spun about it by the closed-form spin (fit_spin) or not at all (the paper's gamma = 0).
Candidate candidate_at(const Eigen::Vector3d& axis, const Points& P, const Points& Q, bool fit_spin) {
  Candidate c;
  c.axis = axis.normalized();
  const Eigen::Matrix3d R0 = rotation_between(c.axis, Eigen::Vector3d::UnitZ());
  c.G = fit_spin ? Eigen::Matrix3d(best_spin(rotate_rows(P, R0), Q) * R0) : R0;
  return c;
}

// The rotation search, scored by `search` with the selection rule (4.2.3). BSTPS (Alg. 1):
// the unrotated net alone. HSTPS (Alg. 2): also every axis of icosphere level 1, then at each
// finer level up to max_level the axes within one coarser spacing of the current top K, until
// the best cost stops improving. Gives the top K candidates, best first (one for BSTPS), and
// counts candidates and levels into `out`; reports progress up to 0.7.
std::vector<Candidate> rotation_search(Scorer& search, const Points& P, const Points& Q, const RegisterOptions& o,
                                       RegisterResult& out, const Progress& progress) {
  std::vector<Candidate> top(1);  // the unrotated net (BSTPS / R-BSTPS)
  search.score(top);
  out.candidates = 1;
  if (o.method != RegisterMethod::Hstps && o.method != RegisterMethod::RHstps) return top;
  // Alg. 2: level 1 exhaustive, later levels only around the current top K.
  SphereMesh coarse = icosphere(1);
  std::vector<Candidate> cs;
  for (Eigen::Index i = 0; i < coarse.V.rows(); ++i) cs.push_back(candidate_at(coarse.V.row(i).transpose(), P, Q, o.fit_spin));
  search.score(cs);
  out.candidates += int(cs.size());
  cs.insert(cs.end(), top.begin(), top.end());
  sort_candidates(cs);
  cs.resize(std::min<size_t>(cs.size(), size_t(o.top_k)));
  top = cs;
  out.levels = 1;
  report(progress, 0.15);
  for (int level = 2; level <= o.max_level; ++level) {
    const double spacing = max_edge_angle(coarse) * 1.0001;
    const SphereMesh fine = icosphere(level);
    std::vector<Candidate> fresh;
    for (Eigen::Index i = 0; i < fine.V.rows(); ++i) {
      const Eigen::Vector3d v = fine.V.row(i).transpose();
      bool near = false, seen = false;
      for (const auto& t : top) {
        near = near || angle_between(v, t.axis) <= spacing;
        seen = seen || angle_between(v, t.axis) < 1e-9;
      }
      if (near && !seen) fresh.push_back(candidate_at(v, P, Q, o.fit_spin));
    }
    search.score(fresh);
    out.candidates += int(fresh.size());
    const DistortionCosts previous = top.front().costs;
    fresh.insert(fresh.end(), top.begin(), top.end());
    sort_candidates(fresh);
    fresh.resize(std::min<size_t>(fresh.size(), size_t(o.top_k)));
    top = fresh;
    out.levels = level;
    coarse = fine;
    report(progress, 0.15 + 0.55 * (level - 1) / std::max(1, o.max_level - 1));
    if (!selection_better(top.front().costs, previous)) break;  // the best stopped improving
  }
  return top;
}

// One candidate's warp made into a map: its STPS steps applied to the full mesh, untangled
// locally (fold_free) when it flips few faces, then certified.
struct Realised {
  Candidate c;
  Points Y;
  DistortionCosts costs;
  int moved = 0;
  bool certified = false;
};

// Realises candidates on the full mesh `full` (the pre-rotated map Sr, faces F). `fixed`
// marks the vertices that carry a landmark (never moved by the untangling); repair_limit is
// the most flipped faces untangled locally.
struct Realiser {
  const Scorer& full;
  const Points& Sr;
  const Eigen::Ref<const Faces>& F;
  int orient;
  bool fold_free;
  std::vector<bool> fixed;
  Eigen::Index repair_limit;

  Realiser(const Scorer& full_, const Points& Sr_, const Eigen::Ref<const Faces>& F_, const UnitMaps& u,
           const RegisterOptions& o)
      : full(full_), Sr(Sr_), F(F_), orient(u.orient), fold_free(o.fold_free),
        fixed(size_t(u.S.rows()), false),
        repair_limit(o.repair_faces >= 0 ? Eigen::Index(o.repair_faces)
                                         : std::max<Eigen::Index>(64, F_.rows() / 200)) {
    // Vertices that carry a landmark never move in the untangling (which only fold_free runs).
    for (Eigen::Index i = 0; o.fold_free && i < u.S.rows(); ++i)
      for (Eigen::Index j = 0; j < u.P.rows(); ++j)
        if ((u.S.row(i) - u.P.row(j)).squaredNorm() < 1e-24) fixed[size_t(i)] = true;
  }

  // The candidate's warp (costs known from the scoring when its steps were scored), untangled
  // when few faces fold. A warp that fails (e.g. a landmark sent antipodal to its target)
  // keeps the scorer's failed costs, as in the ranking.
  // The certificate (no flipped face and a single covering) is what `found` means: a warp
  // can flip nothing and still wrap the sphere several times (landmarks in another order).
  Realised operator()(const Candidate& c, bool scored, Ticker* tick) const {
    Realised r{c, {}, scored ? c.costs : DistortionCosts{}, 0};
    try {
      r.Y = full.warped(c.G, c.steps, tick);
    } catch (const std::invalid_argument&) {
      r.costs = failed_costs(F.rows());
      return r;
    }
    if (!scored) r.costs = distortion_costs(Sr, r.Y, F);
    if (fold_free && r.costs.flipped > 0 && r.costs.flipped <= repair_limit) {
      Points Yr = r.Y;
      const int moved = untangle(Sr, F, Yr, fixed);
      if (moved >= 0) r.Y = Yr, r.moved = moved, r.costs = distortion_costs(Sr, r.Y, F);
    }
    r.certified = r.costs.flipped == 0 && certify_sphere(r.Y, F, orient).bijective;
    return r;
  }
};

// The parameter-space warp chosen from the top K (`top`, best first, scored on the full
// mesh): the best candidate's one-step STPS (Alg. 1 / 2's result). With fold_free, when that
// is not certified, each candidate in turn is split into 2, 4, ..., max_steps STPS steps along
// the landmark geodesics until one is certified; otherwise the least-folding result is kept.
// Throws the warp's error when the best candidate's warp itself fails. Reports progress in
// [0.8, 0.95].
Realised fold_free_warp(const Realiser& realise, const std::vector<Candidate>& top, const Points& P,
                        const Points& Q, const Points& Sr, const RegisterOptions& o, const Progress& progress) {
  Realised chosen = realise(top.front(), true, nullptr);
  if (chosen.Y.rows() == 0) warp(top.front().G, P, Q, Sr, top.front().steps, o.scheme);  // its error
  if (chosen.certified || !o.fold_free) return chosen;
  Realised least = chosen;
  bool found = false;
  int doublings = 1;
  while ((std::int64_t(2) << doublings) <= o.max_steps) ++doublings;
  for (size_t k = 0; k < top.size() && !found; ++k) {
    int round = 0;
    for (int steps = k == 0 ? 2 : 1; steps <= o.max_steps && !found; steps *= 2, ++round) {
      Candidate c = top[k];
      c.steps = steps;
      // This candidate's share of [0.8, 0.95], split evenly over its step doublings.
      const double share = 0.15 / double(top.size());
      const double q0 = 0.8 + share * (double(k) + double(round) / (doublings + 1));
      Ticker tick(progress, q0, q0 + share / (doublings + 1));
      Realised r = realise(c, steps == 1, &tick);
      found = r.certified;
      if (found || (!least.certified && selection_better(r.costs, least.costs))) least = std::move(r);
      if (steps > o.max_steps / 2) break;  // the next doubling would overflow past max_steps
    }
    report(progress, 0.8 + 0.15 * double(k + 1) / double(top.size()));
  }
  return least;
}

// The largest angle between corresponding rows of X and Y.
double max_row_angle(const Points& X, const Points& Y) {
  double w = 0;
  for (Eigen::Index i = 0; i < X.rows(); ++i) w = std::max(w, angle_between(X.row(i).transpose(), Y.row(i).transpose()));
  return w;
}

// The result in the template's frame (4.3.3: the inverse of the template's pole rotation Rt
// applied to the warped map), its distortion costs (4.2) against the original map, its
// certificate and, when uncertified, the landmark pairs at fault; the rigid rotation of the
// net and the landmark error (max angle between warped P and Q). Fills `out`.
void template_frame_result(RegisterResult& out, const Realised& chosen, const UnitMaps& u,
                           const Eigen::Ref<const Faces>& F, const PoleRotations& pr, const Points& P,
                           const Points& Q, StpsScheme scheme) {
  out.sphere = rotate_rows(chosen.Y, pr.Rt.transpose());
  out.costs = distortion_costs(u.S, out.sphere, F);
  const SphereCertificate cert = certify_sphere(out.sphere, F, u.orient);
  out.area_sum = cert.area_sum;
  out.certified = cert.bijective;
  out.folded = !out.certified;
  if (!out.certified) {
    out.fault_pairs = order_conflicts(u.P, u.Q);
    out.fault = out.costs.flipped > 0 ? "flipped_faces" : "multiple_covering";
  }
  out.steps = chosen.c.steps;
  out.repaired = chosen.moved;
  out.template_rotation = pr.Rt;
  out.rotation = pr.Rt.transpose() * chosen.c.G * pr.Ri;
  out.landmark_error =
      max_row_angle(rotate_rows(warp(chosen.c.G, P, Q, P, chosen.c.steps, scheme), pr.Rt.transpose()), u.Q);
}

}  // namespace

RegisterResult register_landmarks(const Eigen::Ref<const Points>& Sraw, const Eigen::Ref<const Faces>& F,
                                  const Eigen::Ref<const Points>& Praw, const Eigen::Ref<const Points>& Qraw,
                                  const RegisterOptions& o, const Progress& progress) {
  o.validate();
  const UnitMaps u = unit_maps(Sraw, F, Praw, Qraw, o.fold_free);
  report(progress, 0);
  // Two landmarks sent to one point: no warp can be a bijection; refuse before searching.
  std::vector<std::pair<int, int>> coincident = coincident_targets(u.P, u.Q);
  if (!coincident.empty()) return coincident_refusal(u, F, std::move(coincident));

  const PoleRotations pr = landmark_rotation(u.P, u.Q, o);
  const Points P = rotate_rows(u.P, pr.Ri), Q = rotate_rows(u.Q, pr.Rt);
  const Points Sr = rotate_rows(u.S, pr.Ri);
  RegisterResult out;
  Scorer search = search_mesh(F, Sr, P, Q, o);
  out.search_faces = int(search.F.rows());
  std::vector<Candidate> top = rotation_search(search, P, Q, o, out, progress);

  // Final scoring on the full mesh (exact when the search already used it).
  const bool own_mesh = F.rows() <= o.search_faces;
  Scorer full_mesh{F, Sr, P, Q, o.scheme, {}};
  Scorer& full = own_mesh ? search : full_mesh;  // the search's kernel when it used this mesh
  if (!own_mesh) full.score(top);
  sort_candidates(top);
  report(progress, 0.8);
  const Realised chosen = fold_free_warp(Realiser(full, Sr, F, u, o), top, P, Q, Sr, o, progress);
  template_frame_result(out, chosen, u, F, pr, P, Q, o.scheme);
  report(progress, 1);
  return out;
}

}  // namespace spharm
