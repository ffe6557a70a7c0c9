"""Benchmark: the sampled loop as python-control nlsys against the compiled loop, and a
Monte Carlo sweep on a local Dask cluster against the default process pool, in one run.

Usage::

    python benchmarks/bench_executors.py [--n 400] [--T 10] [--nlsys-T 0.2] [--record]

Prints the wall time of each and the ratios (docs/study.md "python-control and executors").  No
target: both are interoperability paths, the numbers say what they cost.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import control  # noqa: E402
import numpy as np  # noqa: E402

from fjrm_cg import build_controller  # noqa: E402
from fjrm_cg.run.interop import closed_loop_nlsys  # noqa: E402
from fjrm_cg.run.sampled import SampledDataSimulator  # noqa: E402
from fjrm_cg.studies.sweep import run_sweep  # noqa: E402
from symbolic import ScenarioParams  # noqa: E402

from benchmarks.record import Recorder, add_record_option  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=400, help="sweep samples")
    parser.add_argument("--T", type=float, default=10.0, help="sweep horizon [s]")
    parser.add_argument("--nlsys-T", type=float, default=0.2, help="horizon of the nlsys comparison [s]")
    add_record_option(parser)
    args = parser.parse_args()
    rec = Recorder("executors", record=args.record)
    with tempfile.TemporaryDirectory() as cache:
        sc = ScenarioParams.section4(T=args.nlsys_T)
        c = build_controller("dnismco", sc)
        Ts = 1e-4
        sim = SampledDataSimulator(sc, c, Ts, cache_dir=cache)
        t0 = time.perf_counter()
        sim.run()
        compiled = time.perf_counter() - t0
        loop, x0 = closed_loop_nlsys(c, sc, Ts)
        t0 = time.perf_counter()
        control.input_output_response(loop, np.arange(int(round(sc.T / Ts)) + 1) * Ts, 0, x0)
        nlsys = time.perf_counter() - t0
        print(f"sampled loop, {sc.T:g} s at Ts = {Ts:g} s: python-control nlsys {nlsys:.3f} s, compiled loop "
              f"{compiled:.4f} s, ratio {nlsys / compiled:.0f}x")

        import distributed
        run_sweep(["dnismco"], 1, 0, T=0.01, cache_dir=cache)      # compile once, outside the timings
        t0 = time.perf_counter()
        rows = run_sweep(["dnismco"], args.n, 1, T=args.T, cache_dir=cache)
        pool = time.perf_counter() - t0
        with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                      dashboard_address=None, silence_logs=50) as cluster, \
                distributed.Client(cluster) as client:
            t0 = time.perf_counter()
            rows_d = run_sweep(["dnismco"], args.n, 1, T=args.T, cache_dir=cache, executor=client.get_executor())
            dask = time.perf_counter() - t0
        same = rows == rows_d
        rec.emit({"nlsys_T": sc.T, "Ts": Ts, "nlsys_s": nlsys, "compiled_loop_s": compiled,
                  "nlsys_ratio": nlsys / compiled, "sweep_n": args.n, "sweep_T": args.T, "pool_s": pool,
                  "dask_s": dask, "identical": same})
        rec.close()
        print(f"sweep --controller dnismco --n {args.n} --T {args.T:g}: default pool {pool:.1f} s "
              f"({args.n / pool:.1f} runs/s), local Dask cluster (2 workers) {dask:.1f} s ({args.n / dask:.1f} runs/s), "
              f"ratio {dask / pool:.2f}; results identical: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
