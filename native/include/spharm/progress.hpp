// Progress reporting and cancellation for long native calls.
//
// A Progress callback receives the fraction done in [0, 1] and returns false to cancel; the
// call then throws spharm::Cancelled before touching any output. Callbacks are only ever
// invoked from the calling thread (never from inside an OpenMP region), so a binding may
// take a language lock inside it.
#pragma once
#include <functional>
#include <stdexcept>

namespace spharm {

using Progress = std::function<bool(double fraction)>;

struct Cancelled : std::runtime_error {
  Cancelled() : std::runtime_error("operation cancelled by the progress callback") {}
};

// Reports `fraction` and throws Cancelled if the callback asks to stop. An empty callback
// is a no-op.
inline void report(const Progress& progress, double fraction) {
  if (progress && !progress(fraction < 0 ? 0 : (fraction > 1 ? 1 : fraction))) throw Cancelled();
}

// The sub-range [p0, p1] of `progress` as a callback of its own (empty stays empty).
inline Progress sub_progress(const Progress& progress, double p0, double p1) {
  if (!progress) return {};
  return [progress, p0, p1](double f) { return progress(p0 + (p1 - p0) * f); };
}

}  // namespace spharm
