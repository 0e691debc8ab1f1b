// spine bench rbd's baseline: pinocchio's RNEA, CRBA and ABA in ns per call, on the URDF
// given, at fixed pseudo-random states (the same sequence for every algorithm), best of
// REPS repetitions of ITERS calls. Built by `spine bench rbd` with g++ -O3 against the
// headers and libraries of PyPI's `pin` wheel (no -march=native: the wheel's libraries
// crash with it). Prints one JSON object.
#include <pinocchio/parsers/urdf.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <vector>

using namespace pinocchio;

template <class F> static double best_ns(int reps, int iters, F&& f) {
  double best = 1e300;
  for (int r = 0; r < reps; ++r) {
    auto t0 = std::chrono::steady_clock::now();
    for (int i = 0; i < iters; ++i) f(i);
    auto t1 = std::chrono::steady_clock::now();
    double ns = std::chrono::duration<double, std::nano>(t1 - t0).count() / iters;
    if (ns < best) best = ns;
  }
  return best;
}

int main(int argc, char** argv) {
  if (argc < 4) {
    std::fprintf(stderr, "usage: %s URDF ITERS REPS\n", argv[0]);
    return 2;
  }
  Model model;
  pinocchio::urdf::buildModel(argv[1], model);
  Data data(model);
  const int iters = std::atoi(argv[2]), reps = std::atoi(argv[3]);
  const int states = 64;
  std::vector<Eigen::VectorXd> q(states), v(states), a(states);
  srand(12345);
  for (int s = 0; s < states; ++s) {
    q[s] = randomConfiguration(model, -Eigen::VectorXd::Ones(model.nq) * 3.0,
                               Eigen::VectorXd::Ones(model.nq) * 3.0);
    v[s] = Eigen::VectorXd::Random(model.nv);
    a[s] = Eigen::VectorXd::Random(model.nv);
  }
  double sink = 0;
  double rnea_ns = best_ns(reps, iters, [&](int i) {
    int s = i & (states - 1);
    sink += rnea(model, data, q[s], v[s], a[s])[0];
  });
  double crba_ns = best_ns(reps, iters, [&](int i) {
    int s = i & (states - 1);
    sink += crba(model, data, q[s])(0, 0);
  });
  double aba_ns = best_ns(reps, iters, [&](int i) {
    int s = i & (states - 1);
    sink += aba(model, data, q[s], v[s], a[s])[0];
  });
  std::printf("{\"nv\": %d, \"rnea_ns\": %.2f, \"crba_ns\": %.2f, \"aba_ns\": %.2f, \"sink\": %g}\n",
              (int)model.nv, rnea_ns, crba_ns, aba_ns, sink);
  return 0;
}
