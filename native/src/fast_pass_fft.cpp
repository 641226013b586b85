// ducc0's FFT templates, instantiated for the two types its transforms use (its own
// fft_inst*.cc build long double as well, which the fast pass never needs).
#ifdef SPHARM_HAVE_DUCC0
#include "ducc0/fft/fftnd_impl.h"

namespace DUCC0_NAMESPACE {
namespace detail_fft {
#define T float
#include "ducc0/fft/fft_inst_inc.h"
#undef T
#define T double
#include "ducc0/fft/fft_inst_inc.h"
#undef T
}  // namespace detail_fft
}  // namespace DUCC0_NAMESPACE
#endif
