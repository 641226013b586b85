// Local untangling of a sphere map (register.hpp's fold_free): a map Y of the sphere mesh
// (S, F) that flips a few faces is repaired by moving vertices of the flipped faces, except
// `fixed` ones (landmarks), into the kernel of their 1-ring: the point of the sphere that
// maximises the smallest orientation margin v . n_e over the ring's edge normals (max-min
// untangling, one vertex at a time, by a pattern search). The movable set grows ring by ring
// until no face is flipped, then the moved vertices are centred in their kernels.
#pragma once
#include <Eigen/Dense>

#include <vector>

#include "spharm/types.hpp"

namespace spharm {

// Returns the number of vertices moved (0 when nothing was flipped), or -1 if faces are still
// flipped after max_rings expansions (Y is then partly moved: pass a copy). Orientation is
// judged against S's own (its signed volume), face by face with orientation.hpp's predicate.
int untangle(const Eigen::Ref<const Points>& S, const Eigen::Ref<const Faces>& F, Points& Y,
             const std::vector<bool>& fixed, int max_rings = 8);

}  // namespace spharm
