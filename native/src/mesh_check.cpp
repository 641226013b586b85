#include "spharm/mesh_check.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>
#include <sstream>
#include <utility>

#include "spharm/orientation.hpp"

namespace spharm {

using constants::kPi;

const char* to_string(MeshDefect d) {
  switch (d) {
    case MeshDefect::none: return "none";
    case MeshDefect::empty: return "empty";
    case MeshDefect::non_finite: return "non_finite";
    case MeshDefect::coordinate_overflow: return "coordinate_overflow";
    case MeshDefect::index_out_of_range: return "index_out_of_range";
    case MeshDefect::repeated_index_faces: return "repeated_index_faces";
    case MeshDefect::degenerate_faces: return "degenerate_faces";
    case MeshDefect::duplicate_faces: return "duplicate_faces";
    case MeshDefect::open_boundary: return "open_boundary";
    case MeshDefect::non_manifold_edge: return "non_manifold_edge";
    case MeshDefect::non_manifold_vertex: return "non_manifold_vertex";
    case MeshDefect::multiple_components: return "multiple_components";
    case MeshDefect::inconsistent_orientation: return "inconsistent_orientation";
    case MeshDefect::genus: return "genus";
    case MeshDefect::unreferenced_vertices: return "unreferenced_vertices";
  }
  return "unknown";
}

namespace {

using Index = Eigen::Index;
using Edge = std::pair<int, int>;  // (a, b) with a < b
constexpr std::size_t kShown = 5;  // offending indices quoted in a message

class UnionFind {
 public:
  explicit UnionFind(Index n) : parent_(static_cast<std::size_t>(n)) {
    std::iota(parent_.begin(), parent_.end(), Index(0));
  }
  Index find(Index x) {
    while (parent_[x] != x) x = parent_[x] = parent_[parent_[x]];  // path halving
    return x;
  }
  void unite(Index a, Index b) {
    a = find(a);
    b = find(b);
    if (a != b) parent_[std::max(a, b)] = std::min(a, b);
  }

 private:
  std::vector<Index> parent_;
};

// One directed edge F(face, local) -> F(face, local + 1), keyed by its undirected edge.
struct HalfEdge {
  std::uint64_t key;
  int face;
  int local;
  bool operator<(const HalfEdge& o) const {
    return key != o.key ? key < o.key : (face != o.face ? face < o.face : local < o.local);
  }
};

// The steps of check_mesh in their order, one defect each.
enum class Check {
  empty, non_finite, overflow, out_of_range, repeated_index, duplicate_faces, open_boundary,
  non_manifold_edge, non_manifold_vertex, components, orientation, genus, unreferenced,
  zero_area,
};
constexpr Check kOrder[] = {
    Check::empty, Check::non_finite, Check::overflow, Check::out_of_range, Check::repeated_index,
    Check::duplicate_faces, Check::open_boundary, Check::non_manifold_edge,
    Check::non_manifold_vertex, Check::components, Check::orientation, Check::genus,
    Check::unreferenced, Check::zero_area};

MeshDefect defect_of(Check c) {
  switch (c) {
    case Check::empty: return MeshDefect::empty;
    case Check::non_finite: return MeshDefect::non_finite;
    case Check::overflow: return MeshDefect::coordinate_overflow;
    case Check::out_of_range: return MeshDefect::index_out_of_range;
    case Check::repeated_index: return MeshDefect::repeated_index_faces;
    case Check::duplicate_faces: return MeshDefect::duplicate_faces;
    case Check::open_boundary: return MeshDefect::open_boundary;
    case Check::non_manifold_edge: return MeshDefect::non_manifold_edge;
    case Check::non_manifold_vertex: return MeshDefect::non_manifold_vertex;
    case Check::components: return MeshDefect::multiple_components;
    case Check::orientation: return MeshDefect::inconsistent_orientation;
    case Check::genus: return MeshDefect::genus;
    case Check::unreferenced: return MeshDefect::unreferenced_vertices;
    case Check::zero_area: return MeshDefect::degenerate_faces;
  }
  return MeshDefect::none;
}

// Facts plus the offending elements behind them, kept for the message and the selection.
struct Analysis {
  MeshFacts facts;
  std::vector<int> non_finite, pinched, pinched_fans, unreferenced, outside_largest;
  std::vector<Index> out_of_range, repeated, zero_area, overflow, flip;
  std::vector<std::pair<Index, Index>> duplicates;  // (face, earlier face, same vertices)
  std::vector<Edge> boundary, non_manifold, conflicts;
  Index first_non_manifold_faces = 0;  // faces on the first non-manifold edge
};

std::string plural(Index n, const char* one, const char* many) {
  return std::to_string(n) + " " + (n == 1 ? one : many);
}

// "a, b, c, ..." with at most kShown items, each written by `put`.
template <class T, class Put>
std::string first_few(const std::vector<T>& items, Put put) {
  std::ostringstream s;
  for (std::size_t i = 0; i < items.size() && i < kShown; ++i) {
    if (i) s << ", ";
    put(s, items[i]);
  }
  if (items.size() > kShown) s << ", ...";
  return s.str();
}

std::string edge_list(const std::vector<Edge>& edges) {
  return first_few(edges, [](std::ostream& s, const Edge& e) { s << e.first << "-" << e.second; });
}

std::string face_list(const std::vector<Index>& faces, const Eigen::Ref<const Faces>& F) {
  return first_few(faces, [&](std::ostream& s, Index f) {
    s << f << " (vertices " << F(f, 0) << " " << F(f, 1) << " " << F(f, 2) << ")";
  });
}

std::string index_list(const std::vector<int>& v) {
  return first_few(v, [](std::ostream& s, int i) { s << i; });
}

void add_corners(std::vector<int>& out, const std::vector<Index>& faces,
                 const Eigen::Ref<const Faces>& F) {
  for (Index f : faces)
    for (int j = 0; j < 3; ++j) out.push_back(F(f, j));
}

void add_ends(std::vector<int>& out, const std::vector<Edge>& edges) {
  for (const Edge& e : edges) {
    out.push_back(e.first);
    out.push_back(e.second);
  }
}

// Duplicate faces among the faces of one edge (a run of half-edges): two faces on the same
// three vertices share every edge, so each pair is looked at only on the edge that joins the
// two smaller vertices (the third, opposite vertex is the largest).
// `opposite` is scratch space for (opposite vertex, face), reused across calls.
void find_duplicates(const Eigen::Ref<const Faces>& F, const HalfEdge* run, std::size_t n,
                     int larger_end, std::vector<std::pair<int, Index>>& opposite, Analysis& a) {
  opposite.clear();
  for (std::size_t i = 0; i < n; ++i) {
    const int o = F(run[i].face, (run[i].local + 2) % 3);
    if (o > larger_end) opposite.emplace_back(o, run[i].face);
  }
  std::sort(opposite.begin(), opposite.end());
  for (std::size_t i = 1, first = 0; i < opposite.size(); ++i) {
    if (opposite[i].first != opposite[first].first)
      first = i;
    else
      a.duplicates.emplace_back(opposite[i].second, opposite[first].second);
  }
}

// Edges, boundary loops, non-manifold edges and vertices, orientation. Only valid faces.
void analyse_edges(const Eigen::Ref<const Faces>& F, const std::vector<char>& valid,
                   Analysis& a) {
  MeshFacts& f = a.facts;
  const Index nv = f.n_vertices, nf = F.rows();
  // Half-edges grouped by undirected edge: a counting sort on the smaller end, then a sort
  // inside each bucket (a vertex has a handful of edges): linear time in practice.
  std::vector<Index> start(nv + 1, 0);
  for (Index t = 0; t < nf; ++t)
    for (int j = 0; valid[t] && j < 3; ++j) ++start[std::min(F(t, j), F(t, (j + 1) % 3)) + 1];
  std::partial_sum(start.begin(), start.end(), start.begin());
  std::vector<HalfEdge> he(start[nv]);
  std::vector<Index> next(start.begin(), start.end() - 1);
  for (Index t = 0; t < nf; ++t)
    for (int j = 0; valid[t] && j < 3; ++j) {
      const int u = F(t, j), w = F(t, (j + 1) % 3), lo = std::min(u, w);
      he[next[lo]++] = {std::uint64_t(lo) * std::uint64_t(nv) + std::uint64_t(std::max(u, w)),
                        int(t), j};
    }
  for (Index v = 0; v < nv; ++v) std::sort(he.begin() + start[v], he.begin() + start[v + 1]);

  // Corners (face, local) of one vertex are joined across each two-face edge: the number of
  // groups left at a vertex is its number of fans (1 for a disk or a half-disk).
  UnionFind corners(3 * nf);
  // The face across each half-edge's two-face edge (-1: none) and whether both faces
  // traverse it the same way, for the orientation search below.
  std::vector<Index> across(3 * nf, -1);
  std::vector<char> same_way(3 * nf, 0);
  std::vector<char> on_non_manifold(nv, 0);
  UnionFind loops(nv);
  std::vector<std::pair<int, Index>> scratch;
  for (std::size_t s = 0, e; s < he.size(); s = e) {
    for (e = s + 1; e < he.size() && he[e].key == he[s].key;) ++e;
    ++f.n_edges;
    const HalfEdge& h = he[s];
    const int u = F(h.face, h.local), w = F(h.face, (h.local + 1) % 3);
    const Edge edge = std::minmax(u, w);
    if (e - s > 1) find_duplicates(F, &he[s], e - s, edge.second, scratch, a);
    if (e - s == 1) {
      a.boundary.push_back(edge);
      loops.unite(u, w);
    } else if (e - s > 2) {
      if (a.non_manifold.empty()) a.first_non_manifold_faces = Index(e - s);
      a.non_manifold.push_back(edge);
      on_non_manifold[u] = on_non_manifold[w] = 1;
    } else {
      const HalfEdge& g = he[s + 1];
      const bool same = F(g.face, g.local) == u;
      if (same) a.conflicts.push_back(edge);
      const Index hu = 3 * Index(h.face) + h.local, hw = 3 * Index(h.face) + (h.local + 1) % 3;
      const Index gs = 3 * Index(g.face) + g.local, ge = 3 * Index(g.face) + (g.local + 1) % 3;
      corners.unite(hu, same ? gs : ge);
      corners.unite(hw, same ? ge : gs);
      across[hu] = g.face;
      across[gs] = h.face;
      same_way[hu] = same_way[gs] = same;
    }
  }
  std::sort(a.duplicates.begin(), a.duplicates.end());
  f.duplicate_faces = Index(a.duplicates.size());
  f.boundary_edges = Index(a.boundary.size());
  f.non_manifold_edges = Index(a.non_manifold.size());
  f.orientation_conflicts = Index(a.conflicts.size());

  std::vector<char> on_boundary(nv, 0);
  for (const Edge& e : a.boundary) on_boundary[e.first] = on_boundary[e.second] = 1;
  for (Index v = 0; v < nv; ++v) f.boundary_loops += on_boundary[v] && loops.find(v) == v;

  std::vector<int> fans(nv, 0);
  for (Index t = 0; t < nf; ++t)
    for (int j = 0; valid[t] && j < 3; ++j) fans[F(t, j)] += corners.find(3 * t + j) == 3 * t + j;
  for (Index v = 0; v < nv; ++v)
    if (fans[v] > 1 && !on_non_manifold[v]) {
      a.pinched.push_back(int(v));
      a.pinched_fans.push_back(fans[v]);
    }
  f.non_manifold_vertices = Index(a.pinched.size());

  // Orientation: give each face a parity (flip or not) by a search across two-face edges;
  // per connected patch, the fewer faces of one parity are the ones to flip. A parity clash
  // means no set of flips works (a non-orientable surface).
  std::vector<signed char> parity(nf, -1);
  std::vector<Index> queue, patch;
  for (Index seed = 0; seed < nf; ++seed) {
    if (!valid[seed] || parity[seed] >= 0) continue;
    parity[seed] = 0;
    queue.assign(1, seed);
    patch.clear();
    Index odd = 0;
    while (!queue.empty()) {
      const Index t = queue.back();
      queue.pop_back();
      patch.push_back(t);
      odd += parity[t];
      for (int j = 0; j < 3; ++j) {
        const Index g = across[3 * t + j];
        if (g < 0) continue;
        const auto want = static_cast<signed char>(parity[t] ^ same_way[3 * t + j]);
        if (parity[g] < 0) {
          parity[g] = want;
          queue.push_back(g);
        } else if (parity[g] != want) {
          f.orientable = false;
        }
      }
    }
    const signed char minority = 2 * odd <= Index(patch.size()) ? 1 : 0;
    for (Index t : patch)
      if (parity[t] == minority) a.flip.push_back(t);
  }
  std::sort(a.flip.begin(), a.flip.end());
  f.faces_to_flip = Index(a.flip.size());
}

// Components over the vertices faces connect; sizes in vertices, largest first.
void analyse_components(const Eigen::Ref<const Faces>& F, const std::vector<char>& referenced,
                        Analysis& a) {
  const Index nv = a.facts.n_vertices;
  UnionFind parts(nv);
  for (Index t = 0; t < F.rows(); ++t) {
    parts.unite(F(t, 0), F(t, 1));
    parts.unite(F(t, 1), F(t, 2));
  }
  std::vector<Index> size(nv, 0);
  for (Index v = 0; v < nv; ++v)
    if (referenced[v]) ++size[parts.find(v)];
  const Index largest = Index(std::max_element(size.begin(), size.end()) - size.begin());
  for (Index v = 0; v < nv; ++v) {
    if (size[v]) a.facts.component_sizes.push_back(size[v]);
    if (referenced[v] && parts.find(v) != largest) a.outside_largest.push_back(int(v));
  }
  std::sort(a.facts.component_sizes.rbegin(), a.facts.component_sizes.rend());
}

// Zero-area and overflowing faces, smallest angle, bounding box and signed volume (finite V
// only). A face has zero area when its edge cross product is below the rounding error of its
// own evaluation (4 eps |u| |w|): its orientation is then noise (a needle or a flat triangle).
void analyse_geometry(const Eigen::Ref<const Points>& V, const Eigen::Ref<const Faces>& F,
                      const std::vector<char>& valid, const std::vector<char>& referenced,
                      Analysis& a) {
  MeshFacts& f = a.facts;
  if (f.non_finite_vertices) {
    f.signed_volume = f.min_angle_deg = std::nan("");
    f.bbox_min.setConstant(std::nan(""));
    f.bbox_max.setConstant(std::nan(""));
    return;
  }
  double min_angle = std::nan("");  // stays NaN without a valid face
  for (Index t = 0; t < F.rows(); ++t) {
    if (!valid[t]) continue;
    const Eigen::Vector3d p[3] = {V.row(F(t, 0)), V.row(F(t, 1)), V.row(F(t, 2))};
    const Eigen::Vector3d u0 = p[1] - p[0], w0 = p[2] - p[0], n = u0.cross(w0);
    const double nn = n.norm(), scale = u0.norm() * w0.norm();
    if (!std::isfinite(nn) || !std::isfinite(scale)) {
      a.overflow.push_back(t);
      continue;
    }
    if (nn <= 4 * std::numeric_limits<double>::epsilon() * scale) a.zero_area.push_back(t);
    // The smallest angle of a triangle faces its shortest edge.
    int j = 0;
    for (int k = 1; k < 3; ++k)
      if ((p[(k + 1) % 3] - p[(k + 2) % 3]).squaredNorm() < (p[(j + 1) % 3] - p[(j + 2) % 3]).squaredNorm())
        j = k;
    const Eigen::Vector3d u = p[(j + 1) % 3] - p[j], w = p[(j + 2) % 3] - p[j];
    const double angle = std::atan2(u.cross(w).norm(), u.dot(w));
    if (!(angle >= min_angle)) min_angle = angle;
  }
  f.zero_area_faces = Index(a.zero_area.size());
  f.overflow_faces = Index(a.overflow.size());
  f.min_angle_deg = min_angle * 180 / kPi;
  f.signed_volume = signed_volume(V, F);
  if (!std::isfinite(f.signed_volume) && a.overflow.empty()) f.overflow_faces = f.n_faces;
  f.bbox_min.setConstant(INFINITY);
  f.bbox_max.setConstant(-INFINITY);
  for (Index v = 0; v < V.rows(); ++v)
    if (referenced[v]) {
      f.bbox_min = f.bbox_min.cwiseMin(V.row(v).transpose());
      f.bbox_max = f.bbox_max.cwiseMax(V.row(v).transpose());
    }
}

Analysis analyse(const Eigen::Ref<const Points>& V, const Eigen::Ref<const Faces>& F) {
  Analysis a;
  MeshFacts& f = a.facts;
  f.n_vertices = V.rows();
  f.n_faces = F.rows();
  if (!f.n_vertices || !f.n_faces) return a;
  for (Index v = 0; v < V.rows(); ++v)
    if (!V.row(v).allFinite()) a.non_finite.push_back(int(v));
  f.non_finite_vertices = Index(a.non_finite.size());
  for (Index t = 0; t < F.rows(); ++t)
    if (F.row(t).minCoeff() < 0 || F.row(t).maxCoeff() >= f.n_vertices) a.out_of_range.push_back(t);
  f.out_of_range_faces = Index(a.out_of_range.size());
  if (f.out_of_range_faces) return a;
  f.topology_known = true;

  std::vector<char> referenced(f.n_vertices, 0), valid(f.n_faces, 0);
  for (Index t = 0; t < F.rows(); ++t) {
    for (int j = 0; j < 3; ++j) referenced[F(t, j)] = 1;
    valid[t] = F(t, 0) != F(t, 1) && F(t, 1) != F(t, 2) && F(t, 0) != F(t, 2);
    if (!valid[t]) a.repeated.push_back(t);
  }
  f.repeated_index_faces = Index(a.repeated.size());
  for (Index v = 0; v < f.n_vertices; ++v)
    if (!referenced[v]) a.unreferenced.push_back(int(v));
  f.unreferenced_vertices = Index(a.unreferenced.size());
  f.n_referenced = f.n_vertices - f.unreferenced_vertices;

  analyse_edges(F, valid, a);
  analyse_components(F, referenced, a);
  analyse_geometry(V, F, valid, referenced, a);

  f.euler_characteristic = f.n_referenced - f.n_edges + (f.n_faces - f.repeated_index_faces);
  const bool surface = !f.boundary_edges && !f.non_manifold_edges && !f.non_manifold_vertices &&
                       f.component_sizes.size() == 1 && !f.orientation_conflicts &&
                       !f.repeated_index_faces && !f.duplicate_faces;
  if (surface && f.euler_characteristic <= 2 && f.euler_characteristic % 2 == 0)
    f.genus = int((2 - f.euler_characteristic) / 2);
  return a;
}

bool present(Check c, const MeshFacts& f) {
  switch (c) {
    case Check::empty: return !f.n_vertices || !f.n_faces;
    case Check::non_finite: return f.non_finite_vertices > 0;
    case Check::overflow: return f.overflow_faces > 0;
    case Check::out_of_range: return f.out_of_range_faces > 0;
    case Check::repeated_index: return f.repeated_index_faces > 0;
    case Check::duplicate_faces: return f.duplicate_faces > 0;
    case Check::open_boundary: return f.boundary_edges > 0;
    case Check::non_manifold_edge: return f.non_manifold_edges > 0;
    case Check::non_manifold_vertex: return f.non_manifold_vertices > 0;
    case Check::components: return f.component_sizes.size() > 1;
    case Check::orientation: return f.orientation_conflicts > 0 || !f.orientable;
    case Check::genus: return f.genus > 0;
    case Check::unreferenced: return f.unreferenced_vertices > 0;
    case Check::zero_area: return f.zero_area_faces > 0;
  }
  return false;
}

// A few words for the "also found" list.
std::string summary(Check c, const MeshFacts& f) {
  switch (c) {
    case Check::empty: return "no vertices or no faces";
    case Check::non_finite: return plural(f.non_finite_vertices, "non-finite vertex", "non-finite vertices");
    case Check::overflow: return plural(f.overflow_faces, "face", "faces") + " whose area overflows";
    case Check::out_of_range: return plural(f.out_of_range_faces, "face", "faces") + " out of range";
    case Check::repeated_index: return plural(f.repeated_index_faces, "face", "faces") + " repeating a vertex";
    case Check::duplicate_faces: return plural(f.duplicate_faces, "duplicate face", "duplicate faces");
    case Check::open_boundary:
      return plural(f.boundary_edges, "boundary edge", "boundary edges") + " (" +
             plural(f.boundary_loops, "hole", "holes") + ")";
    case Check::non_manifold_edge: return plural(f.non_manifold_edges, "non-manifold edge", "non-manifold edges");
    case Check::non_manifold_vertex: return plural(f.non_manifold_vertices, "pinched vertex", "pinched vertices");
    case Check::components: return plural(Index(f.component_sizes.size()), "component", "components");
    case Check::orientation: return plural(f.orientation_conflicts, "orientation conflict", "orientation conflicts");
    case Check::genus: return "genus " + std::to_string(f.genus);
    case Check::unreferenced: return plural(f.unreferenced_vertices, "unreferenced vertex", "unreferenced vertices");
    case Check::zero_area: return plural(f.zero_area_faces, "zero-area face", "zero-area faces");
  }
  return "";
}

std::string describe(Check c, const Analysis& a, const Eigen::Ref<const Faces>& F) {
  const MeshFacts& f = a.facts;
  std::ostringstream s;
  switch (c) {
    case Check::empty:
      s << "mesh is empty: " << plural(f.n_vertices, "vertex", "vertices") << ", "
        << plural(f.n_faces, "face", "faces");
      break;
    case Check::non_finite:
      s << "NaN or Inf coordinates at " << plural(f.non_finite_vertices, "vertex", "vertices")
        << " (first at vertices " << index_list(a.non_finite) << ")";
      break;
    case Check::overflow:
      s << "coordinates too large: the area or enclosed volume of "
        << plural(f.overflow_faces, "face", "faces") << " overflows double precision";
      if (!a.overflow.empty()) s << " (first at faces " << face_list(a.overflow, F) << ")";
      s << "; scale the mesh down (e.g. to a unit bounding box)";
      break;
    case Check::out_of_range:
      s << "face indices outside 0.." << f.n_vertices - 1 << " in "
        << plural(f.out_of_range_faces, "face", "faces") << " (first at faces "
        << face_list(a.out_of_range, F) << ")";
      break;
    case Check::repeated_index:
      s << "faces repeating a vertex index: " << f.repeated_index_faces
        << " (first at faces " << face_list(a.repeated, F) << "); remove them";
      break;
    case Check::duplicate_faces:
      s << "duplicate faces (the same three vertices as an earlier face): " << f.duplicate_faces
        << " (first at faces "
        << first_few(a.duplicates, [](std::ostream& o, const std::pair<Index, Index>& d) {
             o << d.first << " = " << d.second;
           })
        << ")";
      break;
    case Check::open_boundary:
      s << "mesh is open: " << plural(f.boundary_loops, "hole", "holes") << ", "
        << plural(f.boundary_edges, "boundary edge", "boundary edges") << " (first at vertices "
        << edge_list(a.boundary) << ")";
      break;
    case Check::non_manifold_edge:
      s << "non-manifold edges (shared by more than two faces): " << f.non_manifold_edges
        << " (first at vertices " << edge_list(a.non_manifold) << "; the first has "
        << a.first_non_manifold_faces << " faces)";
      break;
    case Check::non_manifold_vertex:
      s << "non-manifold (pinched) vertices, whose faces form several fans instead of one disk: "
        << f.non_manifold_vertices << " (first at vertices "
        << index_list(a.pinched) << "; the first has " << a.pinched_fans[0] << " fans)";
      break;
    case Check::components: {
      std::vector<int> sizes(f.component_sizes.begin(), f.component_sizes.end());
      s << "mesh has " << f.component_sizes.size() << " separate components (sizes "
        << index_list(sizes) << " vertices); a spherical map needs one connected surface";
      break;
    }
    case Check::orientation:
      s << "inconsistent face orientation: "
        << plural(f.orientation_conflicts, "edge is", "edges are")
        << " traversed the same way by both faces (first at vertices "
        << edge_list(a.conflicts) << "); ";
      if (f.orientable)
        s << "flipping " << plural(f.faces_to_flip, "face", "faces") << " (first at faces "
          << first_few(a.flip, [](std::ostream& o, Index t) { o << t; })
          << ") makes it consistent";
      else
        s << "the surface is not orientable";
      break;
    case Check::genus: {
      s << "surface has genus " << f.genus << " (" << plural(f.genus, "handle", "handles")
        << "): Euler characteristic V - E + F = " << f.n_referenced << " - " << f.n_edges
        << " + " << f.n_faces << " = " << f.euler_characteristic
        << "; a spherical map needs genus 0 (V - E + F = 2)";
      break;
    }
    case Check::unreferenced:
      s << "unreferenced vertices (used by no face): " << f.unreferenced_vertices
        << " (first at vertices " << index_list(a.unreferenced) << ")";
      break;
    case Check::zero_area:
      s << "degenerate faces of zero area to rounding (coincident, collinear or needle corners): "
        << f.zero_area_faces << " (first at faces " << face_list(a.zero_area, F)
        << "); collapse them or move their corners apart";
      break;
  }
  return s.str();
}

std::vector<int> elements(Check c, const Analysis& a, const Eigen::Ref<const Faces>& F) {
  std::vector<int> out;
  switch (c) {
    case Check::empty:
    case Check::out_of_range:
    case Check::genus: break;
    case Check::non_finite: out = a.non_finite; break;
    case Check::overflow: add_corners(out, a.overflow, F); break;
    case Check::repeated_index: add_corners(out, a.repeated, F); break;
    case Check::duplicate_faces:
      for (const auto& d : a.duplicates)
        for (int j = 0; j < 3; ++j) out.push_back(F(d.first, j));
      break;
    case Check::open_boundary: add_ends(out, a.boundary); break;
    case Check::non_manifold_edge: add_ends(out, a.non_manifold); break;
    case Check::non_manifold_vertex: out = a.pinched; break;
    case Check::components: out = a.outside_largest; break;
    case Check::orientation:
      if (a.facts.orientable)
        add_corners(out, a.flip, F);
      else
        add_ends(out, a.conflicts);
      break;
    case Check::unreferenced: out = a.unreferenced; break;
    case Check::zero_area: add_corners(out, a.zero_area, F); break;
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

}  // namespace

MeshCheck check_mesh(const Eigen::Ref<const Points>& V, const Eigen::Ref<const Faces>& F) {
  const Analysis a = analyse(V, F);
  MeshCheck r;
  r.facts = a.facts;
  std::vector<std::string> also;
  for (Check c : kOrder) {
    if (!present(c, a.facts)) continue;
    if (r.defect == MeshDefect::none) {
      r.defect = defect_of(c);
      r.message = describe(c, a, F);
      r.elements = elements(c, a, F);
    } else {
      also.push_back(summary(c, a.facts));
    }
  }
  for (std::size_t i = 0; i < also.size(); ++i) r.message += (i ? ", " : "; also found: ") + also[i];
  return r;
}

}  // namespace spharm
