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
  m.def(
      "register_landmarks",
      [](const spharm::Faces& F, const spharm::Points& S, const spharm::Points& P, const spharm::Points& Q,
         const std::string& method, const std::string& scheme, int top_k, int max_level, int search_faces,
         bool fold_free, int max_steps, int repair_faces, bool fit_spin, const py::object& progress) {
        spharm::RegisterOptions o;
        o.method = spharm::parse_register_method(method);
        o.scheme = spharm::parse_stps_scheme(scheme);
        o.top_k = top_k;
        o.max_level = max_level;
        o.search_faces = search_faces;
        o.fold_free = fold_free;
        o.max_steps = max_steps;
        o.repair_faces = repair_faces;
        o.fit_spin = fit_spin;
        const spharm::Progress p = spharm::bind::progress_from(progress);
        spharm::RegisterResult r;
        {
          py::gil_scoped_release release;
          r = spharm::register_landmarks(F, S, P, Q, o, p);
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
        return d;
      },
      py::arg("F"), py::arg("S"), py::arg("P"), py::arg("Q"), py::arg("method"), py::arg("scheme"),
      py::arg("top_k"), py::arg("max_level"), py::arg("search_faces"), py::arg("fold_free"),
      py::arg("max_steps"), py::arg("repair_faces"), py::arg("fit_spin"), py::arg("progress"));
}
