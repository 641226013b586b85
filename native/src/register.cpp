#include "spharm/register.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>
#include <stdexcept>
#include <vector>

namespace spharm {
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

// The warp of one candidate: rotate by G, then `steps` STPS warps along the landmark
// geodesics from G P to Q. Applied to X (rows).
Points warp(const Eigen::Matrix3d& G, const Points& P, const Points& Q, const Points& X, int steps,
            StpsScheme scheme) {
  const Points start = rotate_rows(P, G);
  Points cur = start, Y = rotate_rows(X, G);
  for (int j = 1; j <= steps; ++j) {
    Points next = Q;
    if (j < steps)
      for (Eigen::Index i = 0; i < P.rows(); ++i)
        next.row(i) = slerp(start.row(i).transpose(), Q.row(i).transpose(), double(j) / steps).transpose();
    Y = Stps(cur, next, scheme)(Y);
    cur = next;
  }
  return Y;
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

struct Scorer {
  Faces F;
  Points X;  // the scoring mesh in the (pre-rotated) frame
  const Points& P;
  const Points& Q;
  StpsScheme scheme;

  DistortionCosts operator()(const Candidate& c) const {
    try {
      return distortion_costs(F, X, warp(c.G, P, Q, X, c.steps, scheme));
    } catch (const std::invalid_argument&) {
      return failed_costs(F.rows());  // e.g. a landmark rotated antipodal to its target
    }
  }
  void score(std::vector<Candidate>& cs) const {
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
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector3d sv = svd.singularValues();
  if (sv[1] <= 1e-12 * sv[0]) throw std::invalid_argument("landmarks are collinear: the rotation is undetermined");
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  D(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1 : 1;  // no reflection
  LandmarkAlignment out;
  out.R = svd.matrixV() * D * svd.matrixU().transpose();
  out.scale = scale ? std::sqrt(sb / sa) : 1.0;
  out.t = cb.transpose() - out.scale * out.R * ca.transpose();
  out.T.topLeftCorner<3, 3>() = out.scale * out.R;
  out.T.topRightCorner<3, 1>() = out.t;
  const Points fit = ((A * out.R.transpose()) * out.scale).rowwise() + out.t.transpose();
  out.rms = std::sqrt((fit - B).squaredNorm() / double(n));
  return out;
}

int untangle(const Eigen::Ref<const Faces>& F, const Eigen::Ref<const Points>& S, Points& Y,
             const std::vector<bool>& fixed, int max_rings) {
  const double orient = signed_volume(F, S) < 0 ? -1.0 : 1.0;
  const Eigen::Index nv = Y.rows(), nf = F.rows();
  // Vertex -> incident faces (CSR).
  std::vector<Eigen::Index> first(size_t(nv) + 1, 0), faces(size_t(3 * nf));
  for (Eigen::Index f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k) ++first[size_t(F(f, k)) + 1];
  for (size_t v = 0; v < size_t(nv); ++v) first[v + 1] += first[v];
  std::vector<Eigen::Index> fill(first.begin(), first.end() - 1);
  for (Eigen::Index f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k) faces[size_t(fill[size_t(F(f, k))]++)] = f;
  auto good = [&](Eigen::Index f) {
    const Eigen::Vector3d a = Y.row(F(f, 0)), b = Y.row(F(f, 1)), c = Y.row(F(f, 2));
    return orient * a.dot(b.cross(c)) > 0;
  };
  // Vertex v is valid where v . n_e > 0 for the unit normals n_e = orient (a x b) of the edges
  // (a, b) of its 1-ring: a convex cone (the ring's kernel). The move maximises the smallest
  // margin min_e v . n_e by a pattern search on the sphere (untangling by max-min, one vertex
  // at a time; neighbours follow in later sweeps when the kernel is empty).
  std::vector<Eigen::Vector3d> normals;
  auto ring_normals = [&](Eigen::Index v) {
    normals.clear();
    for (Eigen::Index i = first[size_t(v)]; i < first[size_t(v) + 1]; ++i) {
      const Eigen::Index f = faces[size_t(i)];
      const int k = F(f, 0) == v ? 0 : (F(f, 1) == v ? 1 : 2);
      const Eigen::Vector3d n = orient * Eigen::Vector3d(Y.row(F(f, (k + 1) % 3))).cross(Eigen::Vector3d(Y.row(F(f, (k + 2) % 3))));
      if (n.norm() > 1e-300) normals.push_back(n.normalized());
    }
  };
  auto margin = [&](const Eigen::Vector3d& x) {
    double m = 1;
    for (const auto& n : normals) m = std::min(m, x.dot(n));
    return m;
  };
  // Size of v's 1-ring (largest distance to a neighbour): the scale of the moves.
  auto ring_size = [&](Eigen::Index v) {
    double h = 0;
    for (Eigen::Index i = first[size_t(v)]; i < first[size_t(v) + 1]; ++i)
      for (int k = 0; k < 3; ++k) h = std::max(h, (Y.row(F(faces[size_t(i)], k)) - Y.row(v)).norm());
    return h;
  };
  // The point of largest smallest margin near v (pattern search from v and its ring mean);
  // `best` comes in as v's margin and leaves as the point's. Needs ring_normals(v) first.
  auto kernel_point = [&](Eigen::Index v, double& best) {
    Eigen::Vector3d x = Y.row(v).transpose(), mean = Eigen::Vector3d::Zero();
    for (Eigen::Index i = first[size_t(v)]; i < first[size_t(v) + 1]; ++i)
      for (int k = 0; k < 3; ++k) mean += Y.row(F(faces[size_t(i)], k)).transpose();
    if (mean.norm() > 1e-300 && margin(mean.normalized()) > best) x = mean.normalized(), best = margin(x);
    for (double h = 0.5 * ring_size(v); h > 1e-9; h *= 0.5) {
      const Eigen::Matrix3d R = rotation_between(Eigen::Vector3d::UnitZ(), x);
      for (bool step = true; step;) {
        step = false;
        for (int d = 0; d < 12 && !step; ++d) {
          const double t = d * 3.14159265358979323846 / 6;
          const Eigen::Vector3d y = (x + h * (std::cos(t) * R.col(0) + std::sin(t) * R.col(1))).normalized();
          const double m = margin(y);
          if (m > best) x = y, best = m, step = true;
        }
      }
    }
    return x;
  };
  std::set<Eigen::Index> active, moved;
  for (Eigen::Index f = 0; f < nf; ++f)
    if (!good(f))
      for (int k = 0; k < 3; ++k) active.insert(F(f, k));
  if (active.empty()) return 0;
  for (int ring = 0; ring <= max_rings; ++ring) {
    for (int sweep = 0; sweep < 30; ++sweep) {
      bool changed = false;
      for (Eigen::Index v : active) {
        if (fixed[size_t(v)]) continue;
        ring_normals(v);
        double best = margin(Y.row(v).transpose());
        if (best > 1e-3 * ring_size(v)) continue;  // comfortably inside its kernel already
        const Eigen::Vector3d x = kernel_point(v, best);
        if (best > margin(Y.row(v).transpose()) + 1e-15) {
          const bool was_bad = margin(Y.row(v).transpose()) <= 0;
          Y.row(v) = x.transpose();
          moved.insert(v);
          changed = changed || was_bad;
        }
      }
      if (!changed) break;
    }
    bool all = true;
    for (Eigen::Index f = 0; f < nf && all; ++f) all = good(f);
    if (all) {
      // Centre the moved vertices in their kernels (max-min margin, a few sweeps): the first
      // pass stops as soon as a vertex is valid and leaves thin triangles behind.
      for (int sweep = 0; sweep < 5; ++sweep)
        for (Eigen::Index v : moved) {
          if (fixed[size_t(v)]) continue;
          ring_normals(v);
          double best = margin(Y.row(v).transpose());
          const Eigen::Vector3d x = kernel_point(v, best);
          Y.row(v) = x.transpose();
        }
      return int(moved.size());
    }
    // Grow the movable set by one ring around the faces still flipped.
    std::set<Eigen::Index> grown = active;
    for (Eigen::Index f = 0; f < nf; ++f)
      if (!good(f))
        for (int k = 0; k < 3; ++k)
          for (Eigen::Index i = first[size_t(F(f, k))]; i < first[size_t(F(f, k)) + 1]; ++i)
            for (int j = 0; j < 3; ++j) grown.insert(F(faces[size_t(i)], j));
    for (Eigen::Index v : active)
      for (Eigen::Index i = first[size_t(v)]; i < first[size_t(v) + 1]; ++i)
        for (int j = 0; j < 3; ++j) grown.insert(F(faces[size_t(i)], j));
    active.swap(grown);
  }
  return -1;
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
      const double a = k * 3.14159265358979323846 / 8;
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

RegisterMethod parse_register_method(const std::string& name) {
  if (name == "bstps") return RegisterMethod::Bstps;
  if (name == "hstps") return RegisterMethod::Hstps;
  if (name == "r-bstps") return RegisterMethod::RBstps;
  if (name == "r-hstps") return RegisterMethod::RHstps;
  throw std::invalid_argument("unknown registration method '" + name +
                              "': choose bstps, hstps, r-bstps or r-hstps");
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

RegisterResult register_landmarks(const Eigen::Ref<const Faces>& F, const Eigen::Ref<const Points>& Sraw,
                                  const Eigen::Ref<const Points>& Praw, const Eigen::Ref<const Points>& Qraw,
                                  const RegisterOptions& o, const Progress& progress) {
  if (Praw.rows() != Qraw.rows() || Praw.rows() < 1)
    throw std::invalid_argument("individual and template need the same number of landmarks (at least one)");
  if (o.top_k < 1 || o.max_level < 1 || o.max_level > 7 || o.max_steps < 1 || o.search_faces < 20)
    throw std::invalid_argument("top_k, max_steps >= 1, max_level in 1..7, search_faces >= 20 required");
  if (F.rows() == 0 || F.minCoeff() < 0 || F.maxCoeff() >= Sraw.rows())
    throw std::invalid_argument("faces are empty or index outside the sphere's vertices");
  const Points S = normalized_rows(Sraw), P0 = normalized_rows(Praw), Q0 = normalized_rows(Qraw);
  const bool rotated = o.method == RegisterMethod::RBstps || o.method == RegisterMethod::RHstps;
  const bool hierarchical = o.method == RegisterMethod::Hstps || o.method == RegisterMethod::RHstps;
  if (o.fold_free) {
    const DistortionCosts own = distortion_costs(F, S, S);
    if (own.flipped > 0)
      throw std::invalid_argument("the individual's map already has " + std::to_string(own.flipped) +
                                  " flipped faces: a fold-free registration needs a bijective map "
                                  "(repair the parameterization or pass fold_free=False)");
  }
  report(progress, 0);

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
  RegisterResult out;
  const bool own_mesh = F.rows() <= o.search_faces;
  Scorer search{F, Sr, P, Q, o.scheme};
  if (!own_mesh) {
    int level = 2;
    while (20.0 * std::pow(4.0, level + 1) <= o.search_faces) ++level;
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
  const Scorer full{F, Sr, P, Q, o.scheme};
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
  };
  // The candidate's warp (costs known from the scoring when its steps were scored), untangled
  // when few faces fold. A warp that fails (e.g. a landmark sent antipodal to its target)
  // keeps the scorer's failed costs, as in the ranking.
  auto realise = [&](const Candidate& c, bool scored) {
    Realised r{c, {}, scored ? c.costs : DistortionCosts{}, 0};
    try {
      r.Y = warp(c.G, P, Q, Sr, c.steps, o.scheme);
    } catch (const std::invalid_argument&) {
      r.costs = failed_costs(F.rows());
      return r;
    }
    if (!scored) r.costs = distortion_costs(F, Sr, r.Y);
    if (o.fold_free && r.costs.flipped > 0 && r.costs.flipped <= repair_limit) {
      Points Yr = r.Y;
      const int moved = untangle(F, Sr, Yr, fixed);
      if (moved >= 0) r.Y = Yr, r.moved = moved, r.costs = distortion_costs(F, Sr, r.Y);
    }
    return r;
  };
  Realised chosen = realise(top.front(), true);
  if (chosen.Y.rows() == 0) warp(top.front().G, P, Q, Sr, top.front().steps, o.scheme);  // its error
  if (chosen.costs.flipped > 0 && o.fold_free) {
    Realised least = chosen;
    bool found = false;
    for (size_t k = 0; k < top.size() && !found; ++k) {
      for (int steps = k == 0 ? 2 : 1; steps <= o.max_steps && !found; steps *= 2) {
        Candidate c = top[k];
        c.steps = steps;
        Realised r = realise(c, steps == 1);
        found = r.costs.flipped == 0;
        if (found || selection_better(r.costs, least.costs)) least = std::move(r);
      }
      report(progress, 0.8 + 0.15 * double(k + 1) / double(top.size()));
    }
    chosen = std::move(least);
  }

  // The result in the template's frame, its costs against the original map, landmark error.
  out.sphere = rotate_rows(chosen.Y, Rt.transpose());
  out.costs = distortion_costs(F, S, out.sphere);
  out.folded = out.costs.flipped > 0;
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
