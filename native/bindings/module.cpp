// The `spharm_tools._native` extension: thin bindings of the C++ core (native/include).
#include "common.hpp"
#include "spharm/basis_pass.hpp"
#include "spharm/mesh_check.hpp"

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
  auto& spharm_error = pybind11::register_exception<std::invalid_argument>(m, "SpharmError", PyExc_ValueError);
  // A refused mesh is a SpharmError that keeps what check_mesh found: MeshError with .defect
  // and .elements (tried before the line above: pybind11 tries the latest translator first).
  // The class lives as long as the process, as the interpreter's own exception types do.
  static PyObject* mesh_error = PyErr_NewException("spharm_tools._native.MeshError", spharm_error.ptr(), nullptr);
  m.add_object("MeshError", pybind11::handle(mesh_error));
  pybind11::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const spharm::MeshError& e) {
      pybind11::object err = pybind11::handle(mesh_error)(e.what());
      err.attr("defect") = spharm::to_string(e.defect);
      err.attr("elements") = pybind11::array_t<int>(pybind11::ssize_t(e.elements.size()), e.elements.data());
      PyErr_SetObject(mesh_error, err.ptr());
    }
  });
  m.def("num_threads", [] { return spharm::num_threads(); }, "OpenMP threads the core uses");
  for (auto& [name, bind] : spharm::bind::registry()) bind(m);
}
