#include "common.hpp"
#include "spharm/parameterize.hpp"

SPHARM_BIND(parameterize) {
  namespace py = pybind11;
  using O = spharm::ParameterizeOptions;
  // The options with the defaults of the C++ struct (Python declares none of its own).
  py::class_<O>(m, "ParameterizeOptions", "Options of parameterize (native/include/spharm/parameterize.hpp)")
      .def(py::init<>())
      .def_property(
          "method", [](const O& o) { return spharm::to_string(o.method); },
          [](O& o, const std::string& s) { o.method = spharm::parse_parameterize_method(s); })
      .def_readwrite("length_weight", &O::length_weight)
      .def_property(
          "length_term", [](const O& o) { return spharm::to_string(o.length_term); },
          [](O& o, const std::string& s) { o.length_term = spharm::parse_length_term(s); })
      .def_readwrite("area_power", &O::area_power)
      .def_readwrite("level_growth", &O::level_growth)
      .def_readwrite("level_sweeps", &O::level_sweeps)
      .def_readwrite("level_global_steps", &O::level_global_steps)
      .def_readwrite("final_sweeps", &O::final_sweeps)
      .def_readwrite("global_steps", &O::global_steps)
      .def_readwrite("vertex_iterations", &O::vertex_iterations)
      .def_readwrite("tolerance", &O::tolerance);
  m.attr("PARAMETERIZE_METHODS") = spharm::bind::enum_names(spharm::kParameterizeMethods);
  m.attr("LENGTH_TERMS") = spharm::bind::enum_names(spharm::kLengthTerms);
  m.def(
      "method_length_weight",
      [](const std::string& method) { return spharm::method_length_weight(spharm::parse_parameterize_method(method)); },
      py::arg("method"), "The length weight of a method when ParameterizeOptions.length_weight is negative");
  m.def(
      "parameterize",
      [](const spharm::Points& V, const spharm::Faces& F, const O& o, const spharm::Points& initial,
         const py::object& progress) {
        const spharm::Progress p = spharm::bind::progress_from(progress);
        py::gil_scoped_release release;
        return spharm::parameterize(V, F, o, p, initial);
      },
      py::arg("V"), py::arg("F"), py::arg("options"), py::arg("initial"), py::arg("progress"));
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
