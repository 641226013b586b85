// Sampling meshes of the sphere for reconstruction (paper figs. 1 and 8).
#pragma once
#include <Eigen/Dense>

#include "spharm/types.hpp"

namespace spharm {

struct SphereMesh {
  Points V;  // unit vectors
  Faces F;   // counter-clockwise seen from outside (outward normals)
};

// Icosahedral subdivision: level 0 is the icosahedron (12 vertices); each level splits every
// triangle in four and projects to the sphere: 10 * 4^level + 2 vertices, 20 * 4^level faces.
SphereMesh icosphere(int level);

// Regular latitude-longitude grid, closed: n_theta rows of polar angle theta_i = pi i /
// (n_theta - 1), the first and last being single pole vertices, and n_phi columns of azimuth
// phi_j = 2 pi j / n_phi. (n_theta - 2) * n_phi + 2 vertices; quads split into triangles,
// triangle fans at the poles. Needs n_theta >= 3, n_phi >= 3.
SphereMesh latlong_grid(int n_theta, int n_phi);

}  // namespace spharm
