// Shared plumbing of the pybind11 module: each bind_<step>.cpp registers itself with
// SPHARM_BIND(step) { ... } so that adding a step never touches module.cpp.
// Bindings stay thin: convert arguments, release the GIL, call the core, convert results.
#pragma once
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <map>
#include <memory>
#include <string>

#include "spharm/progress.hpp"
#include "spharm/sampling.hpp"

namespace spharm::bind {

namespace py = pybind11;
using Binder = void (*)(py::module_&);

std::map<std::string, Binder>& registry();

struct Register {
  Register(const char* name, Binder b) { registry()[name] = b; }
};

// An optional Python callable f(fraction) -> bool|None as a core Progress. The callable runs
// with the GIL held; returning False cancels. Held through a shared_ptr so copies made while
// the GIL is released never touch Python reference counts.
inline Progress progress_from(const py::object& cb) {
  if (cb.is_none()) return {};
  auto held = std::make_shared<py::object>(cb);
  return [held](double fraction) {
    py::gil_scoped_acquire gil;
    py::object r = (*held)(fraction);
    return r.is_none() ? true : r.cast<bool>();
  };
}

// Row-major (N, 3) arrays as numpy hands them over.
using RowPoints = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;
using RowFaces = Eigen::Matrix<int, Eigen::Dynamic, 3, Eigen::RowMajor>;

}  // namespace spharm::bind

#define SPHARM_BIND(step)                                                              \
  static void spharm_bind_##step(pybind11::module_& m);                                \
  static ::spharm::bind::Register spharm_register_##step(#step, &spharm_bind_##step); \
  static void spharm_bind_##step(pybind11::module_& m)
