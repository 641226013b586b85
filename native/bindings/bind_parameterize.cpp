#include "common.hpp"
#include "spharm/parameterize.hpp"

SPHARM_BIND(parameterize) {
  namespace py = pybind11;
  m.def(
      "parameterize",
      [](const spharm::Points& V, const spharm::Faces& F, const std::string& method,
         double length_weight, double area_power, double level_growth, int level_sweeps, int level_global_steps, int final_sweeps,
         int vertex_iterations, int global_steps, double tolerance, const spharm::Points& initial,
         const py::object& progress) {
        spharm::ParameterizeOptions o;
        o.method = spharm::parse_parameterize_method(method);
        o.length_weight = length_weight;
        o.area_power = area_power;
        o.level_growth = level_growth;
        o.level_sweeps = level_sweeps;
        o.level_global_steps = level_global_steps;
        o.final_sweeps = final_sweeps;
        o.vertex_iterations = vertex_iterations;
        o.tolerance = tolerance;
        o.global_steps = global_steps;
        const spharm::Progress p = spharm::bind::progress_from(progress);
        py::gil_scoped_release release;
        return spharm::parameterize(V, F, o, p, initial);
      },
      py::arg("V"), py::arg("F"), py::arg("method"), py::arg("length_weight"), py::arg("area_power"),
      py::arg("level_growth"), py::arg("level_sweeps"), py::arg("level_global_steps"), py::arg("final_sweeps"),
      py::arg("vertex_iterations"), py::arg("global_steps"), py::arg("tolerance"), py::arg("initial"), py::arg("progress"));
  m.def(
      "certify_sphere_map",
      [](const spharm::Points& V, const spharm::Faces& F, const spharm::Points& S, double tol) {
        const auto c = spharm::certify_sphere_map(V, F, S, tol);
        py::dict d;
        d["bijective"] = c.bijective;
        d["flipped"] = c.flipped;
        d["area_sum"] = c.area_sum;
        return d;
      },
      py::arg("V"), py::arg("F"), py::arg("S"), py::arg("tol") = 1e-8);
}
