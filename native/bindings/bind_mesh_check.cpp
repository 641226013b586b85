#include "common.hpp"
#include "spharm/mesh_check.hpp"

SPHARM_BIND(mesh_check) {
  namespace py = pybind11;
  m.def(
      "check_mesh",
      [](const spharm::Points& V, const spharm::Faces& F) {
        spharm::MeshCheck r;
        {
          py::gil_scoped_release release;
          r = spharm::check_mesh(V, F);
        }
        const spharm::MeshFacts& f = r.facts;
        py::dict facts;
        facts["n_vertices"] = f.n_vertices;
        facts["n_faces"] = f.n_faces;
        facts["n_edges"] = f.n_edges;
        facts["n_referenced"] = f.n_referenced;
        facts["non_finite_vertices"] = f.non_finite_vertices;
        facts["out_of_range_faces"] = f.out_of_range_faces;
        facts["repeated_index_faces"] = f.repeated_index_faces;
        facts["duplicate_faces"] = f.duplicate_faces;
        facts["zero_area_faces"] = f.zero_area_faces;
        facts["overflow_faces"] = f.overflow_faces;
        facts["boundary_edges"] = f.boundary_edges;
        facts["boundary_loops"] = f.boundary_loops;
        facts["non_manifold_edges"] = f.non_manifold_edges;
        facts["non_manifold_vertices"] = f.non_manifold_vertices;
        facts["orientation_conflicts"] = f.orientation_conflicts;
        facts["orientable"] = f.orientable;
        facts["faces_to_flip"] = f.faces_to_flip;
        facts["unreferenced_vertices"] = f.unreferenced_vertices;
        facts["component_sizes"] = f.component_sizes;
        facts["euler_characteristic"] = f.euler_characteristic;
        facts["genus"] = f.genus;
        facts["signed_volume"] = f.signed_volume;
        facts["min_angle_deg"] = f.min_angle_deg;
        facts["bbox_min"] = f.bbox_min;
        facts["bbox_max"] = f.bbox_max;
        facts["topology_known"] = f.topology_known;
        py::dict out;
        out["facts"] = facts;
        out["defect"] = spharm::to_string(r.defect);
        out["message"] = r.message;
        out["elements"] = py::array_t<int>(py::ssize_t(r.elements.size()), r.elements.data());
        return out;
      },
      py::arg("V"), py::arg("F"),
      "Every topological fact of a triangle mesh and its first defect (see mesh_check.hpp)");
}
