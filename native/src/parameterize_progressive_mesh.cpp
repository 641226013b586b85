// Progressive mesh: simplification to a tetrahedron and fold-free vertex splits.
#include "parameterize_progressive_mesh.hpp"

#include "spharm/types.hpp"

#include <cmath>
#include <functional>
#include <queue>
#include <stdexcept>
#include <tuple>

namespace spharm::param {

namespace {
// A split vertex is first tried this fraction of its longest new edge away from its parent,
// then at halved offsets, up to kSplitTries times.
constexpr double kSplitOffset = 0.3;
constexpr int kSplitTries = 80;
}  // namespace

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
  const double two_pi = 2 * constants::kPi;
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
  double eps = kSplitOffset * len;
  for (int tries = 0; tries < kSplitTries; ++tries, eps *= 0.5) {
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

}  // namespace spharm::param
