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
#include <stdexcept>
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
// with the GIL held; returning False cancels. Any other return value (e.g. "yes") is refused
// as std::invalid_argument naming `progress`, not cast on a guess. Held through a shared_ptr
// so copies made while the GIL is released never touch Python reference counts.
inline Progress progress_from(const py::object& cb) {
  if (cb.is_none()) return {};
  if (!PyCallable_Check(cb.ptr()))
    throw std::invalid_argument("progress must be a callable f(fraction) -> bool or None, got " +
                                std::string(py::str(py::type::of(cb).attr("__name__"))));
  auto held = std::make_shared<py::object>(cb);
  return [held](double fraction) {
    py::gil_scoped_acquire gil;
    py::object r = (*held)(fraction);
    if (r.is_none()) return true;
    if (PyBool_Check(r.ptr())) return r.cast<bool>();
    // numpy booleans are booleans too; anything else is a mistake in the callback.
    const py::object np_bool = py::module_::import("numpy").attr("bool_");
    if (py::isinstance(r, np_bool)) return bool(py::bool_(r));
    throw std::invalid_argument("progress callback must return True, False or None, got " +
                                std::string(py::repr(r)) + " (a " +
                                std::string(py::str(py::type::of(r).attr("__name__"))) + ")");
  };
}

// The names of an enumeration's values (its k...s array in the core's header), as a tuple: the
// one list the Python layer and the add-on's menus read.
template <class Values>
py::tuple enum_names(const Values& values) {
  py::list out;
  for (const auto v : values) out.append(to_string(v));  // spharm::to_string, found by ADL
  return py::tuple(out);
}

}  // namespace spharm::bind

#define SPHARM_BIND(step)                                                              \
  static void spharm_bind_##step(pybind11::module_& m);                                \
  static ::spharm::bind::Register spharm_register_##step(#step, &spharm_bind_##step); \
  static void spharm_bind_##step(pybind11::module_& m)
