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
// The (V, F) order of the house: both vertex arrays (one row per vertex), then the faces.
DistortionCosts distortion_costs(const Eigen::Ref<const Points>& before,
                                 const Eigen::Ref<const Points>& after,
                                 const Eigen::Ref<const Faces>& F, bool after_is_sphere = true);

}  // namespace spharm
