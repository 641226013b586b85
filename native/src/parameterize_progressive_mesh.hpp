// Progressive mesh of the parameterization (parameterize.hpp, steps 1 and 2): a dynamic
// triangulation with edge collapses (link condition kept) and their exact inverse, the
// vertex splits, and the fold-free placement of a split vertex on the sphere.
// Internal to parameterize*.cpp.
#pragma once
#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <vector>

#include "spharm/progress.hpp"
#include "spharm/sampling.hpp"

namespace spharm::param {

using Vec3 = Eigen::Vector3d;
using Tri = std::array<int, 3>;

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
                               const Eigen::Ref<const Faces>& F, const Progress& progress);

// Every face of vertex i's star positively oriented on the sphere (det[a, b, c] > 0).
bool star_valid(ProgressiveMesh& pm, const Points& S, int i);

// Places the split vertex v next to u, along the bisector of the wedge of faces v takes
// over (seen in u's tangent plane), close enough that every face around u and v is
// positively oriented. False if no offset tried works.
bool place_split(ProgressiveMesh& pm, Points& S, const Collapse& rec);

// The four vertices left by simplify() on a regular tetrahedron, positively oriented.
void place_tetrahedron(ProgressiveMesh& pm, Points& S, int n);

}  // namespace spharm::param
