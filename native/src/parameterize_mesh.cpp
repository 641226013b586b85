// Input validation (genus-0 triangulation) and the bijectivity certificate of a sphere map.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numeric>
#include <stdexcept>
#include <string>
#include <vector>

#include "spharm/distortion.hpp"
#include "spharm/parameterize.hpp"

namespace spharm {

namespace {

constexpr double kPi = 3.14159265358979323846;

int find_root(std::vector<int>& parent, int x) {
  while (parent[x] != x) x = parent[x] = parent[parent[x]];
  return x;
}

}  // namespace

void require_genus0(const Eigen::Ref<const Points>& V, const Eigen::Ref<const Faces>& F) {
  const Eigen::Index n = V.rows(), m = F.rows();
  if (n < 4 || m < 4) throw std::invalid_argument("a closed mesh needs at least 4 vertices and 4 faces");
  if (!V.allFinite()) throw std::invalid_argument("vertex coordinates contain NaN or Inf");
  if (F.minCoeff() < 0 || F.maxCoeff() >= n) throw std::invalid_argument("face indices out of range");
  std::vector<int> used(n, 0);
  for (Eigen::Index f = 0; f < m; ++f) {
    const int a = F(f, 0), b = F(f, 1), c = F(f, 2);
    if (a == b || b == c || c == a)
      throw std::invalid_argument("face " + std::to_string(f) + " repeats a vertex");
    used[a] = used[b] = used[c] = 1;
  }
  for (Eigen::Index i = 0; i < n; ++i)
    if (!used[i]) throw std::invalid_argument("vertex " + std::to_string(i) + " is in no face");
  // Directed half-edges, sorted: each must be unique and have its twin (closed, manifold,
  // consistently oriented).
  std::vector<std::pair<std::uint64_t, int>> he(3 * m);
  for (Eigen::Index f = 0; f < m; ++f)
    for (int k = 0; k < 3; ++k)
      he[3 * f + k] = {std::uint64_t(F(f, k)) * std::uint64_t(n) + std::uint64_t(F(f, (k + 1) % 3)), int(f)};
  std::sort(he.begin(), he.end());
  for (std::size_t i = 1; i < he.size(); ++i)
    if (he[i].first == he[i - 1].first)
      throw std::invalid_argument("an edge is used twice in the same direction (non-manifold edge or "
                                  "inconsistent face orientation) near vertex " +
                                  std::to_string(he[i].first / n));
  auto face_of = [&](int a, int b) -> int {
    const std::uint64_t key = std::uint64_t(a) * std::uint64_t(n) + std::uint64_t(b);
    auto it = std::lower_bound(he.begin(), he.end(), std::make_pair(key, -1));
    return (it != he.end() && it->first == key) ? it->second : -1;
  };
  for (const auto& h : he)
    if (face_of(int(h.first % n), int(h.first / n)) < 0)
      throw std::invalid_argument("the mesh is not closed (boundary edge at vertex " +
                                  std::to_string(h.first / n) + ")");
  // Each vertex's faces must form one fan (no pinched vertices).
  std::vector<int> degree(n, 0), start(n, -1);
  for (Eigen::Index f = 0; f < m; ++f)
    for (int k = 0; k < 3; ++k) {
      ++degree[F(f, k)];
      start[F(f, k)] = int(f);
    }
  for (Eigen::Index v = 0; v < n; ++v) {
    int f = start[v], steps = 0;
    do {
      int k = 0;
      while (F(f, k) != v) ++k;
      const int prev = F(f, (k + 2) % 3);  // half-edge prev -> v; the next face has v -> prev
      f = face_of(int(v), prev);
      ++steps;
    } while (f != start[v] && steps <= degree[v]);
    if (steps != degree[v])
      throw std::invalid_argument("vertex " + std::to_string(v) + " is non-manifold (pinched)");
  }
  std::vector<int> parent(n);
  std::iota(parent.begin(), parent.end(), 0);
  for (Eigen::Index f = 0; f < m; ++f)
    for (int k = 1; k < 3; ++k) parent[find_root(parent, F(f, 0))] = find_root(parent, F(f, k));
  for (Eigen::Index v = 1; v < n; ++v)
    if (find_root(parent, int(v)) != find_root(parent, 0))
      throw std::invalid_argument("the mesh has more than one connected component");
  const Eigen::Index euler = n - 3 * m / 2 + m;
  if (euler != 2)
    throw std::invalid_argument("the mesh is not genus 0 (Euler characteristic " + std::to_string(euler) +
                                ", genus " + std::to_string((2 - euler) / 2) + ")");
}

Certificate certify_sphere_map(const Eigen::Ref<const Points>& V, const Eigen::Ref<const Faces>& F,
                               const Eigen::Ref<const Points>& S, double tol) {
  if (S.rows() != V.rows()) throw std::invalid_argument("the sphere map must have one point per vertex");
  if (F.rows() == 0 || F.minCoeff() < 0 || F.maxCoeff() >= V.rows())
    throw std::invalid_argument("face indices out of range");
  Certificate c;
  if (!S.allFinite()) {
    c.flipped = F.rows();
    return c;
  }
  const double orient = signed_volume(F, V) < 0 ? -1.0 : 1.0;
  double sum = 0;
  Eigen::Index flipped = 0;
#pragma omp parallel for reduction(+ : flipped) schedule(static)
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const Eigen::Vector3d a = S.row(F(f, 0)).normalized(), b = S.row(F(f, 1)).normalized(),
                          cc = S.row(F(f, 2)).normalized();
    // a.((b - a) x (c - a)) = det[a, b, c], without the cancellation of a.(b x c).
    if (!(orient * a.dot((b - a).cross(cc - a)) > 0)) ++flipped;  // NaN counts as folded
  }
  // The area sum is accumulated in face order, outside OpenMP, for identical answers.
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    sum += spherical_triangle_area(S.row(F(f, 0)).normalized(), S.row(F(f, 1)).normalized(),
                                   S.row(F(f, 2)).normalized());
  c.flipped = flipped;
  c.area_sum = orient * sum;
  c.bijective = flipped == 0 && std::abs(c.area_sum - 4 * kPi) <= tol * 4 * kPi;
  return c;
}

}  // namespace spharm
