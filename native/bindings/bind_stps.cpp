#include "common.hpp"
#include "spharm/stps.hpp"

SPHARM_BIND(stps) {
  namespace py = pybind11;
  m.attr("STPS_SCHEMES") = spharm::bind::enum_names(spharm::kStpsSchemes);
  m.def("stps_kernel", py::vectorize(&spharm::stps_kernel), py::arg("z"),
        "Wahba's pseudo-spline kernel R(z), m = 2 (paper eq. 4, factorials restored)");
  m.def("stps_q2", py::vectorize(&spharm::stps_q2), py::arg("W"), "q2 of eq. 5 at W = (1 - z)/2");
  py::class_<spharm::Stps>(m, "Stps")
      .def(py::init([](const spharm::Points& P, const spharm::Points& Q, const std::string& scheme) {
             return spharm::Stps(P, Q, spharm::parse_stps_scheme(scheme));
           }),
           py::arg("P"), py::arg("Q"), py::arg("scheme") = "tangent")
      .def(
          "__call__",
          [](const spharm::Stps& s, const spharm::Points& X) {
            py::gil_scoped_release release;
            return s(X);
          },
          py::arg("X"))
      .def(
          "field",
          [](const spharm::Stps& s, const spharm::Points& X) {
            py::gil_scoped_release release;
            return s.field(X);
          },
          py::arg("X"))
      .def_property_readonly("scheme", [](const spharm::Stps& s) { return spharm::to_string(s.scheme()); })
      .def_property_readonly("P", &spharm::Stps::sources);
}
