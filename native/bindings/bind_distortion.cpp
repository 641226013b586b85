#include "common.hpp"
#include "spharm/distortion.hpp"

SPHARM_BIND(distortion) {
  namespace py = pybind11;
  m.def(
      "distortion_costs",
      [](const spharm::Points& before, const spharm::Points& after, const spharm::Faces& F,
         bool after_is_sphere) {
        const auto c = spharm::distortion_costs(before, after, F, after_is_sphere);
        py::dict d;
        d["adc_avg"] = c.adc_avg;
        d["adc_worst"] = c.adc_worst;
        d["ldc_avg"] = c.ldc_avg;
        d["ldc_worst"] = c.ldc_worst;
        d["flipped"] = c.flipped;
        d["degenerate"] = c.degenerate;
        return d;
      },
      py::arg("before"), py::arg("after"), py::arg("F"), py::arg("after_is_sphere") = true);
}
