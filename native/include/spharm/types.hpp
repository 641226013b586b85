// The basic types and constants every unit shares, defined once.
#pragma once
#include <Eigen/Dense>

#include <cmath>
#include <complex>

namespace spharm {

// (N, 3) rows: vertex positions, sphere points, a surface's real coefficients.
using Points = Eigen::Matrix<double, Eigen::Dynamic, 3>;
using MatrixX3d = Points;
using MatrixX3cd = Eigen::Matrix<std::complex<double>, Eigen::Dynamic, 3>;
// (M, 3) triangles, indices into Points.
using Faces = Eigen::Matrix<int, Eigen::Dynamic, 3>;

// The one pi of the native code; a unit takes it with `using constants::kPi;`.
namespace constants {
constexpr double kPi = 3.14159265358979323846;
}  // namespace constants

// Number of coefficients of degree <= L: (L + 1)^2.
inline Eigen::Index num_coeffs(int L) { return Eigen::Index(L + 1) * (L + 1); }

// The degree L of a coefficient table of `rows` = (L + 1)^2 rows; -1 when `rows` is not a
// positive square.
inline int degree_of_rows(Eigen::Index rows) {
  if (rows <= 0) return -1;
  const int L = int(std::lround(std::sqrt(double(rows)))) - 1;
  return num_coeffs(L) == rows ? L : -1;
}

}  // namespace spharm
