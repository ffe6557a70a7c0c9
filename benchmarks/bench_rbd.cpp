// The timing program of benchmarks/bench_rbd.py: pinocchio's own C++ (crba, nonLinearEffects,
// computeGeneralizedGravity, aba, as compiled in the libpinocchio wheel) and the C that CasADi
// generated from fjrm-cg's rigid-body model (rbd_gen.c), on the same inputs, in the same process;
// built with -DFJRM_WITH_CKD, also the C that the same generator made of casadi_kin_dyn's SX
// (pinocchio's algorithms as CasADi expressions: ckd_gen.c, benchmarks/rbd_peer_casadi_kin_dyn.py).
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
#ifdef FJRM_WITH_CKD
#include "ckd_gen.h"
#endif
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

  // one side's five generated functions (M, h and G together, each alone, forward dynamics)
  // with their outputs, fed the sample s by bind
  Eigen::MatrixXd M(n, n);
  Vec h(n), G(n), ddq(n);
  double sink = 0;  // every result feeds it, so that no call is optimised away
  std::vector<std::pair<std::string, std::function<void(size_t)>>> kernels;
  struct Side {
    std::string name;
    Generated mhg, mass, bias, grav, fd;
  };
  std::vector<Side> sides = {
      {"ours", {rbd_mhg, rbd_mhg_work}, {rbd_M, rbd_M_work}, {rbd_h, rbd_h_work}, {rbd_G, rbd_G_work},
       {rbd_fd, rbd_fd_work}},
#ifdef FJRM_WITH_CKD
      {"ckd", {ckd_mhg, ckd_mhg_work}, {ckd_M, ckd_M_work}, {ckd_h, ckd_h_work}, {ckd_G, ckd_G_work},
       {ckd_fd, ckd_fd_work}},
#endif
  };
  for (Side& side : sides) {
    side.mhg.res[0] = M.data();
    side.mhg.res[1] = h.data();
    side.mhg.res[2] = G.data();
    side.mass.res[0] = M.data();
    side.bias.res[0] = h.data();
    side.grav.res[0] = G.data();
    side.fd.res[0] = ddq.data();
  }
  auto bind = [&](Side& side, size_t s) {
    for (Generated* g : {&side.mhg, &side.mass, &side.bias, &side.grav}) {
      g->arg[0] = qs[s].data();
      g->arg[1] = dqs[s].data();
    }
    side.fd.arg[0] = qs[s].data();
    side.fd.arg[1] = dqs[s].data();
    side.fd.arg[2] = taus[s].data();
  };

  // each generated side against pinocchio's C++ on every sample: the same arm, to rounding
  for (Side& side : sides) {
    double worst[4] = {0, 0, 0, 0};
    for (size_t s = 0; s < samples; ++s) {
      bind(side, s);
      side.mhg.call();
      side.fd.call();
      Eigen::MatrixXd Mp = pinocchio::crba(model, data, qs[s]);
      Mp.triangularView<Eigen::StrictlyLower>() = Mp.transpose().triangularView<Eigen::StrictlyLower>();
      worst[0] = std::max(worst[0], rel(M, Mp));
      worst[1] = std::max(worst[1], rel(h, pinocchio::nonLinearEffects(model, data, qs[s], dqs[s])));
      worst[2] = std::max(worst[2], rel(G, pinocchio::computeGeneralizedGravity(model, data, qs[s])));
      worst[3] = std::max(worst[3], rel(ddq, pinocchio::aba(model, data, qs[s], dqs[s], taus[s])));
    }
    const char* p = side.name == "ours" ? "" : "ckd_";   // ours keep the record's earlier keys
    std::printf("agreement_%sM=%.3e\nagreement_%sh=%.3e\nagreement_%sG=%.3e\nagreement_%sddq=%.3e\n", p, worst[0], p,
                worst[1], p, worst[2], p, worst[3]);
    Side* sp = &side;
    kernels.push_back({side.name + "_mhg", [&, sp](size_t s) { bind(*sp, s); sp->mhg.call(); sink += M(0, 0) + h[0] + G[0]; }});
    kernels.push_back({side.name + "_M", [&, sp](size_t s) { bind(*sp, s); sp->mass.call(); sink += M(0, 0); }});
    kernels.push_back({side.name + "_h", [&, sp](size_t s) { bind(*sp, s); sp->bias.call(); sink += h[0]; }});
    kernels.push_back({side.name + "_G", [&, sp](size_t s) { bind(*sp, s); sp->grav.call(); sink += G[0]; }});
    kernels.push_back({side.name + "_fd", [&, sp](size_t s) { bind(*sp, s); sp->fd.call(); sink += ddq[0]; }});
  }
  std::vector<std::pair<std::string, std::function<void(size_t)>>> peers = {
      {"pin_crba", [&](size_t s) { sink += pinocchio::crba(model, data, qs[s])(0, 0); }},
      {"pin_nle", [&](size_t s) { sink += pinocchio::nonLinearEffects(model, data, qs[s], dqs[s])[0]; }},
      {"pin_gravity", [&](size_t s) { sink += pinocchio::computeGeneralizedGravity(model, data, qs[s])[0]; }},
      {"pin_aba", [&](size_t s) { sink += pinocchio::aba(model, data, qs[s], dqs[s], taus[s])[0]; }},
  };
  kernels.insert(kernels.end(), peers.begin(), peers.end());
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
