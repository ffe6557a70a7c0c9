// The timing program of benchmarks/bench_rbd.py: pinocchio's own C++ (crba, nonLinearEffects,
// computeGeneralizedGravity, aba, as compiled in the libpinocchio wheel) and the C that CasADi
// generated from fjrm-cg's rigid-body model (rbd_gen.c), on the same inputs, in the same process.
//
// Usage: bench_rbd MODEL.bin INPUTS.txt ITERATIONS BATCHES
//   MODEL.bin   pinocchio's model, saved by the Python side (Model.saveToBinary): the same reduced
//               model the tests compare against, so both sides compute the same arm;
//   INPUTS.txt  one line per sample: q (n), dq (n), tau (n), in the model's joint order;
//   ITERATIONS  calls per timed batch (the samples cycled);
//   BATCHES     timed batches per kernel; the kernels run in turn in every batch, so that a slow
//               spell of the shared machine falls on all of them alike.
// Prints "agreement_<output>=<max normwise relative difference>" over the samples, then
// "median_ns_<kernel>=<ns per call>" (the median over batches) for every kernel.

#include <pinocchio/multibody.hpp>
#include <pinocchio/serialization.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <string>
#include <utility>
#include <vector>

extern "C" {
#include "rbd_gen.h"
}

namespace {

using Vec = Eigen::VectorXd;

// One CasADi-generated function with its work arrays (sizes from its _work function).
struct Generated {
  int (*fn)(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);
  std::vector<const casadi_real*> arg;
  std::vector<casadi_real*> res;
  std::vector<casadi_int> iw;
  std::vector<casadi_real> w;

  Generated(int (*f)(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int),
            int (*work)(casadi_int*, casadi_int*, casadi_int*, casadi_int*))
      : fn(f) {
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    arg.resize(sz_arg);
    res.resize(sz_res);
    iw.resize(sz_iw);
    w.resize(sz_w);
  }
  void call() { fn(arg.data(), res.data(), iw.data(), w.data(), 0); }
};

double rel(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  return (a - b).cwiseAbs().maxCoeff() / b.cwiseAbs().maxCoeff();
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  size_t k = v.size() / 2;
  return v.size() % 2 ? v[k] : 0.5 * (v[k - 1] + v[k]);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 5) {
    std::fprintf(stderr, "usage: %s MODEL.bin INPUTS.txt ITERATIONS BATCHES\n", argv[0]);
    return 2;
  }
  pinocchio::Model model;
  model.loadFromBinary(argv[1]);
  pinocchio::Data data(model);
  const long iterations = std::atol(argv[3]);
  const int batches = std::atoi(argv[4]);
  const int n = model.nv;

  std::vector<Vec> qs, dqs, taus;
  std::ifstream in(argv[2]);
  for (;;) {
    Vec q(n), dq(n), tau(n);
    for (int k = 0; k < n; ++k) in >> q[k];
    for (int k = 0; k < n; ++k) in >> dq[k];
    for (int k = 0; k < n; ++k) in >> tau[k];
    if (!in) break;
    qs.push_back(q);
    dqs.push_back(dq);
    taus.push_back(tau);
  }
  const size_t samples = qs.size();
  if (samples == 0 || model.nq != n) {
    std::fprintf(stderr, "no samples read, or a joint with nq != nv (not timed here)\n");
    return 2;
  }

  Eigen::MatrixXd M(n, n);
  Vec h(n), G(n), ddq(n);
  Generated mhg(rbd_mhg, rbd_mhg_work), mass(rbd_M, rbd_M_work), bias(rbd_h, rbd_h_work),
      grav(rbd_G, rbd_G_work), fd(rbd_fd, rbd_fd_work);
  mhg.res[0] = M.data();
  mhg.res[1] = h.data();
  mhg.res[2] = G.data();
  mass.res[0] = M.data();
  bias.res[0] = h.data();
  grav.res[0] = G.data();
  fd.res[0] = ddq.data();
  auto bind = [&](size_t s) {
    for (Generated* g : {&mhg, &mass, &bias, &grav}) {
      g->arg[0] = qs[s].data();
      g->arg[1] = dqs[s].data();
    }
    fd.arg[0] = qs[s].data();
    fd.arg[1] = dqs[s].data();
    fd.arg[2] = taus[s].data();
  };

  // the two sides on every sample: the same arm, to rounding
  double worst[4] = {0, 0, 0, 0};
  for (size_t s = 0; s < samples; ++s) {
    bind(s);
    mhg.call();
    fd.call();
    Eigen::MatrixXd Mp = pinocchio::crba(model, data, qs[s]);
    Mp.triangularView<Eigen::StrictlyLower>() = Mp.transpose().triangularView<Eigen::StrictlyLower>();
    worst[0] = std::max(worst[0], rel(M, Mp));
    worst[1] = std::max(worst[1], rel(h, pinocchio::nonLinearEffects(model, data, qs[s], dqs[s])));
    worst[2] = std::max(worst[2], rel(G, pinocchio::computeGeneralizedGravity(model, data, qs[s])));
    worst[3] = std::max(worst[3], rel(ddq, pinocchio::aba(model, data, qs[s], dqs[s], taus[s])));
  }
  std::printf("agreement_M=%.3e\nagreement_h=%.3e\nagreement_G=%.3e\nagreement_ddq=%.3e\n", worst[0], worst[1],
              worst[2], worst[3]);

  double sink = 0;  // every result feeds it, so that no call is optimised away
  std::vector<std::pair<std::string, std::function<void(size_t)>>> kernels = {
      {"ours_mhg", [&](size_t s) { bind(s); mhg.call(); sink += M(0, 0) + h[0] + G[0]; }},
      {"ours_M", [&](size_t s) { bind(s); mass.call(); sink += M(0, 0); }},
      {"ours_h", [&](size_t s) { bind(s); bias.call(); sink += h[0]; }},
      {"ours_G", [&](size_t s) { bind(s); grav.call(); sink += G[0]; }},
      {"ours_fd", [&](size_t s) { bind(s); fd.call(); sink += ddq[0]; }},
      {"pin_crba", [&](size_t s) { sink += pinocchio::crba(model, data, qs[s])(0, 0); }},
      {"pin_nle", [&](size_t s) { sink += pinocchio::nonLinearEffects(model, data, qs[s], dqs[s])[0]; }},
      {"pin_gravity", [&](size_t s) { sink += pinocchio::computeGeneralizedGravity(model, data, qs[s])[0]; }},
      {"pin_aba", [&](size_t s) { sink += pinocchio::aba(model, data, qs[s], dqs[s], taus[s])[0]; }},
  };
  std::vector<std::vector<double>> times(kernels.size());
  for (int b = 0; b < batches; ++b) {
    for (size_t k = 0; k < kernels.size(); ++k) {
      auto& run = kernels[k].second;
      auto t0 = std::chrono::steady_clock::now();
      for (long i = 0; i < iterations; ++i) run(static_cast<size_t>(i) % samples);
      auto t1 = std::chrono::steady_clock::now();
      times[k].push_back(std::chrono::duration<double, std::nano>(t1 - t0).count() / iterations);
    }
  }
  for (size_t k = 0; k < kernels.size(); ++k)
    std::printf("median_ns_%s=%.1f\n", kernels[k].first.c_str(), median(times[k]));
  std::fprintf(stderr, "sink=%g\n", sink);
  return std::isfinite(sink) ? 0 : 1;
}
