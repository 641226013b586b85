// auto's cost model (expand.cpp, lsf_cost_in_passes): single-thread CPU seconds of lsf's stages and
// of one CG pass on N random points at degree L.
//   g++ -O3 -march=native -fopenmp -std=c++17 -Inative/include -I/usr/include/eigen3 \
//       bench/bench_expand_cost.cpp build/libspharm_core.a -llapack -lblas -lcholmod -o /tmp/cost
//   OMP_NUM_THREADS=1 /tmp/cost 134000 85
#include <ctime>
#include <cstdio>
#include <random>
#include "spharm/basis_pass.hpp"
#include "spharm/gram.hpp"
using namespace spharm;
static double cpu() { timespec t; clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t); return t.tv_sec + 1e-9 * t.tv_nsec; }
int main(int argc, char** argv) {
  const int N = atoi(argv[1]), L = atoi(argv[2]);
  std::mt19937 g(1); std::normal_distribution<double> d;
  MatrixX3d S(N, 3);
  for (int i = 0; i < N; ++i) { Eigen::RowVector3d v(d(g), d(g), d(g)); S.row(i) = v.normalized(); }
  MatrixX3d V = S; V.col(0) *= 2;
  const SpherePoints pts(S);
  const LegendreTable t(L), t2(2 * L);
  double c0 = cpu();
  Packed b = analyse(pts, t, V);
  const double pass_an = cpu() - c0; c0 = cpu();
  Packed p = normal_apply(pts, t, b);
  const double pass = cpu() - c0; c0 = cpu();
  Packed bx;
  auto mom = moments(pts, t2, V, L, bx);
  const double mo = cpu() - c0; c0 = cpu();
  Eigen::MatrixXd G = gram_matrix(pts, L);  // includes a moments pass without X
  const double gm = cpu() - c0; c0 = cpu();
  auto mom2 = moments(pts, t2);
  const double mo2 = cpu() - c0; c0 = cpu();
  auto x = solve_least_squares(G, to_gram_order(bx, L), V.colwise().squaredNorm().transpose().array(), L, 1e-11);
  const double so = cpu() - c0;
  const double K = double(num_coeffs(L)), P2 = double(num_packed(2 * L));
  std::printf("N %d L %d: analyse %.3f normal_apply %.3f (per N K %.3g) | moments+BtV %.3f (per N P2L %.3g) moments %.3f | gram(no moments) %.3f (per (2L+1)K^2 %.3g) | solve %.3f its %d (per K^3 %.3g)\n",
    N, L, pass_an, pass, pass / (N * K), mo, mo / (N * P2), mo2, gm - mo2, (gm - mo2) / ((2 * L + 1) * K * K), so, x.solve.iterations, so / (K * K * K));
  return int(p(0,0) * 0 + mom(0,0) * 0 + mom2(0,0) * 0);
}
