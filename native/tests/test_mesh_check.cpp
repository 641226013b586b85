// Units for the mesh check on small hand-made meshes: each defect on the smallest mesh that
// has it, and the facts of a valid one.
#include <gtest/gtest.h>

#include <cmath>

#include "spharm/mesh_check.hpp"

namespace {

using spharm::Faces;
using spharm::MeshDefect;
using spharm::Points;

Points tetra_points() {
  Points V(4, 3);
  V << 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1;
  return V;
}

// Outward-facing: every normal points away from the centroid.
Faces tetra_faces() {
  Faces F(4, 3);
  F << 0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3;
  return F;
}

// Two copies of the tetrahedron, the second shifted by `shift` and its vertices renumbered
// from `offset` (offset 3 makes both share vertex 3).
void two_tetras(int offset, Points& V, Faces& F) {
  const Points T = tetra_points();
  const Faces G = tetra_faces();
  V.resize(offset + 4, 3);
  V.topRows(4) = T;
  V.bottomRows(4) = T;
  V.bottomRows(4).col(0).array() += 3;
  F.resize(8, 3);
  F.topRows(4) = G;
  F.bottomRows(4) = G.array() + offset;
}

// A closed n x m grid on a torus (radii 2 and 1): genus 1.
void torus(int n, int m, Points& V, Faces& F) {
  V.resize(n * m, 3);
  F.resize(2 * n * m, 3);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < m; ++j) {
      const double u = 2 * spharm::constants::kPi * i / n, w = 2 * spharm::constants::kPi * j / m;
      V.row(i * m + j) << (2 + std::cos(w)) * std::cos(u), (2 + std::cos(w)) * std::sin(u), std::sin(w);
      const int a = i * m + j, b = ((i + 1) % n) * m + j, c = ((i + 1) % n) * m + (j + 1) % m,
                d = i * m + (j + 1) % m;
      F.row(2 * a) << a, b, c;
      F.row(2 * a + 1) << a, c, d;
    }
}

}  // namespace

TEST(MeshCheck, TetrahedronPasses) {
  const auto r = spharm::check_mesh(tetra_points(), tetra_faces());
  EXPECT_EQ(r.defect, MeshDefect::none) << r.message;
  EXPECT_TRUE(r.message.empty());
  EXPECT_EQ(r.facts.n_edges, 6);
  EXPECT_EQ(r.facts.euler_characteristic, 2);
  EXPECT_EQ(r.facts.genus, 0);
  EXPECT_NEAR(r.facts.signed_volume, 1.0 / 6, 1e-15);
  EXPECT_NEAR(r.facts.min_angle_deg, 45, 1e-12);
  EXPECT_EQ(r.facts.bbox_max, Eigen::Vector3d(1, 1, 1));
}

TEST(MeshCheck, TetrahedronMinusAFaceIsOpen) {
  const Faces F = tetra_faces().topRows(3);
  const auto r = spharm::check_mesh(tetra_points(), F);
  EXPECT_EQ(r.defect, MeshDefect::open_boundary);
  EXPECT_EQ(r.facts.boundary_edges, 3);
  EXPECT_EQ(r.facts.boundary_loops, 1);
  EXPECT_EQ(r.elements, (std::vector<int>{1, 2, 3}));
  EXPECT_NE(r.message.find("1 hole, 3 boundary edges (first at vertices 1-2"), std::string::npos)
      << r.message;
}

TEST(MeshCheck, TwoTetrahedraAreTwoComponents) {
  Points V;
  Faces F;
  two_tetras(4, V, F);
  const auto r = spharm::check_mesh(V, F);
  EXPECT_EQ(r.defect, MeshDefect::multiple_components);
  EXPECT_EQ(r.facts.component_sizes, (std::vector<Eigen::Index>{4, 4}));
  EXPECT_EQ(r.elements, (std::vector<int>{4, 5, 6, 7}));
}

TEST(MeshCheck, TetrahedraSharingAVertexArePinched) {
  Points V;
  Faces F;
  two_tetras(3, V, F);
  const auto r = spharm::check_mesh(V, F);
  EXPECT_EQ(r.defect, MeshDefect::non_manifold_vertex) << r.message;
  EXPECT_EQ(r.elements, (std::vector<int>{3}));
}

TEST(MeshCheck, TorusHasGenusOne) {
  Points V;
  Faces F;
  torus(6, 5, V, F);
  const auto r = spharm::check_mesh(V, F);
  EXPECT_EQ(r.defect, MeshDefect::genus) << r.message;
  EXPECT_EQ(r.facts.euler_characteristic, 0);
  EXPECT_EQ(r.facts.genus, 1);
  EXPECT_TRUE(r.elements.empty());
}

TEST(MeshCheck, FlippedFaceIsInconsistentOrientation) {
  Faces F = tetra_faces();
  F.row(3) << 1, 3, 2;
  const auto r = spharm::check_mesh(tetra_points(), F);
  EXPECT_EQ(r.defect, MeshDefect::inconsistent_orientation);
  EXPECT_EQ(r.facts.orientation_conflicts, 3);
  EXPECT_TRUE(r.facts.orientable);
  EXPECT_EQ(r.facts.faces_to_flip, 1);
  EXPECT_EQ(r.elements, (std::vector<int>{1, 2, 3}));
}

TEST(MeshCheck, InwardTetrahedronIsValid) {
  const Faces F = tetra_faces().rowwise().reverse();
  const auto r = spharm::check_mesh(tetra_points(), F);
  EXPECT_EQ(r.defect, MeshDefect::none) << r.message;
  EXPECT_NEAR(r.facts.signed_volume, -1.0 / 6, 1e-15);
}

TEST(MeshCheck, TetrahedraSharingAnEdgeAreNonManifold) {
  // The second tetrahedron is the first turned half a turn about the x axis: it keeps
  // vertices 0 and 1, so edge 0-1 has four faces.
  Points V(6, 3);
  V << tetra_points(), 0, -1, 0, 0, 0, -1;
  const Faces G = tetra_faces();
  Faces F(8, 3);
  F.topRows(4) = G;
  F.bottomRows(4) = G.unaryExpr([](int i) { return i < 2 ? i : i + 2; });
  const auto r = spharm::check_mesh(V, F);
  EXPECT_EQ(r.defect, MeshDefect::non_manifold_edge) << r.message;
  EXPECT_EQ(r.facts.boundary_edges, 0);
  EXPECT_EQ(r.facts.non_manifold_edges, 1);
  EXPECT_EQ(r.elements, (std::vector<int>{0, 1}));
  EXPECT_NE(r.message.find("first at vertices 0-1; the first has 4 faces"), std::string::npos)
      << r.message;
}

TEST(MeshCheck, OpenBoundaryIsNamedBeforeLaterDefects) {
  Points V(5, 3);
  V << tetra_points(), 1, 1, 0;
  Faces F(5, 3);
  F << tetra_faces(), 1, 2, 4;  // edge 1-2 gets a third face, which has two free edges
  const auto r = spharm::check_mesh(V, F);
  EXPECT_EQ(r.defect, MeshDefect::open_boundary);
  EXPECT_EQ(r.facts.non_manifold_edges, 1);
  EXPECT_NE(r.message.find("also found: 1 non-manifold edge"), std::string::npos) << r.message;
}

TEST(MeshCheck, BadIndicesAndCoordinates) {
  Faces F = tetra_faces();
  F(2, 1) = 4;
  F(3, 0) = -1;
  auto r = spharm::check_mesh(tetra_points(), F);
  EXPECT_EQ(r.defect, MeshDefect::index_out_of_range);
  EXPECT_EQ(r.facts.out_of_range_faces, 2);
  EXPECT_FALSE(r.facts.topology_known);
  EXPECT_NE(r.message.find("outside 0..3 in 2 faces (first at faces 2 (vertices 0 4 2)"),
            std::string::npos)
      << r.message;

  Points V = tetra_points();
  V(2, 1) = std::nan("");
  V(3, 0) = INFINITY;
  r = spharm::check_mesh(V, tetra_faces());
  EXPECT_EQ(r.defect, MeshDefect::non_finite);
  EXPECT_EQ(r.elements, (std::vector<int>{2, 3}));
  EXPECT_TRUE(std::isnan(r.facts.signed_volume));

  r = spharm::check_mesh(Points(0, 3), Faces(0, 3));
  EXPECT_EQ(r.defect, MeshDefect::empty);
  r = spharm::check_mesh(tetra_points(), Faces(0, 3));
  EXPECT_EQ(r.defect, MeshDefect::empty);
}

TEST(MeshCheck, DegenerateDuplicateAndUnreferenced) {
  Faces F = tetra_faces();
  F.row(1) << 0, 1, 1;
  auto r = spharm::check_mesh(tetra_points(), F);
  EXPECT_EQ(r.defect, MeshDefect::repeated_index_faces);
  EXPECT_EQ(r.facts.repeated_index_faces, 1);
  EXPECT_EQ(r.elements, (std::vector<int>{0, 1}));

  Faces D(5, 3);
  D << tetra_faces(), 3, 2, 1;  // face 3 again, reversed
  r = spharm::check_mesh(tetra_points(), D);
  EXPECT_EQ(r.defect, MeshDefect::duplicate_faces);
  EXPECT_EQ(r.facts.duplicate_faces, 1);
  EXPECT_NE(r.message.find("first at faces 4 = 3"), std::string::npos) << r.message;

  Points V(5, 3);
  V << tetra_points(), 9, 9, 9;
  r = spharm::check_mesh(V, tetra_faces());
  EXPECT_EQ(r.defect, MeshDefect::unreferenced_vertices);
  EXPECT_EQ(r.elements, (std::vector<int>{4}));
  EXPECT_EQ(r.facts.bbox_max, Eigen::Vector3d(1, 1, 1));  // of the referenced vertices
}

TEST(MeshCheck, ZeroAreaToRounding) {
  // Vertex 3 moved onto edge 1-2 makes face (1, 2, 3) exactly collinear; 1e-17 above the edge
  // (a needle whose cross product is below its own rounding error) it is still degenerate;
  // 1e-12 above it is a sliver and passes.
  Points V = tetra_points();
  V.row(3) << 0.5, 0.5, 1e-12;
  EXPECT_EQ(spharm::check_mesh(V, tetra_faces()).defect, MeshDefect::none);
  for (double h : {1e-17, 0.0}) {
    V.row(3) << 0.5, 0.5, h;
    const auto r = spharm::check_mesh(V, tetra_faces());
    EXPECT_EQ(r.defect, MeshDefect::degenerate_faces) << h;
    EXPECT_EQ(r.facts.zero_area_faces, 1) << h;
    EXPECT_NE(r.message.find("zero area to rounding"), std::string::npos) << r.message;
  }
}

TEST(MeshCheck, OverflowingCoordinates) {
  const Points V = tetra_points() * 1e300;
  const auto r = spharm::check_mesh(V, tetra_faces());
  EXPECT_EQ(r.defect, MeshDefect::coordinate_overflow);
  EXPECT_EQ(r.facts.overflow_faces, 4);
  EXPECT_NE(r.message.find("scale the mesh down"), std::string::npos) << r.message;
  // At 1e110 every area is finite (1e220) but the enclosed volume (1e330) overflows.
  EXPECT_EQ(spharm::check_mesh(tetra_points() * 1e110, tetra_faces()).defect, MeshDefect::coordinate_overflow);
}
