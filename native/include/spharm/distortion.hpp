// Mesh distortion measures (paper section 4.2): area distortion cost ADC (eqs. 7, 8) and
// length distortion cost LDC (eqs. 9, 10, Sander et al. 2001's singular values) of the
// piecewise-linear map that takes each triangle of `before` to the same triangle of `after`.
//
// Both meshes are normalised to total (flat triangle) area 1 first, so a map that preserves
// area up to a global scale scores 1. A triangle of `after` whose orientation disagrees with
// the orientation of `before` (judged by the sign of before's enclosed volume, so inward-
// facing meshes are handled) is counted as flipped and makes the worst costs infinite.
// Triangles of zero area in `before` carry no distortion of their own and are skipped.
#pragma once
#include <Eigen/Dense>

#include "spharm/orientation.hpp"
#include "spharm/sampling.hpp"

namespace spharm {

struct DistortionCosts {
  double adc_avg = 1, adc_worst = 1;  // eq. 7, eq. 8
  double ldc_avg = 1, ldc_worst = 1;  // eq. 9, eq. 10
  Eigen::Index flipped = 0;
  Eigen::Index degenerate = 0;  // zero-area triangles of `before`, skipped
};

// `after` triangles are oriented by det[a, b, c] when `after_is_sphere` (points around the
// origin), otherwise by their normals against `before`'s.
DistortionCosts distortion_costs(const Eigen::Ref<const Faces>& F,
                                 const Eigen::Ref<const Points>& before,
                                 const Eigen::Ref<const Points>& after,
                                 bool after_is_sphere = true);

// The (F, V) order of signed_volume, until parameterize.cpp and parameterize_mesh.cpp call
// the (V, F) one of orientation.hpp.
inline double signed_volume(const Eigen::Ref<const Faces>& F, const Eigen::Ref<const Points>& V) {
  return signed_volume(V, F);
}

}  // namespace spharm
