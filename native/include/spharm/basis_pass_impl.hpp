// Template bodies of basis_pass.hpp.
#pragma once
#include <algorithm>
#include <exception>

#ifdef _OPENMP
#include <omp.h>
#endif

namespace spharm {

namespace detail {

// Rows per block so that a block of `cols` doubles stays near 1 MB (L2), a multiple of 16
// (the recurrences' register group).
inline Eigen::Index block_rows_for(Eigen::Index cols) {
  const Eigen::Index r = (Eigen::Index(1) << 17) / std::max<Eigen::Index>(cols, 1);
  return std::clamp<Eigen::Index>(r / 16 * 16, 16, 1024);
}

// Runs gen(first_row, rows, buffer) then fn(thread, first_row, buffer) over blocks of rows
// [0, n) in parallel, with progress between groups of blocks on the calling thread.
template <class Gen, class Fn>
void for_each_block(Eigen::Index n, Eigen::Index cols, Gen&& gen, Fn&& fn,
                    const Progress& progress, double p0, double p1, Eigen::Index block_rows = 0) {
  if (block_rows <= 0) block_rows = block_rows_for(cols);
  const Eigen::Index n_blocks = (n + block_rows - 1) / block_rows;
  const int nt = num_threads();
  // Groups of blocks between progress calls: enough to keep every thread busy.
  const Eigen::Index group = progress ? std::max<Eigen::Index>(nt * 4, n_blocks / 50 + 1) : n_blocks;
  std::vector<Eigen::MatrixXd> buffers(nt);
  std::exception_ptr error;
  for (Eigen::Index g0 = 0; g0 < n_blocks; g0 += group) {
    const Eigen::Index g1 = std::min(n_blocks, g0 + group);
#pragma omp parallel for schedule(dynamic, 1) num_threads(nt)
    for (Eigen::Index b = g0; b < g1; ++b) {
      int tid = 0;
#ifdef _OPENMP
      tid = omp_get_thread_num();
#endif
      try {
        const Eigen::Index r0 = b * block_rows, rows = std::min(block_rows, n - r0);
        Eigen::MatrixXd& buf = buffers[tid];
        if (buf.rows() != rows || buf.cols() != cols) buf.resize(rows, cols);
        gen(r0, rows, buf);
        fn(tid, r0, static_cast<const Eigen::MatrixXd&>(buf));
      } catch (...) {
#pragma omp critical(spharm_pass_error)
        if (!error) error = std::current_exception();
      }
    }
    if (error) std::rethrow_exception(error);
    report(progress, p0 + (p1 - p0) * double(g1) / double(std::max<Eigen::Index>(n_blocks, 1)));
  }
}

}  // namespace detail

template <class M>
M& reduce(std::vector<M>& parts) {
  for (size_t t = 1; t < parts.size(); ++t) {
    parts[0] += parts[t];
    parts[t] = M();
  }
  return parts[0];
}

template <class Fn>
void for_each_basis_block(const SpherePoints& pts, const LegendreTable& table, int l_begin,
                          int l_end, Fn&& fn, const Progress& progress, double p0, double p1,
                          Eigen::Index block_rows) {
  const Eigen::Index cols = num_coeffs(l_end) - Eigen::Index(l_begin) * l_begin;
  detail::for_each_block(
      pts.size(), cols,
      [&](Eigen::Index r0, Eigen::Index rows, Eigen::MatrixXd& buf) {
        real_basis_block(table, pts.z.data() + r0, pts.sint.data() + r0, pts.cphi.data() + r0,
                         pts.sphi.data() + r0,
                         rows, buf.data(), rows, l_begin, l_end);
      },
      fn, progress, p0, p1, block_rows);
}

}  // namespace spharm
