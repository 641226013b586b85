// The `spharm_tools._native` extension: thin bindings of the C++ core (native/include).
#include "common.hpp"
#include "spharm/basis_pass.hpp"

namespace spharm::bind {
std::map<std::string, Binder>& registry() {
  static std::map<std::string, Binder> r;
  return r;
}
}  // namespace spharm::bind

PYBIND11_MODULE(_native, m) {
  m.doc() = "spharm-tools native core (C++17, Eigen, OpenMP)";
  pybind11::register_exception<spharm::Cancelled>(m, "Cancelled", PyExc_RuntimeError);
  // The one translator of user-causable errors: the core throws std::invalid_argument with a
  // message naming what to change; Python sees spharm_tools.errors.SpharmError (a ValueError).
  pybind11::register_exception<std::invalid_argument>(m, "SpharmError", PyExc_ValueError);
  m.def("num_threads", [] { return spharm::num_threads(); }, "OpenMP threads the core uses");
  for (auto& [name, bind] : spharm::bind::registry()) bind(m);
}
