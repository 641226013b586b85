// Local untangling of a sphere map (register.hpp's fold_free): see untangle.hpp.
#include "spharm/untangle.hpp"

#include <algorithm>
#include <cmath>
#include <set>

#include "spharm/orientation.hpp"
#include "spharm/stps.hpp"

namespace spharm {

using constants::kPi;

int untangle(const Eigen::Ref<const Points>& S, const Eigen::Ref<const Faces>& F, Points& Y,
             const std::vector<bool>& fixed, int max_rings) {
  const int orient = surface_orientation(S, F);
  const Eigen::Index nv = Y.rows(), nf = F.rows();
  // Vertex -> incident faces (CSR).
  std::vector<Eigen::Index> first(size_t(nv) + 1, 0), faces(size_t(3 * nf));
  for (Eigen::Index f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k) ++first[size_t(F(f, k)) + 1];
  for (size_t v = 0; v < size_t(nv); ++v) first[v + 1] += first[v];
  std::vector<Eigen::Index> fill(first.begin(), first.end() - 1);
  for (Eigen::Index f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k) faces[size_t(fill[size_t(F(f, k))]++)] = f;
  auto good = [&](Eigen::Index f) { return orient * orientation(Y.row(F(f, 0)), Y.row(F(f, 1)), Y.row(F(f, 2))) > 0; };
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
          const double t = d * kPi / 6;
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

}  // namespace spharm
