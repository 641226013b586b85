// Spherical parameterization, the driver (see parameterize.hpp): simplify to a tetrahedron,
// split back with relaxation at each level, final rounds at full resolution, certificate.
// The units: parameterize_progressive_mesh (collapses and fold-free splits),
// parameterize_energy (the energy per face), parameterize_optimiser (local and global
// descent); parameterize_mesh (input check and certificate).
#include "spharm/parameterize.hpp"

#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "parameterize_optimiser.hpp"
#include "spharm/orientation.hpp"

namespace spharm {

using namespace param;

namespace {

// Floors of a face's surface area fraction, times the face count: faces of the coarse
// meshes can be nearly degenerate on the surface, and their sphere area must not follow
// them to zero (the splits inside them need room); at full resolution only true slivers.
constexpr double kCoarseFloor = 0.05, kFineFloor = 1e-4;
// The base tetrahedron gets this many times level_sweeps sweeps.
constexpr int kBaseSweeps = 4;
// Levels get L-BFGS steps from this many vertices on (below, sweeps suffice).
constexpr int kMinGlobalVertices = 100;
// Each final round polishes the faces whose area distortion exceeds kPolishDistortion,
// kPolishIterations descent steps per vertex visit.
constexpr double kPolishDistortion = 3.0;
constexpr int kPolishIterations = 20;

}  // namespace

void ParameterizeOptions::validate() const {
  auto refuse = [](const char* name, const char* rule, double value) {
    std::ostringstream os;
    os << "parameterize option " << name << " must be " << rule << ", got " << value;
    throw std::invalid_argument(os.str());
  };
  // length_weight < 0 (finite) means the method's default.
  if (!std::isfinite(length_weight)) refuse("length_weight", "a finite number (>= 0, or < 0 for the method's default)", length_weight);
  if (!(area_power > 0) || !std::isfinite(area_power)) refuse("area_power", "a finite number > 0", area_power);
  if (!(level_growth > 1) || !std::isfinite(level_growth)) refuse("level_growth", "a finite number > 1", level_growth);
  if (level_sweeps < 0) refuse("level_sweeps", ">= 0", level_sweeps);
  if (level_global_steps < 0) refuse("level_global_steps", ">= 0", level_global_steps);
  if (final_sweeps < 0) refuse("final_sweeps", ">= 0", final_sweeps);
  if (global_steps < 0) refuse("global_steps", ">= 0", global_steps);
  if (vertex_iterations < 1) refuse("vertex_iterations", ">= 1", vertex_iterations);
  if (!(tolerance >= 0) || !std::isfinite(tolerance)) refuse("tolerance", "a finite number >= 0", tolerance);
}

ParameterizeMethod parse_parameterize_method(const std::string& name) {
  if (name == "equal_area") return ParameterizeMethod::EqualArea;
  if (name == "low_stretch") return ParameterizeMethod::LowStretch;
  throw std::invalid_argument("unknown parameterization method '" + name +
                              "' (choose equal_area or low_stretch)");
}

std::string to_string(ParameterizeMethod m) {
  return m == ParameterizeMethod::EqualArea ? "equal_area" : "low_stretch";
}

LengthTerm parse_length_term(const std::string& name) {
  if (name == "symmetric") return LengthTerm::Symmetric;
  if (name == "stretch") return LengthTerm::Stretch;
  throw std::invalid_argument("unknown length term '" + name + "' (choose symmetric or stretch)");
}

std::string to_string(LengthTerm t) { return t == LengthTerm::Symmetric ? "symmetric" : "stretch"; }

Points parameterize(const Eigen::Ref<const Points>& V, const Eigen::Ref<const Faces>& F0,
                    const ParameterizeOptions& o, const Progress& progress,
                    const Eigen::Ref<const Points>& initial) {
  o.validate();
  require_genus0(V, F0);
  const int n = int(V.rows());
  // Work with outward faces; the map's orientation then follows the surface's own.
  Faces F = F0;
  if (surface_orientation(V, F0) < 0) F.col(1).swap(F.col(2));
  EnergyParams terms;  // the options' weights; the normalisation is the relaxer's
  terms.lambda = o.length_weight >= 0 ? o.length_weight : method_length_weight(o.method);
  terms.forward = o.length_term == LengthTerm::Symmetric ? 1.0 : 0.0;
  terms.power = o.area_power;
  ProgressiveMesh pm(F, n);
  Points S(n, 3);
  Relaxer rx(V, pm, S, terms, o.vertex_iterations);
  const bool has_initial = initial.rows() > 0;
  if (has_initial) {
    if (initial.rows() != n) throw std::invalid_argument("the initial sphere must have one point per vertex");
    if (!initial.allFinite()) throw std::invalid_argument("the initial sphere has NaN or Inf");
    S = initial;
    S.rowwise().normalize();
    const Certificate c = certify_sphere_map(V, F0, S);
    if (!c.bijective)
      throw std::invalid_argument("the initial sphere is not bijective (" + std::to_string(c.flipped) +
                                  " flipped faces, area sum " + std::to_string(c.area_sum) + ")");
    report(progress, 0.5);
  } else {
    std::vector<Collapse> hist = simplify(pm, V, F, progress);
    if (pm.alive_vertices() != 4)
      throw std::runtime_error("parameterize: the mesh could not be simplified to a tetrahedron");
    place_tetrahedron(pm, S, n);
    rx.renormalise(kCoarseFloor);
    for (int s = 0; s < kBaseSweeps * o.level_sweeps; ++s) sweep(rx, colour_alive(pm, n));
    double next_level = 4 * o.level_growth;
    const std::size_t K = hist.size();
    for (std::size_t k = K; k-- > 0;) {
      const Collapse& rec = hist[k];
      pm.split(rec);
      rx.faces_changed(rec);
      if (!place_split(pm, S, rec))
        throw std::runtime_error("parameterize: could not place split vertex " + std::to_string(rec.v));
      rx.set_step(rec.v, 0);
      rx.relax(rec.v);
      rx.relax(rec.u);
      rx.relax(rec.v);
      if (pm.alive_vertices() >= next_level || k == 0) {
        rx.renormalise(k == 0 ? kFineFloor : kCoarseFloor);
        if (o.level_global_steps > 0 && pm.alive_vertices() >= kMinGlobalVertices && k > 0) {
          level_global(V, pm, S, rx.params(), o.level_global_steps);
          rx.renormalise(kCoarseFloor);
        }
        const Classes classes = colour_alive(pm, n);
        rx.freeze();
        for (int s = 0; s < o.level_sweeps; ++s) sweep(rx, classes);
        rx.thaw();
        next_level = pm.alive_vertices() * o.level_growth;
        report(progress, 0.1 + 0.4 * double(K - k) / K);
      }
    }
  }
  // Final passes at full resolution (a global step, then a local sweep) until the energy
  // stalls.
  GlobalStepper global(V, F);
  const Classes classes = colour_alive(pm, n);
  rx.renormalise(kFineFloor);
  rx.freeze();  // the mesh is whole from here on
  double e_prev = rx.total_energy();
  for (int s = 0; s < o.final_sweeps; ++s) {
    global.run(S, rx.params(), o.global_steps);
    rx.renormalise(kFineFloor);
    sweep(rx, classes);
    polish_worst(rx, pm, n, kPolishDistortion, kPolishIterations);
    rx.renormalise(kFineFloor);
    const double e = rx.total_energy();
    report(progress, 0.5 + 0.5 * double(s + 1) / o.final_sweeps);
    if (e_prev - e <= o.tolerance * e_prev) break;
    e_prev = e;
  }
  const Certificate c = certify_sphere_map(V, F0, S);
  if (!c.bijective)
    throw std::runtime_error("parameterize: the map could not be certified bijective (" +
                             std::to_string(c.flipped) + " flipped faces, area sum " +
                             std::to_string(c.area_sum) + ")");
  report(progress, 1.0);
  return S;
}

}  // namespace spharm
