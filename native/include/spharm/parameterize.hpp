// Spherical parameterization of a closed genus-0 mesh (paper section 2): a bijective,
// near equal-area map of every vertex to a unit vector, and its bijectivity certificate.
//
// Method (coarse to fine, in the spirit of Praun and Hoppe 2003):
//  1. A progressive mesh: shortest surface edges are collapsed (link condition kept, so
//     every intermediate mesh is a valid genus-0 triangulation) down to a tetrahedron,
//     which is mapped to a regular tetrahedron on the sphere.
//  2. Vertices are split back in reverse order. Each new vertex starts next to its parent,
//     inside the wedge of faces it takes over, where every face is positively oriented for
//     a small enough offset; then it and its parent are relaxed locally.
//  3. Whenever the vertex count has grown by `level_growth`, the whole level is relaxed:
//     L-BFGS on all its vertices (a fixed graph Laplacian, factorised once per level with
//     CHOLMOD (supernodal, converted to simplicial for the solves) or Eigen, as the initial
//     inverse Hessian; a line search that meets a fold backs off to half the first fold of
//     the folded faces), then Gauss-Seidel sweeps of vertex-local descent, run colour class by colour class
//     (vertices of one class share no face, so a class moves in parallel with the same
//     result for any thread count). A step is taken only if it lowers the energy, and the
//     energy is infinite for a folded triangle, so no step ever inverts a face. L-BFGS
//     also stops early once its last three steps lowered the energy by under 1e-6
//     (relative) each on average.
//  4. At full resolution: rounds of L-BFGS, a local sweep and extra local iterations around
//     the most distorted faces, until the energy stalls. The result is certified (every
//     face oriented like the surface, spherical areas summing to 4 pi) or an error.
//
// Energy per face f (surface area fraction a_f, sphere fraction b_f of the chord triangle,
// d_f the same with det[P, Q, R] / 2 in place of the chord area, which vanishes exactly at a
// fold; r = b_f / a_f, r_d = d_f / a_f, p = area_power):
//     a_f (r^p + r_d^-p) / p                            area distortion (and fold barrier)
//   + length_weight * a_f |J_f|^2 (1 + 1/r_d^2) / 2    symmetric Dirichlet (length distortion)
// with J_f the Jacobian of the linear map of the surface triangle to the sphere chord
// triangle (length_term "stretch" drops the 1: a_f |J_f^-1|^2 / 2, the L2 stretch of the
// sphere-to-surface map that Praun and Hoppe minimise, penalising only surface lengths
// squeezed on the sphere), both normalised to total area 1 (a_f |J_f|^2 evaluated by the cotangent formula,
// each face once for the gradients of its three vertices). Surface areas are floored (5% of the mean face
// on coarse levels, 1e-4 at full resolution) so degenerate faces keep room on the sphere.
#pragma once
#include <Eigen/Dense>
#include <array>
#include <string>

#include "spharm/progress.hpp"
#include "spharm/sampling.hpp"

namespace spharm {

enum class ParameterizeMethod {
  EqualArea,   // area distortion first, a small length term (length_weight 0.3)
  LowStretch,  // area and length distortion balanced (length_weight 1)
};

enum class LengthTerm {
  Symmetric,  // |J|^2 + |J^-1|^2: lengths neither stretched nor squeezed on the sphere
  Stretch,    // |J^-1|^2 only: surface lengths not squeezed (detail keeps room on the sphere)
};

// Every value of each enumeration, in menu order (the binding exports their names).
inline constexpr std::array<ParameterizeMethod, 2> kParameterizeMethods{ParameterizeMethod::EqualArea,
                                                                        ParameterizeMethod::LowStretch};
inline constexpr std::array<LengthTerm, 2> kLengthTerms{LengthTerm::Symmetric, LengthTerm::Stretch};

// The length weight a method uses when ParameterizeOptions::length_weight is negative.
inline double method_length_weight(ParameterizeMethod m) {
  return m == ParameterizeMethod::EqualArea ? 0.3 : 1.0;
}

struct ParameterizeOptions {
  ParameterizeMethod method = ParameterizeMethod::EqualArea;
  // Weight of the length distortion term; negative means the method's default.
  double length_weight = -1;
  LengthTerm length_term = LengthTerm::Symmetric;
  // Exponent p of the area term a (r^p + r^-p) / p: above 1 it weighs the worst faces more.
  double area_power = 1;
  // Relax every vertex whenever the vertex count has grown by this factor (> 1).
  double level_growth = 1.2;
  // Gauss-Seidel sweeps over all vertices at each level, and at the finest level.
  int level_sweeps = 2;
  // Global (Laplacian-preconditioned L-BFGS) steps at each level from 100 vertices on.
  int level_global_steps = 20;
  int final_sweeps = 4;
  // Global (Laplacian-preconditioned) descent steps before each final sweep.
  int global_steps = 30;
  // Descent iterations per vertex visit.
  int vertex_iterations = 3;
  // Stop the final sweeps when the energy drops by less than this fraction per sweep.
  double tolerance = 1e-4;

  // Throws std::invalid_argument naming the first option out of range (NaN included).
  void validate() const;
};

struct Certificate {
  bool bijective = false;
  Eigen::Index flipped = 0;  // faces not oriented like the surface (det <= 0)
  double area_sum = 0;       // signed spherical areas, relative to the surface's orientation
};

// Signed, orientation-corrected bijectivity check of S (unit vectors) as a map of (V, F):
// every face positively oriented relative to the surface's own orientation (judged by its
// signed volume) and spherical areas summing to 4 pi (to `tol` relative).
Certificate certify_sphere_map(const Eigen::Ref<const Points>& V, const Eigen::Ref<const Faces>& F,
                               const Eigen::Ref<const Points>& S, double tol = 1e-8);

// Checks that (V, F) passes check_mesh (mesh_check.hpp): a closed, oriented, manifold,
// connected genus-0 triangle mesh with finite coordinates, no loose vertex and no face of zero
// area; throws std::invalid_argument with check_mesh's message for the first defect found.
void require_genus0(const Eigen::Ref<const Points>& V, const Eigen::Ref<const Faces>& F);

// The map. `initial` (optional, empty or (N, 3)) is a sphere map the caller already has:
// it must be certified bijective (else invalid_argument) and is only improved by the final
// sweeps (energy never increases). Throws std::runtime_error if the result could not be
// certified (never returned silently), Cancelled if progress returns false.
Points parameterize(const Eigen::Ref<const Points>& V, const Eigen::Ref<const Faces>& F,
                    const ParameterizeOptions& options = {}, const Progress& progress = {},
                    const Eigen::Ref<const Points>& initial = Points());

ParameterizeMethod parse_parameterize_method(const std::string& name);
std::string to_string(ParameterizeMethod m);
LengthTerm parse_length_term(const std::string& name);
std::string to_string(LengthTerm t);

}  // namespace spharm
