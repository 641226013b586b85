// Thread count of the core's OpenMP regions, for the Blender add-on's preference: set from
// the thread that then runs the work (an OpenMP setting belongs to the calling thread).
#include "common.hpp"
#include "spharm/basis_pass.hpp"

#ifdef _OPENMP
#include <omp.h>
#endif

SPHARM_BIND(threads) {
  m.def("set_num_threads", [](int n) {
#ifdef _OPENMP
    if (n > 0) omp_set_num_threads(n);
#else
    (void)n;
#endif
    return spharm::num_threads();
  }, pybind11::arg("n"), "Use n OpenMP threads from the calling thread on (n <= 0: unchanged); returns the count");
}
