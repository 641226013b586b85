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

bool parse_spin(const std::string& name) {
  if (name == "fit" || name == "zero") return name == "fit";
  throw std::invalid_argument("unknown spin '" + name + "': choose fit or zero");
}

std::string spin_name(bool fit_spin) { return fit_spin ? "fit" : "zero"; }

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

RegisterResult register_landmarks(const Eigen::Ref<const Points>& Sraw, const Eigen::Ref<const Faces>& F,
                                  const Eigen::Ref<const Points>& Praw, const Eigen::Ref<const Points>& Qraw,
                                  const RegisterOptions& o, const Progress& progress) {
  o.validate();
  if (Praw.rows() != Qraw.rows() || Praw.rows() < 1)
    throw std::invalid_argument("individual and template need the same number of landmarks (at least one)");
  if (F.rows() == 0 || F.minCoeff() < 0 || F.maxCoeff() >= Sraw.rows())
    throw std::invalid_argument("faces are empty or index outside the sphere's vertices");
  const Points S = normalized_rows(Sraw), P0 = normalized_rows(Praw), Q0 = normalized_rows(Qraw);
  const bool rotated = o.method == RegisterMethod::RBstps || o.method == RegisterMethod::RHstps;
  const bool hierarchical = o.method == RegisterMethod::Hstps || o.method == RegisterMethod::RHstps;
  const int orient = surface_orientation(S, F);
  if (o.fold_free) {
    const SphereCertificate own = certify_sphere(S, F, orient);
    if (!own.bijective)
      throw std::invalid_argument("the individual's map S is not bijective (" + std::to_string(own.flipped) +
                                  " flipped faces, covers the sphere " + std::to_string(own.coverings()) +
                                  " times): a fold-free registration needs a bijective map; "
                                  "repair the parameterization (sp.parameterize)");
  }
  report(progress, 0);
  RegisterResult out;
  // Two landmarks sent to one point: no warp can be a bijection; refuse before searching.
  out.fault_pairs = coincident_targets(P0, Q0);
  if (!out.fault_pairs.empty()) {
    out.sphere = S;
    out.costs = distortion_costs(S, S, F);
    out.area_sum = certify_sphere(S, F, orient).area_sum;
    out.folded = true;
    out.fault = "coincident_targets";
    return out;
  }

  // 4.3.3: pole rotations. The individual's pole sign and spin are chosen to match the template.
  Eigen::Matrix3d Rt = Eigen::Matrix3d::Identity(), Ri = Eigen::Matrix3d::Identity();
  if (rotated) {
    Rt = rotation_between(pole_point(Q0), Eigen::Vector3d::UnitZ());
    const Points Qt = rotate_rows(Q0, Rt);
    const Eigen::Vector3d pi = pole_point(P0);
    double best = kInf;
    for (double sgn : {1.0, -1.0}) {
      const Eigen::Matrix3d R0 = rotation_between(sgn * pi, Eigen::Vector3d::UnitZ());
      const Points Pr = rotate_rows(P0, R0);
      const Eigen::Matrix3d R = o.fit_spin ? Eigen::Matrix3d(best_spin(Pr, Qt) * R0) : R0;
      const double miss = (rotate_rows(P0, R) - Qt).squaredNorm();
      if (miss < best) best = miss, Ri = R;
    }
  }
  const Points P = rotate_rows(P0, Ri), Q = rotate_rows(Q0, Rt);
  const Points Sr = rotate_rows(S, Ri);

  // Scoring mesh for the search: own mesh when small enough, else an icosphere.
  const bool own_mesh = F.rows() <= o.search_faces;
  Scorer search{F, Sr, P, Q, o.scheme, {}};
  if (!own_mesh) {
    int level = 2;
    while (level < 10 && 20.0 * std::pow(4.0, level + 1) <= o.search_faces) ++level;
    const SphereMesh ico = icosphere(level);
    search.F = ico.F;
    search.X = ico.V;
  }
  out.search_faces = int(search.F.rows());

  auto candidate_at = [&](const Eigen::Vector3d& axis) {
    Candidate c;
    c.axis = axis.normalized();
    const Eigen::Matrix3d R0 = rotation_between(c.axis, Eigen::Vector3d::UnitZ());
    c.G = o.fit_spin ? Eigen::Matrix3d(best_spin(rotate_rows(P, R0), Q) * R0) : R0;
    return c;
  };

  std::vector<Candidate> top(1);  // the unrotated net (BSTPS / R-BSTPS)
  search.score(top);
  out.candidates = 1;
  if (hierarchical) {
    // Alg. 2: level 1 exhaustive, later levels only around the current top K.
    SphereMesh coarse = icosphere(1);
    std::vector<Candidate> cs;
    for (Eigen::Index i = 0; i < coarse.V.rows(); ++i) cs.push_back(candidate_at(coarse.V.row(i).transpose()));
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
        if (near && !seen) fresh.push_back(candidate_at(v));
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
  }

  // Final scoring on the full mesh (exact when the search already used it).
  Scorer full_mesh{F, Sr, P, Q, o.scheme, {}};
  Scorer& full = own_mesh ? search : full_mesh;  // the search's kernel when it used this mesh
  if (!own_mesh) full.score(top);
  sort_candidates(top);
  report(progress, 0.8);
  // Vertices that carry a landmark never move in the untangling (which only fold_free runs).
  std::vector<bool> fixed(size_t(S.rows()), false);
  for (Eigen::Index i = 0; o.fold_free && i < S.rows(); ++i)
    for (Eigen::Index j = 0; j < P0.rows(); ++j)
      if ((S.row(i) - P0.row(j)).squaredNorm() < 1e-24) fixed[size_t(i)] = true;
  const Eigen::Index repair_limit =
      o.repair_faces >= 0 ? Eigen::Index(o.repair_faces) : std::max<Eigen::Index>(64, F.rows() / 200);
  struct Realised {
    Candidate c;
    Points Y;
    DistortionCosts costs;
    int moved = 0;
    bool certified = false;
  };
  // The candidate's warp (costs known from the scoring when its steps were scored), untangled
  // when few faces fold. A warp that fails (e.g. a landmark sent antipodal to its target)
  // keeps the scorer's failed costs, as in the ranking.
  // The certificate (no flipped face and a single covering) is what `found` means: a warp
  // can flip nothing and still wrap the sphere several times (landmarks in another order).
  auto realise = [&](const Candidate& c, bool scored, Ticker* tick) {
    Realised r{c, {}, scored ? c.costs : DistortionCosts{}, 0};
    try {
      r.Y = full.warped(c.G, c.steps, tick);
    } catch (const std::invalid_argument&) {
      r.costs = failed_costs(F.rows());
      return r;
    }
    if (!scored) r.costs = distortion_costs(Sr, r.Y, F);
    if (o.fold_free && r.costs.flipped > 0 && r.costs.flipped <= repair_limit) {
      Points Yr = r.Y;
      const int moved = untangle(Sr, F, Yr, fixed);
      if (moved >= 0) r.Y = Yr, r.moved = moved, r.costs = distortion_costs(Sr, r.Y, F);
    }
    r.certified = r.costs.flipped == 0 && certify_sphere(r.Y, F, orient).bijective;
    return r;
  };
  Realised chosen = realise(top.front(), true, nullptr);
  if (chosen.Y.rows() == 0) warp(top.front().G, P, Q, Sr, top.front().steps, o.scheme);  // its error
  if (!chosen.certified && o.fold_free) {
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
    chosen = std::move(least);
  }

  // The result in the template's frame, its costs against the original map, landmark error.
  out.sphere = rotate_rows(chosen.Y, Rt.transpose());
  out.costs = distortion_costs(S, out.sphere, F);
  const SphereCertificate cert = certify_sphere(out.sphere, F, orient);
  out.area_sum = cert.area_sum;
  out.certified = cert.bijective;
  out.folded = !out.certified;
  if (!out.certified) {
    out.fault_pairs = order_conflicts(P0, Q0);
    out.fault = out.costs.flipped > 0 ? "flipped_faces" : "multiple_covering";
  }
  out.steps = chosen.c.steps;
  out.repaired = chosen.moved;
  out.template_rotation = Rt;
  out.rotation = Rt.transpose() * chosen.c.G * Ri;
  const Points moved = rotate_rows(warp(chosen.c.G, P, Q, P, chosen.c.steps, o.scheme), Rt.transpose());
  for (Eigen::Index i = 0; i < P0.rows(); ++i)
    out.landmark_error = std::max(out.landmark_error, angle_between(moved.row(i).transpose(), Q0.row(i).transpose()));
  report(progress, 1);
  return out;
}

}  // namespace spharm
