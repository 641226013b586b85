#include "common.hpp"
#include "spharm/sh_rotation.hpp"

SPHARM_BIND(sh_rotation) {
  namespace py = pybind11;
  using Rows9 = Eigen::Matrix<double, Eigen::Dynamic, 9, Eigen::RowMajor>;
  m.def(
      "wigner_real",
      [](const Eigen::Matrix3d& R, int L) {
        const std::vector<double> t = spharm::wigner_real(R, L);
        py::list blocks;
        for (int l = 0; l <= L; ++l)
          blocks.append(Eigen::MatrixXd(Eigen::Map<const Eigen::MatrixXd>(t.data() + spharm::wigner_offset(l), 2 * l + 1, 2 * l + 1)));
        return blocks;
      },
      py::arg("R"), py::arg("L"));
  m.def(
      "rotate_coefficients",
      [](const spharm::MatrixX3cd& C, const Eigen::Matrix3d& R) {
        const spharm::MatrixX3d a = spharm::complex_to_real(C);
        py::gil_scoped_release release;
        return spharm::real_to_complex(spharm::rotate_real(a, R));
      },
      py::arg("C"), py::arg("R"));
  m.def(
      "score_rotations",
      [](const spharm::MatrixX3cd& C, const spharm::MatrixX3cd& Ct, const Rows9& Rs, int degree, bool scale) {
        const spharm::MatrixX3d a = spharm::complex_to_real(C), b = spharm::complex_to_real(Ct);
        std::vector<spharm::RotationScore> s;
        {
          py::gil_scoped_release release;
          s = spharm::score_rotations(a, b, Rs, degree, scale);
        }
        Eigen::VectorXd d2(Eigen::Index(s.size())), sc(Eigen::Index(s.size()));
        Rows9 Ro(Eigen::Index(s.size()), 9);
        for (size_t i = 0; i < s.size(); ++i) {
          d2[Eigen::Index(i)] = s[i].d2;
          sc[Eigen::Index(i)] = s[i].scale;
          for (int r = 0; r < 3; ++r)
            for (int c = 0; c < 3; ++c) Ro(Eigen::Index(i), 3 * r + c) = s[i].object_rotation(r, c);
        }
        return py::make_tuple(d2, Ro, sc);
      },
      py::arg("C"), py::arg("C_template"), py::arg("Rs"), py::arg("degree"), py::arg("scale"));
}
