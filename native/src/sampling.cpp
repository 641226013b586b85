#include "spharm/sampling.hpp"

#include <cmath>
#include <map>
#include <stdexcept>
#include <utility>

namespace spharm {

SphereMesh icosphere(int level) {
  if (level < 0 || level > 10)
    throw std::invalid_argument("icosphere level must be in 0..10 (level 10 has 10M vertices)");
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  std::vector<Eigen::Vector3d> v = {{-1, t, 0}, {1, t, 0},  {-1, -t, 0}, {1, -t, 0},
                                    {0, -1, t}, {0, 1, t},  {0, -1, -t}, {0, 1, -t},
                                    {t, 0, -1}, {t, 0, 1},  {-t, 0, -1}, {-t, 0, 1}};
  for (auto& p : v) p.normalize();
  std::vector<Eigen::Vector3i> f = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                                    {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                                    {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                                    {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  for (int k = 0; k < level; ++k) {
    std::map<std::pair<int, int>, int> mid;
    auto midpoint = [&](int a, int b) {
      const auto key = std::minmax(a, b);
      auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      v.push_back((v[a] + v[b]).normalized());
      return mid[key] = int(v.size()) - 1;
    };
    std::vector<Eigen::Vector3i> g;
    g.reserve(f.size() * 4);
    for (const auto& tri : f) {
      const int a = midpoint(tri[0], tri[1]), b = midpoint(tri[1], tri[2]), c = midpoint(tri[2], tri[0]);
      g.push_back({tri[0], a, c});
      g.push_back({tri[1], b, a});
      g.push_back({tri[2], c, b});
      g.push_back({a, b, c});
    }
    f.swap(g);
  }
  SphereMesh m;
  m.V.resize(Eigen::Index(v.size()), 3);
  m.F.resize(Eigen::Index(f.size()), 3);
  for (size_t i = 0; i < v.size(); ++i) m.V.row(Eigen::Index(i)) = v[i].transpose();
  for (size_t i = 0; i < f.size(); ++i) m.F.row(Eigen::Index(i)) = f[i].transpose();
  return m;
}

SphereMesh latlong_grid(int n_theta, int n_phi) {
  if (n_theta < 3 || n_phi < 3)
    throw std::invalid_argument("latlong_grid needs n_theta >= 3 (both poles and one ring) and n_phi >= 3");
  if (double(n_theta) * n_phi > 5e7) throw std::invalid_argument("latlong_grid too large (over 5e7 vertices)");
  const double pi = constants::kPi;
  const int rings = n_theta - 2;
  SphereMesh m;
  m.V.resize(Eigen::Index(rings) * n_phi + 2, 3);
  m.V.row(0) << 0, 0, 1;
  for (int i = 1; i <= rings; ++i) {
    const double th = pi * i / (n_theta - 1);
    for (int j = 0; j < n_phi; ++j) {
      const double ph = 2 * pi * j / n_phi;
      m.V.row(1 + Eigen::Index(i - 1) * n_phi + j) << std::sin(th) * std::cos(ph),
          std::sin(th) * std::sin(ph), std::cos(th);
    }
  }
  const int south = int(m.V.rows()) - 1;
  m.V.row(south) << 0, 0, -1;
  auto at = [&](int ring, int j) { return 1 + (ring - 1) * n_phi + (j % n_phi); };
  std::vector<Eigen::Vector3i> f;
  // Outward orientation: increasing phi is counter-clockwise seen from above the north pole.
  for (int j = 0; j < n_phi; ++j) f.push_back({0, at(1, j), at(1, j + 1)});
  for (int i = 1; i < rings; ++i)
    for (int j = 0; j < n_phi; ++j) {
      const int a = at(i, j), b = at(i, j + 1), c = at(i + 1, j), d = at(i + 1, j + 1);
      f.push_back({a, c, d});
      f.push_back({a, d, b});
    }
  for (int j = 0; j < n_phi; ++j) f.push_back({south, at(rings, j + 1), at(rings, j)});
  m.F.resize(Eigen::Index(f.size()), 3);
  for (size_t i = 0; i < f.size(); ++i) m.F.row(Eigen::Index(i)) = f[i].transpose();
  return m;
}

}  // namespace spharm
