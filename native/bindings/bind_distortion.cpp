#include "common.hpp"
#include "spharm/distortion.hpp"

SPHARM_BIND(distortion) {
  namespace py = pybind11;
  m.def(
      "distortion_costs",
      [](const spharm::Faces& F, const spharm::Points& before, const spharm::Points& after,
         bool after_is_sphere) {
        const auto c = spharm::distortion_costs(F, before, after, after_is_sphere);
        py::dict d;
        d["adc_avg"] = c.adc_avg;
        d["adc_worst"] = c.adc_worst;
        d["ldc_avg"] = c.ldc_avg;
        d["ldc_worst"] = c.ldc_worst;
        d["flipped"] = c.flipped;
        d["degenerate"] = c.degenerate;
        return d;
      },
      py::arg("F"), py::arg("before"), py::arg("after"), py::arg("after_is_sphere") = true);
}
