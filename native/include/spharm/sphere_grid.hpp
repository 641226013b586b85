// Exact spherical-harmonic transforms on a Gauss-Legendre grid (n_lat Gauss nodes in
// cos(theta) times n_lon equally spaced azimuths). With n_lat > D/2 and n_lon > D the grid
// integrates every band-limited function of degree <= D exactly, so T_g p = P_L(g * f_p),
// the band-limited projection of a product with a weight function g, costs O(L^3) per
// application instead of a pass over the data points.
//
// The expansion's conjugate-gradient solver uses it as its preconditioner: for sample points
// of density rho (points per unit area), B^T B is close to T_rho, whose inverse is close to
// T_{1/rho} when rho varies slowly (see expand.cpp).
#pragma once
#include <Eigen/Dense>

#include "spharm/basis_pass.hpp"

namespace spharm {

// Gauss-Legendre nodes x (increasing) and weights w on [-1, 1]: exact for polynomials of
// degree <= 2n - 1.
void gauss_legendre(int n, Eigen::VectorXd& x, Eigen::VectorXd& w);

class SphereGrid {
 public:
  // A grid exact for products up to total degree `exact_degree`, for coefficients of degree L.
  SphereGrid(int L, int exact_degree);

  Eigen::Index size() const { return Eigen::Index(n_lat_) * n_lon_; }
  // Unit vectors of the grid nodes, ring by ring (row r * n_lon + j).
  MatrixX3d points() const;

  // Values (size() x 3) of the packed coefficients c at the nodes.
  MatrixX3d synthesize(const Packed& c) const;
  // sum over nodes of quadrature weight * X(node) * u_lm(node): the exact integrals
  // int X u_lm dA when X is band-limited to exact_degree - L.
  Packed integrate(const MatrixX3d& X) const;

 private:
  int L_, n_lat_, n_lon_;
  Eigen::VectorXd z_, w_;        // ring cos(theta), node weights
  Eigen::MatrixXd P_;            // (n_lat x num_packed(L)) Legendre values per ring
  Eigen::MatrixXd cos_, sin_;    // (n_lon x L+1): sqrt(2) cos(m phi_j), sqrt(2) sin(m phi_j)
};

}  // namespace spharm
