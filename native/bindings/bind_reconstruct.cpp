#include "common.hpp"
#include "spharm/reconstruct.hpp"

SPHARM_BIND(reconstruct) {
  namespace py = pybind11;
  m.def(
      "reconstruct",
      [](const spharm::MatrixX3cd& C, const spharm::MatrixX3d& S, int degree, const py::object& progress) {
        const spharm::MatrixX3d a = spharm::complex_to_real(C);
        const spharm::Progress p = spharm::bind::progress_from(progress);
        py::gil_scoped_release release;
        return spharm::reconstruct_real(a, S, degree, p);
      },
      py::arg("C"), py::arg("S"), py::arg("degree"), py::arg("progress"));
  m.def(
      "reconstruction_error",
      [](const spharm::MatrixX3d& V, const spharm::MatrixX3d& R) {
        const auto e = spharm::reconstruction_error(V, R);
        return py::make_tuple(e.max, e.rms);
      },
      py::arg("V"), py::arg("R"));
  m.def("compression_ratio", &spharm::compression_ratio, py::arg("n_vertices"), py::arg("L"));
}
