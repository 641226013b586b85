// Landmark-guided SPHARM registration (paper section 4).
//
// Object space: size normalisation and a least-squares rigid fit of corresponding landmarks
// (ICP with known correspondence converges in one closed-form step: Kabsch without reflection,
// rigid.hpp).
//
// Parameter space: the individual's map S is warped by an STPS (stps.hpp) so that its landmarks
// land on the template's. The four methods of section 4.3:
//   Bstps   Alg. 1: one STPS on the maps as they are.
//   Hstps   Alg. 2: the individual's net is first rotated; rotations are sampled
//           hierarchically (icosahedral axes at levels 1..max_level, each level only around
//           the current top-K), every candidate is warped and scored by the selection rule of
//           4.2.3, until the best cost stops improving.
//   RBstps, RHstps (4.3.3): template and individual landmarks are first rotated so that the
//           point P minimising max_i |P . P_i| becomes the north pole; the method runs there
//           and the result is rotated back into the template's frame.
// Choices where the paper is silent (documented in registration.py too):
//   * The spin gamma about the pole is not sampled (paper: gamma = 0) but set in closed form to
//     the spin that best aligns the rotated individual landmarks with the template's
//     (fit_spin = false keeps the paper's gamma = 0). For the
//     paper's angle scheme a spin only shifts delta-phi by a constant (no change); for the
//     rotation-equivariant schemes it is what makes gamma irrelevant to the search.
//   * HSTPS also scores the unrotated net, so it never does worse than BSTPS on the search mesh.
//   * Candidates are scored on the individual's own mesh when it has at most search_faces faces,
//     otherwise on an icosphere of about that many faces; the final top-K are re-scored on the
//     full mesh.
//   * Selection key: (flipped faces, worst ADC, average ADC, worst LDC, average LDC),
//     lexicographic: the paper's rule with fold count first (unfolded always wins).
//   * fold_free: a result that flips only a few faces (at most repair_faces; typically slivers
//     of the input map, which any warp that is not affine at their scale flips) is untangled
//     locally: vertices of flipped faces (never a landmark vertex) move to maximise the
//     smallest orientation margin of their 1-ring, the set growing ring by ring until no face
//     is flipped. Otherwise the displacement
//     is split into 2, 4, ..., max_steps STPS steps along the landmarks' geodesics (a
//     composition of small warps, each near the identity), again with the local untangling.
//     Landmarks still land exactly. "Fold-free" means certified (orientation.hpp): no flipped
//     face AND a signed spherical area of 4 pi, since a warp of landmarks in another order can
//     flip nothing and still wrap the sphere several times. If every top-K candidate fails the
//     certificate, the least-folding result is returned with certified = false and the
//     landmark pairs at fault (the caller raises). Target landmarks that coincide while their
//     sources do not are found first and returned uncertified without a search.
#pragma once
#include <Eigen/Dense>
#include <array>
#include <string>
#include <utility>
#include <vector>

#include "spharm/distortion.hpp"
#include "spharm/progress.hpp"
#include "spharm/stps.hpp"

namespace spharm {

// ---- object space ----
struct LandmarkAlignment {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();  // x' = T [x; 1]
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  double scale = 1;
  double rms = 0;  // landmark residual after the fit, template units
};
// Individual landmarks A (n, 3) onto template landmarks B (n, 3), n >= 3 not collinear.
// scale: multiply by the ratio of landmark centroid sizes (RMS distance to the centroid).
LandmarkAlignment align_landmarks(const Eigen::Ref<const Points>& A, const Eigen::Ref<const Points>& B,
                                  bool scale = true);

// ---- parameter-space helpers ----
// f(P) = max_i |P . L_i| (section 4.3.3) and its global minimiser (exact enumeration of the
// points where three constraints are equal or two vanish, for n <= 60; sampling plus a local
// pattern search beyond).
double pole_objective(const Eigen::Vector3d& P, const Eigen::Ref<const Points>& L);
Eigen::Vector3d pole_point(const Eigen::Ref<const Points>& L);

// Spin gamma about z minimising sum |Rz(gamma) a_i - b_i|^2, and Rz(gamma).
Eigen::Matrix3d best_spin(const Eigen::Ref<const Points>& A, const Eigen::Ref<const Points>& B);
// The selection rule of 4.2.3 (with fold count first): true if a is strictly better than b.
bool selection_better(const DistortionCosts& a, const DistortionCosts& b);

enum class RegisterMethod { Bstps, Hstps, RBstps, RHstps };
// Every method, in menu order (the binding exports their names).
inline constexpr std::array<RegisterMethod, 4> kRegisterMethods{RegisterMethod::Bstps, RegisterMethod::Hstps,
                                                                RegisterMethod::RBstps, RegisterMethod::RHstps};
RegisterMethod parse_register_method(const std::string& name);
std::string to_string(RegisterMethod m);

struct RegisterOptions {
  RegisterMethod method = RegisterMethod::RHstps;
  StpsScheme scheme = StpsScheme::Tangent;
  int top_k = 5;
  int max_level = 4;          // rotation samples: icosphere levels 1..max_level (42..2562 axes)
  int search_faces = 20480;   // candidates scored on the own mesh up to this size, else an icosphere
  // Default for every method: a returned map must be certified, so the paper's plain methods
  // (which fold, its Table 3) are only reachable with fold_free = false, as a refused result.
  bool fold_free = true;
  int max_steps = 64;         // fold avoidance: at most this many STPS steps
  bool fit_spin = true;       // spin about the pole in closed form; false: gamma = 0 (the paper)
  int repair_faces = -1;      // untangle locally up to this many flipped faces (-1: max(64, M/200))

  // The one check of these fields (register_landmarks runs it first; the Python layer relies
  // on it): throws std::invalid_argument naming the first bad field, its rule and its value.
  void validate() const;
};
// The spin names of the bindings: "fit" (fit_spin = true) or "zero" (false, the paper's
// gamma = 0); parse_spin throws std::invalid_argument for any other name.
bool parse_spin(const std::string& name);
std::string spin_name(bool fit_spin);

struct RegisterResult {
  Points sphere;                       // the individual's new map
  DistortionCosts costs;               // of `sphere` against the original map
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();           // rigid part before the warp
  Eigen::Matrix3d template_rotation = Eigen::Matrix3d::Identity();  // R-variants' pole rotation
  double landmark_error = 0;           // max angle (rad) between moved and target landmarks
  int steps = 1;                       // STPS steps of the returned warp
  int candidates = 0;                  // rotations scored
  int levels = 0;                      // HSTPS levels run
  int search_faces = 0;                // faces of the mesh candidates were scored on
  int repaired = 0;                    // vertices moved by the local untangling
  double area_sum = 0;                 // signed spherical area of `sphere` (4 pi: covered once)
  bool certified = false;              // no flipped face AND area_sum = 4 pi (a bijection)
  bool folded = false;                 // = !certified
  // When not certified: why ("coincident_targets": two landmarks sent to one point, nothing
  // searched; "flipped_faces"; "multiple_covering": nothing flipped but the sphere covered
  // area_sum / 4 pi times) and the landmark index pairs at fault (coincident targets, or the
  // pairs whose arrangement differs most between the two spheres; may be empty).
  std::string fault;
  std::vector<std::pair<int, int>> fault_pairs;
};

// Stages (register.cpp): the options' and inputs' checks; coincident targets refused; the
// landmark rotation of 4.3.3 (R-variants); the rotation search scored by 4.2.3 (Alg. 1 or 2);
// the top K re-scored on the full mesh; the parameter-space warp with fold avoidance; the
// result rotated back to the template's frame with its costs (4.2) and certificate.
// Throws std::invalid_argument for bad options (RegisterOptions::validate) or inputs.
RegisterResult register_landmarks(const Eigen::Ref<const Points>& S, const Eigen::Ref<const Faces>& F,
                                  const Eigen::Ref<const Points>& P, const Eigen::Ref<const Points>& Q,
                                  const RegisterOptions& options = {}, const Progress& progress = {});

}  // namespace spharm
