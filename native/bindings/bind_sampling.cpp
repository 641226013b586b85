#include "common.hpp"

SPHARM_BIND(sampling) {
  namespace py = pybind11;
  auto as_tuple = [](const spharm::SphereMesh& s) { return py::make_tuple(s.V, s.F); };
  m.def("icosphere", [as_tuple](int level) { return as_tuple(spharm::icosphere(level)); }, py::arg("level"));
  m.def("latlong_grid", [as_tuple](int nt, int np_) { return as_tuple(spharm::latlong_grid(nt, np_)); },
        py::arg("n_theta"), py::arg("n_phi"));
}
