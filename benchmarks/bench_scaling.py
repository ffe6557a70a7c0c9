"""Benchmark: what an n-link arm costs, for n = 2, 3, 4, 6 (and 8 with --links).

Usage::

    python benchmarks/bench_scaling.py [--links 2 3 4 6] [--figure docs/figures/scaling.png] [--record]

For each n (the examples' arm: lengths 1, 0.8, 0.6, ..., Section 4 gains on every joint):
the SX instruction counts of the closed-loop RK4 step and of the C controller step,
generation + gcc seconds of the compiled simulator, its steps per second on a 1 s run, and
the C step's median nanoseconds (runtime parameters, -O3).  Then the growth exponent of each
against n (least squares on log-log) and a log-log figure.  Peer: the n^3 of the mass-matrix
solve.  One JSON line per n and one for the fit, so the README table is regenerated, not
typed (docs/performance.md "Scaling with the number of links").
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from codegen import OPT_FLAGS, STRICT_FLAGS  # noqa: E402
from codegen.harness import latency_harness_source  # noqa: E402
from fjrm_cg import Simulator, build_controller  # noqa: E402
from fjrm_cg.studies.cmodule import controller_module_spec, generate_controller_module  # noqa: E402
from fjrm_cg.report.plotting import pyplot  # noqa: E402
from symbolic import (DisturbanceParams, DnismcoGains, InitialState, PlantParams, ReferenceParams,  # noqa: E402
                      ScenarioParams, build_closed_loop, build_disturbance, build_plant, build_rk4_step)
from symbolic.closed_loop import closed_loop_symbols  # noqa: E402

import casadi as ca  # noqa: E402

from benchmarks.record import Recorder, add_record_option  # noqa: E402

_LENGTHS = (1.0, 0.8, 0.6, 0.5, 0.4, 0.3, 0.25, 0.2, 0.15, 0.1)
_MASSES = (0.5, 1.5, 1.0, 0.8, 0.6, 0.4, 0.3, 0.2, 0.15, 0.1)


def arm(n: int, T: float) -> ScenarioParams:
    nom = PlantParams(lengths=_LENGTHS[:n], masses=_MASSES[:n], link_inertias=(5.0,) * n, stiffness=(400.0,) * n,
                      motor_inertias=(1.0,) * n)
    return ScenarioParams(name=f"{n}-link", nominal=nom, actual=nom.scaled(mass_factor=1.2, inertia_factor=1.2),
                          reference=ReferenceParams.section4(n), disturbance=DisturbanceParams.section4(n),
                          initial=InitialState.section4(n), gains=DnismcoGains.section4(n), T=T)


def measure(n: int, work: Path, iterations: int) -> dict:
    sc = arm(n, 1.0)
    c = build_controller("dnismco", sc)
    t, x, y, xi = closed_loop_symbols(c)
    monitor = ca.Function("m", [t, x], [ca.vertcat(y[:n])])
    rk4 = build_rk4_step(build_closed_loop(build_plant(sc.actual), c, build_disturbance(sc.disturbance)), sc.dt,
                         monitor)
    step = c.step_function()
    started = time.perf_counter()
    sim = Simulator(sc, c, cache_dir=work / "cache")
    compile_s = time.perf_counter() - started
    m = sim.run().metrics
    src = generate_controller_module(c, sc, work / f"c{n}")
    spec = controller_module_spec(c, sc)
    harness = src / "latency.c"
    harness.write_text(latency_harness_source(spec, sc.initial.vector, iterations=iterations, batches=15))
    exe = src / "latency"
    subprocess.run(["gcc", *STRICT_FLAGS, *OPT_FLAGS, "-I", str(src), str(harness), str(src / "fjrm_dnismco.c"),
                    str(src / "fjrm_dnismco_kernels.c"), "-o", str(exe), "-lm"], check=True)
    out = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout
    return {"n": n, "rk4_step_instructions": int(rk4.n_instructions()), "c_step_instructions": int(step.n_instructions()),
            "controller_state": c.nx, "simulator_compile_s": compile_s, "steps_per_s": m.steps / m.wall_s,
            "c_step_ns": float(out.split("median_ns_per_step=")[1].split()[0])}


_METRICS = (("rk4_step_instructions", "RK4 step, SX instructions"), ("c_step_instructions", "C step, SX instructions"),
            ("simulator_compile_s", "simulator generation + gcc [s]"), ("steps_per_s", "simulator steps/s"),
            ("c_step_ns", "C step [ns]"))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--links", type=int, nargs="+", default=[2, 3, 4, 6])
    parser.add_argument("--iterations", type=int, default=20_000, help="C steps per latency batch")
    parser.add_argument("--figure", type=Path, default=None, help="write the log-log figure here (PNG)")
    add_record_option(parser)
    args = parser.parse_args()
    rec = Recorder("scaling", record=args.record)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.links:
            row = measure(n, Path(tmp), args.iterations)
            rows.append(row)
            rec.emit(row)
    ns = np.array([r["n"] for r in rows], dtype=float)
    fit = {k: float(np.polyfit(np.log(ns), np.log([r[k] for r in rows]), 1)[0]) for k, _ in _METRICS}
    rec.emit({"growth_exponent": fit})
    print("| n | RK4 step instr. | C step instr. | controller state | sim. gen+gcc [s] | sim. steps/s | C step [ns] |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        print(f"| {r['n']} | {r['rk4_step_instructions']:,} | {r['c_step_instructions']:,} | {r['controller_state']} | "
              f"{r['simulator_compile_s']:.1f} | {r['steps_per_s']:,.0f} | {r['c_step_ns']:.0f} |")
    print("| growth exponent | " + " | ".join(f"{fit[k]:.2f}" for k in ("rk4_step_instructions", "c_step_instructions"))
          + " | - | " + " | ".join(f"{fit[k]:.2f}" for k in ("simulator_compile_s", "steps_per_s", "c_step_ns")) + " |")
    if args.figure is not None:
        plt = pyplot()
        fig, ax = plt.subplots(figsize=(7.5, 4.5))
        for k, label in _METRICS:
            v = np.array([r[k] for r in rows], dtype=float)
            ax.loglog(ns, v / v[0], "o-", label=f"{label} (exponent {fit[k]:.2f})")
        ax.loglog(ns, (ns / ns[0]) ** 3, "k--", lw=0.8, label="n^3 (mass-matrix solve)")
        ax.set_xlabel("number of links n")
        ax.set_ylabel("relative to n = %d" % int(ns[0]))
        ax.set_title("Cost against the number of links (python benchmarks/bench_scaling.py)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        args.figure.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.figure, dpi=120)
    rec.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
