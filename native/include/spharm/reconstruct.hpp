// Reconstruction (paper section 5.1): surface points from SPHARM coefficients at any sphere
// points, optionally truncated at a lower degree (a low-pass filter: degree d keeps the
// coefficients with l <= d, i.e. exactly the expansion truncated at d), and the paper's
// error measures.
#pragma once
#include <Eigen/Dense>

#include "spharm/progress.hpp"
#include "spharm/sh_basis.hpp"

namespace spharm {

// Points sum_{l <= degree} a_lm u_lm(S_i) from real-basis coefficients `a` ((L+1)^2, 3).
// degree < 0 means the full L. Throws std::invalid_argument on shapes or degree > L.
MatrixX3d reconstruct_real(const Eigen::Ref<const MatrixX3d>& a,
                           const Eigen::Ref<const MatrixX3d>& S, int degree = -1,
                           const Progress& progress = {});

struct ReconstructionError {
  double max = 0;  // E_m = max_k ||p_k - r_k||
  double rms = 0;  // E_a = sqrt(mean_k ||p_k - r_k||^2)
};

// E_m and E_a of the paper, with both point sets moved and uniformly scaled so that the
// bounding box of V fits [0,1]^3 (its longest side becomes 1).
ReconstructionError reconstruction_error(const Eigen::Ref<const MatrixX3d>& V,
                                         const Eigen::Ref<const MatrixX3d>& R);

// Table 1: (N * 3) / ((L+1)^2 * 2 * 3), the complex coefficients counted as two reals each.
double compression_ratio(Eigen::Index n_vertices, int L);

}  // namespace spharm
