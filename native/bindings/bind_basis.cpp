#include "common.hpp"
#include "spharm/sh_basis.hpp"

SPHARM_BIND(basis) {
  namespace py = pybind11;
  m.def("sph_harm", &spharm::sph_harm, py::arg("L"), py::arg("theta"), py::arg("phi"),
        py::call_guard<py::gil_scoped_release>());
  m.def("real_to_complex", &spharm::real_to_complex, py::arg("a"));
  m.def("complex_to_real", &spharm::complex_to_real, py::arg("c"));
}
