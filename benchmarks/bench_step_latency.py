"""Benchmark: latency of one controller step, generated C vs CasADi from Python vs numpy.

Usage::

    python benchmarks/bench_step_latency.py [--iterations 200000] [--batches 31]

In one run: the generated C step (runtime parameters and baked, -O3) timed by a C harness
(median over batches of many iterations), the CasADi step Function called from Python, and
the numpy oracle's sampled step.  Target (README "Speed"): at most 0.5 us per step for the 2-link
DNISMCO at -O3.  Exit status 1 when the target is missed.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from codegen import OPT_FLAGS, STRICT_FLAGS  # noqa: E402
from codegen.harness import latency_harness_source  # noqa: E402
from fjrm_cg import build_controller  # noqa: E402
from fjrm_cg.cmodule import controller_module_spec, generate_controller_module  # noqa: E402
from fjrm_cg.sampled import controller_params  # noqa: E402
from symbolic import ScenarioParams  # noqa: E402
from verification.numpy_oracle import FamilyOracle  # noqa: E402

TARGET_NS = 500.0


def c_latency(baked: bool, work: Path, iterations: int, batches: int) -> float:
    sc = ScenarioParams.section4()
    controller = build_controller("dnismco", sc)
    src = generate_controller_module(controller, sc, work / ("baked" if baked else "runtime"), baked=baked)
    spec = controller_module_spec(controller, sc, baked=baked)
    harness = src / "latency.c"
    harness.write_text(latency_harness_source(spec, sc.initial.vector, iterations=iterations, batches=batches))
    exe = src / "latency"
    subprocess.run(["gcc", *STRICT_FLAGS, *OPT_FLAGS, "-I", str(src), str(harness), str(src / "fjrm_dnismco.c"),
                    str(src / "fjrm_dnismco_kernels.c"), "-o", str(exe), "-lm"], check=True)
    out = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout
    return float(out.split("median_ns_per_step=")[1].split()[0])


def python_latency(fn, calls: int, batches: int) -> float:
    times = []
    for _ in range(batches):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        times.append((time.perf_counter() - t0) / calls * 1e9)
    return statistics.median(times)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=200_000)
    parser.add_argument("--batches", type=int, default=31)
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        c_runtime = c_latency(False, Path(tmp), args.iterations, args.batches)
        c_baked = c_latency(True, Path(tmp), args.iterations, args.batches)

    sc = ScenarioParams.section4()
    controller = build_controller("dnismco", sc)
    f = controller.step_function()
    y = np.array(sc.initial.vector)
    p = controller_params(controller, 1e-4)
    xs = np.asarray(controller.parametric.init_sampled(0.0, y, p)).ravel()
    casadi_ns = python_latency(lambda: f(0.0, y, xs, p), 2000, 9)
    oracle = FamilyOracle(nominal=sc.nominal, gains=sc.gains, ref=sc.reference)
    numpy_ns = python_latency(lambda: oracle.sampled_step(0.0, y, xs, 1e-4), 300, 9)

    print("2-link DNISMCO, one controller step (torque + next internal state), median:")
    print(f"  generated C, runtime parameters, -O3: {c_runtime:10.1f} ns")
    print(f"  generated C, baked parameters,   -O3: {c_baked:10.1f} ns")
    print(f"  CasADi Function called from Python : {casadi_ns:10.1f} ns  ({casadi_ns / c_runtime:,.0f}x the C step)")
    print(f"  numpy oracle (Python)              : {numpy_ns:10.1f} ns  ({numpy_ns / c_runtime:,.0f}x the C step)")
    ok = c_runtime <= TARGET_NS
    print(f"target <= {TARGET_NS:g} ns (runtime parameters): {'met' if ok else 'MISSED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
