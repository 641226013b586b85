#include "common.hpp"
#include "spharm/expand.hpp"

SPHARM_BIND(expand) {
  namespace py = pybind11;
  m.def(
      "expand",
      [](const spharm::MatrixX3d& V, const spharm::MatrixX3d& S, int L, const std::string& method,
         int irf_initial_degree, int irf_band, int irf_passes, double irf_tol, double cg_tol, int cg_max_iter,
         double max_gram_bytes, const py::object& progress) {
        spharm::ExpandOptions o;
        o.method = spharm::parse_expand_method(method);
        o.irf_initial_degree = irf_initial_degree;
        o.irf_band = irf_band;
        o.irf_passes = irf_passes;
        o.irf_tol = irf_tol;
        o.cg_tol = cg_tol;
        o.cg_max_iter = cg_max_iter;
        o.max_gram_bytes = max_gram_bytes;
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
        return out;
      },
      py::arg("V"), py::arg("S"), py::arg("L"), py::arg("method"), py::arg("irf_initial_degree"),
      py::arg("irf_band"), py::arg("irf_passes"), py::arg("irf_tol"), py::arg("cg_tol"), py::arg("cg_max_iter"),
      py::arg("max_gram_bytes"), py::arg("progress"));
}
