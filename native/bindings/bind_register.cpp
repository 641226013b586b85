#include "common.hpp"
#include "spharm/register.hpp"

namespace {
spharm::DistortionCosts costs_from(const pybind11::dict& d) {
  spharm::DistortionCosts c;
  c.adc_avg = d["adc_avg"].cast<double>();
  c.adc_worst = d["adc_worst"].cast<double>();
  c.ldc_avg = d["ldc_avg"].cast<double>();
  c.ldc_worst = d["ldc_worst"].cast<double>();
  c.flipped = d.contains("flipped") ? d["flipped"].cast<Eigen::Index>() : 0;
  return c;
}
}  // namespace

SPHARM_BIND(register) {
  namespace py = pybind11;
  m.def(
      "align_landmarks",
      [](const spharm::Points& A, const spharm::Points& B, bool scale) {
        const auto a = spharm::align_landmarks(A, B, scale);
        py::dict d;
        d["T"] = a.T;
        d["R"] = a.R;
        d["t"] = a.t;
        d["scale"] = a.scale;
        d["rms"] = a.rms;
        return d;
      },
      py::arg("A"), py::arg("B"), py::arg("scale") = true);
  m.def("pole_point", [](const spharm::Points& L) { return Eigen::Vector3d(spharm::pole_point(L)); },
        py::arg("L"));
  m.def("pole_objective", [](const Eigen::Vector3d& p, const spharm::Points& L) { return spharm::pole_objective(p, L); },
        py::arg("P"), py::arg("L"));
  m.def(
      "selection_order",
      [](const py::list& costs) {
        std::vector<spharm::DistortionCosts> cs;
        for (const auto& d : costs) cs.push_back(costs_from(d.cast<py::dict>()));
        std::vector<int> order(cs.size());
        for (size_t i = 0; i < order.size(); ++i) order[i] = int(i);
        std::stable_sort(order.begin(), order.end(),
                         [&](int a, int b) { return spharm::selection_better(cs[a], cs[b]); });
        return order;
      },
      py::arg("costs"), "indices of cost dicts, best first, by the selection rule of section 4.2.3");
  m.attr("REGISTER_METHODS") = spharm::bind::enum_names(spharm::kRegisterMethods);
  using O = spharm::RegisterOptions;
  // The options with the defaults of the C++ struct (Python declares none of its own).
  py::class_<O>(m, "RegisterOptions", "Options of register_landmarks (native/include/spharm/register.hpp)")
      .def(py::init<>())
      .def_property(
          "method", [](const O& o) { return spharm::to_string(o.method); },
          [](O& o, const std::string& s) { o.method = spharm::parse_register_method(s); })
      .def_property(
          "scheme", [](const O& o) { return spharm::to_string(o.scheme); },
          [](O& o, const std::string& s) { o.scheme = spharm::parse_stps_scheme(s); })
      .def_readwrite("top_k", &O::top_k)
      .def_readwrite("max_level", &O::max_level)
      .def_readwrite("search_faces", &O::search_faces)
      .def_readwrite("fold_free", &O::fold_free)
      .def_readwrite("max_steps", &O::max_steps)
      .def_readwrite("repair_faces", &O::repair_faces)
      .def_property(
          "spin", [](const O& o) { return spharm::spin_name(o.fit_spin); },
          [](O& o, const std::string& s) { o.fit_spin = spharm::parse_spin(s); });
  m.def(
      "register_landmarks",
      [](const spharm::Points& S, const spharm::Faces& F, const spharm::Points& P, const spharm::Points& Q,
         const O& o, const py::object& progress) {
        const spharm::Progress p = spharm::bind::progress_from(progress);
        spharm::RegisterResult r;
        {
          py::gil_scoped_release release;
          r = spharm::register_landmarks(S, F, P, Q, o, p);
        }
        py::dict d;
        d["sphere"] = r.sphere;
        d["rotation"] = r.rotation;
        d["template_rotation"] = r.template_rotation;
        d["landmark_error"] = r.landmark_error;
        d["steps"] = r.steps;
        d["candidates"] = r.candidates;
        d["levels"] = r.levels;
        d["search_faces"] = r.search_faces;
        d["folded"] = r.folded;
        d["repaired"] = r.repaired;
        d["area_sum"] = r.area_sum;
        d["certified"] = r.certified;
        d["fault"] = r.fault;
        d["fault_pairs"] = r.fault_pairs;
        return d;
      },
      py::arg("S"), py::arg("F"), py::arg("P"), py::arg("Q"), py::arg("options"), py::arg("progress"));
}
