#include "common.hpp"
#include "spharm/expand.hpp"
#include "spharm/fast_pass.hpp"

SPHARM_BIND(expand) {
  namespace py = pybind11;
  using O = spharm::ExpandOptions;
  // The options with the defaults of the C++ struct; Python forwards keywords onto it and
  // declares none of its own. Python names: tol, max_iter, max_gram_gb (the public API's).
  py::class_<O>(m, "ExpandOptions", "Options of expand (native/include/spharm/expand.hpp)")
      .def(py::init<>())
      .def_property(
          "method", [](const O& o) { return spharm::to_string(o.method); },
          [](O& o, const std::string& s) { o.method = spharm::parse_expand_method(s); })
      .def_readwrite("irf_initial_degree", &O::irf_initial_degree)
      .def_readwrite("irf_band", &O::irf_band)
      .def_readwrite("irf_passes", &O::irf_passes)
      .def_readwrite("irf_tol", &O::irf_tol)
      .def_readwrite("tol", &O::cg_tol)
      .def_readwrite("max_iter", &O::cg_max_iter)
      .def_readwrite("fast_eps", &O::fast_eps)
      .def_readwrite("fast_excess", &O::fast_excess)
      .def_property(
          "max_gram_gb", [](const O& o) { return o.max_gram_bytes / 1e9; },
          [](O& o, double gb) { o.max_gram_bytes = gb * 1e9; });
  m.attr("EXPAND_METHODS") = spharm::bind::enum_names(spharm::kExpandMethods);
  m.def("fast_pass_available", &spharm::fast_pass_available,
        "Whether this build has expand's fast pass (method 'fast'; built with ducc0)");
  m.def(
      "expand",
      [](const spharm::MatrixX3d& V, const spharm::MatrixX3d& S, int L, const O& o,
         const py::object& progress) {
        const spharm::Progress p = spharm::bind::progress_from(progress);
        spharm::ExpandResult r;
        {
          py::gil_scoped_release release;
          r = spharm::expand(V, S, L, o, p);
        }
        py::dict out;
        out["coeffs"] = spharm::real_to_complex(r.coeffs);
        out["method"] = spharm::to_string(r.method_used);
        out["iterations"] = r.iterations;
        out["relative_residual"] = r.relative_residual;
        out["regularization"] = r.regularization;  // > 0: the stable regularised lsf fit
        return out;
      },
      py::arg("V"), py::arg("S"), py::arg("L"), py::arg("options"), py::arg("progress"));
}
