// Mesh validation before a spherical parameterization (paper section 2: the input must be a
// closed genus-0 surface). check_mesh() measures every topological fact of a triangle mesh in
// one pass (sort-based edge table, union-find; O(F log F)), then names the first defect in a
// fixed order, with counts and the first offending indices, and the vertices to select.
//
// Check order (the first one found is the defect; the others are listed as "also found"):
//   empty                    no vertices or no faces
//   non_finite               NaN or Inf coordinates
//   coordinate_overflow      coordinates so large (near 1e150 and beyond) that a face's area or
//                            the enclosed volume overflows double precision
//   index_out_of_range       a face index < 0 or >= #V (stops the topology analysis)
//   repeated_index_faces     a face repeating a vertex index, e.g. (4, 4, 9)
//   duplicate_faces          two faces on the same three vertices (any order)
//   open_boundary            edges with one face; holes = boundary loops
//   non_manifold_edge        edges with more than two faces
//   non_manifold_vertex      a vertex whose faces form several fans, not one disk (pinch)
//   multiple_components      several face-connected pieces
//   inconsistent_orientation neighbouring faces traverse their shared edge the same way
//   genus                    closed, manifold, connected, oriented, but V - E + F = 2 - 2g < 2
//   unreferenced_vertices    vertices no face uses (after the topology: a loose vertex is the
//                            lesser, trivially fixed problem, and on an open mesh the holes are
//                            what the user must hear about)
//   degenerate_faces         a face of zero area to rounding: the cross product of two edges
//                            below 4 eps |e1| |e2|, the rounding error of its own evaluation
//                            (coincident, collinear or needle corners, whose orientation is
//                            noise). The one validity rule: parameterize refuses them too. Geometry
//                            comes after topology on purpose: coincident but topologically
//                            distinct vertices are fine as long as no face spans two of them,
//                            and slivers whose area is above rounding pass.
#pragma once
#include <Eigen/Dense>

#include <stdexcept>
#include <string>
#include <vector>

#include "spharm/sampling.hpp"

namespace spharm {

enum class MeshDefect {
  none,
  empty,
  non_finite,
  coordinate_overflow,
  index_out_of_range,
  repeated_index_faces,
  degenerate_faces,
  duplicate_faces,
  open_boundary,
  non_manifold_edge,
  non_manifold_vertex,
  multiple_components,
  inconsistent_orientation,
  genus,
  unreferenced_vertices,
};

// The snake_case name of a defect ("open_boundary", ...; "none").
const char* to_string(MeshDefect d);

// Every fact check_mesh measures, defect or not. Edge, component and Euler counts use the
// "valid" faces only: in range and with three distinct indices.
struct MeshFacts {
  Eigen::Index n_vertices = 0;             // rows of V
  Eigen::Index n_faces = 0;                // rows of F
  Eigen::Index n_edges = 0;                // distinct undirected edges of the valid faces
  Eigen::Index n_referenced = 0;           // vertices used by some face
  Eigen::Index non_finite_vertices = 0;    // vertices with a NaN or Inf coordinate
  Eigen::Index out_of_range_faces = 0;     // faces with an index outside 0..#V-1
  Eigen::Index repeated_index_faces = 0;   // faces like (a, a, b)
  Eigen::Index duplicate_faces = 0;        // faces whose vertex set an earlier face has
  Eigen::Index zero_area_faces = 0;        // valid faces of zero area to rounding (see above)
  Eigen::Index overflow_faces = 0;         // valid faces whose area overflows (all if the volume does)
  Eigen::Index boundary_edges = 0;         // edges with one face
  Eigen::Index boundary_loops = 0;         // connected pieces of the boundary-edge graph
  Eigen::Index non_manifold_edges = 0;     // edges with three or more faces
  Eigen::Index non_manifold_vertices = 0;  // pinched vertices (not on a non-manifold edge)
  Eigen::Index orientation_conflicts = 0;  // 2-face edges traversed the same way by both
  bool orientable = true;                  // false when no flipping of faces can fix that
  Eigen::Index faces_to_flip = 0;          // fewest faces whose flip makes it consistent
  Eigen::Index unreferenced_vertices = 0;  // n_vertices - n_referenced
  std::vector<Eigen::Index> component_sizes;  // vertices per component, largest first
  Eigen::Index euler_characteristic = 0;   // n_referenced - n_edges + (valid faces)
  int genus = -1;  // (2 - chi) / 2 when closed, manifold, connected, oriented; else -1
  double signed_volume = 0;  // sum of det[a, b, c] / 6: positive for outward-facing faces
  double min_angle_deg = 0;  // smallest interior angle of a valid face, degrees
  Eigen::Vector3d bbox_min = Eigen::Vector3d::Zero(), bbox_max = Eigen::Vector3d::Zero();
  bool topology_known = false;  // false when empty or out of range: later counts stay 0
};

struct MeshCheck {
  MeshFacts facts;
  MeshDefect defect = MeshDefect::none;  // the first defect in the order above
  std::string message;                   // what and where, for a user; empty when none
  std::vector<int> elements;             // sorted vertex indices to select (see below)
};

// Validates a triangle mesh as input for a spherical parameterization. Never throws on bad
// data: every defect is reported in the result.
//
// Inputs:
//   V  #V by 3 list of vertex positions
//   F  #F by 3 list of triangle indices into V (any int values)
// Returns MeshCheck:
//   facts     every count above
//   defect    the first defect in check order, MeshDefect::none for a valid genus-0 mesh
//   message   e.g. "mesh is open: 5 holes, 223 boundary edges (first at vertices 12-57)"
//   elements  always VERTEX indices (valid ones), so a caller can select them:
//               non_finite: the bad vertices; coordinate_overflow, repeated-index,
//               degenerate and duplicate faces: their corners;
//               open_boundary: all boundary vertices; non_manifold_edge: their endpoints;
//               non_manifold_vertex: the pinched vertices; multiple_components: every
//               vertex outside the largest component; inconsistent_orientation: corners of
//               the fewest faces to flip (endpoints of the conflicting edges when the
//               surface is not orientable); unreferenced_vertices: those vertices;
//               empty, index_out_of_range, genus: none (the message names the faces).
MeshCheck check_mesh(const Eigen::Ref<const Points>& V, const Eigen::Ref<const Faces>& F);

// A mesh check_mesh refuses, thrown by the steps that take only valid meshes (parameterize):
// its message, defect and vertices to select, as MeshCheck has them. An invalid_argument, so
// every caller that handles user errors handles it; the bindings give Python
// spharm_tools.errors.MeshError with .defect (the name) and .elements.
struct MeshError : std::invalid_argument {
  explicit MeshError(const MeshCheck& c)
      : std::invalid_argument(c.message), defect(c.defect), elements(c.elements) {}
  MeshDefect defect;
  std::vector<int> elements;
};

}  // namespace spharm
