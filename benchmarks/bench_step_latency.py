"""Benchmark: latency of one controller step, generated C vs CasADi from Python vs numpy.

Usage::

    python benchmarks/bench_step_latency.py [--iterations 200000] [--batches 15] [--rounds 5] [--record]

In one run: the SX operation counts of the step before and after the prepare split and of
the RBF basis by the direct formula and by the shared-centre recurrence; the generated C step
(runtime parameters checked every call, step_prepared, and baked; -O3) timed by C harnesses
run in turn (median over batches of many iterations, then over rounds), the CasADi step
Function called from Python, and the numpy oracle's sampled step.  Goals (issue 10,
docs/performance.md "Speed"): step_prepared at most 250 ns and baked at most 200 ns.  Prints a
JSON line (``--record`` keeps it for ``benchmarks/tables.py``); exit status 1 when a goal is
missed.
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

import casadi as ca  # noqa: E402
import numpy as np  # noqa: E402

from codegen import OPT_FLAGS, STRICT_FLAGS  # noqa: E402
from codegen.harness import latency_harness_source  # noqa: E402
from codegen.hoist import count_operations, split_parametric  # noqa: E402
from fjrm_cg import build_controller  # noqa: E402
from fjrm_cg.studies.cmodule import controller_module_spec, generate_controller_module  # noqa: E402
from fjrm_cg.run.sampled import controller_params  # noqa: E402
from symbolic import ScenarioParams  # noqa: E402
from symbolic import blocks as B  # noqa: E402
from verification.numpy_oracle import FamilyOracle  # noqa: E402

from benchmarks.record import Recorder, add_record_option  # noqa: E402

#: Goals of issue 10 (docs/performance.md "One controller step"), set as 250 ns for the prepared
#: runtime-parameter step and 200 ns for the baked one on the Intel Xeon of the 2026-12-15 record,
#: where the same step as a CasADi Function called from Python took 48,478 ns.  The CPU changes
#: between sessions, so the goals are those ratios to that peer, measured in the same run: the C
#: step at least 48,478 / 250 = 194 and 48,478 / 200 = 242 times as fast.
RUNTIME_GOAL_RATIO = 194.0
BAKED_GOAL_RATIO = 242.0


#: What the lines of step_prepared that check its block contain (issue 24 item 4): one in the
#: ``CHECK_EVERY_INPUT`` branch, one in the default branch (issue 35 item 1). The peer program
#: ``prepared-unchecked`` leaves both out: the check's cost is the difference of the two, in one run.
PREP_CHECK = "!prep_tag_ok(prep)"
PREP_CHECK_LINES = 2


def c_harness(mode: str, work: Path, iterations: int, batches: int) -> Path:
    """Build the timing program of one C step: ``mode`` is ``step`` (runtime p, checked every
    call), ``prepared`` (step_prepared on a block prepared once), ``prepared-unchecked`` (the
    same with the block's check removed: a measuring device, never a module) or ``baked``."""
    sc = ScenarioParams.section4()
    controller = build_controller("dnismco", sc)
    baked = mode == "baked"
    src = generate_controller_module(controller, sc, work / mode, baked=baked)
    spec = controller_module_spec(controller, sc, baked=baked)
    if mode == "prepared-unchecked":
        source = src / "fjrm_dnismco.c"
        lines = source.read_text().splitlines(True)
        kept = [ln for ln in lines if PREP_CHECK not in ln]
        if len(lines) - len(kept) != PREP_CHECK_LINES:
            raise RuntimeError(f"expected {PREP_CHECK_LINES} lines with {PREP_CHECK!r} in {source}")
        source.write_text("".join(kept))
    harness = src / "latency.c"
    harness.write_text(latency_harness_source(spec, sc.initial.vector, iterations=iterations, batches=batches,
                                              prepared=mode.startswith("prepared")))
    exe = src / "latency"
    # the unchecked peer no longer calls prep_tag_ok: unused there, and only there
    quiet = ("-Wno-unused-function",) if mode == "prepared-unchecked" else ()
    subprocess.run(["gcc", *STRICT_FLAGS, *quiet, *OPT_FLAGS, "-I", str(src), str(harness), str(src / "fjrm_dnismco.c"),
                    str(src / "fjrm_dnismco_kernels.c"), "-o", str(exe), "-lm"], check=True)
    return exe


def c_latencies(work: Path, iterations: int, batches: int, rounds: int) -> dict[str, float]:
    """Median ns per step of each mode: the programs run in turn, ``rounds`` times, so that
    a slow spell of this shared machine falls on every mode alike; the median over rounds."""
    exes = {mode: c_harness(mode, work, iterations, batches)
            for mode in ("step", "prepared", "prepared-unchecked", "baked")}
    runs: dict[str, list[float]] = {mode: [] for mode in exes}
    for _ in range(rounds):
        for mode, exe in exes.items():
            out = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout
            runs[mode].append(float(out.split("median_ns_per_step=")[1].split()[0]))
    return {mode: statistics.median(v) for mode, v in runs.items()}


def op_counts(controller, scenario) -> list[tuple[str, dict[str, int]]]:
    """SX operation counts: the whole step (p as input), the prepare/step split, and one RBF
    basis of the C network (4 inputs, 11 nodes) by the direct formula (7)-(9) and by the
    shared-centre recurrence."""
    spec = controller_module_spec(controller, scenario)
    prepare, stepp = spec.prepared
    ops = (ca.OP_EXP, ca.OP_EXPM1, ca.OP_DIV)
    g = scenario.gains
    z, b = ca.SX.sym("z", 2 * scenario.n), ca.SX.sym("b")
    mu = B.rbf_nodes(g.nodes, g.centre_span)
    direct = ca.Function("direct", [z, b], [B.rbf_basis(z, np.tile(mu, (2 * scenario.n, 1)), b)])
    shared = ca.Function("shared", [z, b], [B.rbf_basis_shared(z, mu, b)])
    _, shared_fast = split_parametric(shared, "i1", prepare_name="bp", fast_name="bf")
    return [("step, p as input (before the split)", count_operations(controller.step_function(), *ops)),
            ("prepare (once per parameter change)", count_operations(prepare, *ops)),
            ("step on the prepared block (after)", count_operations(stepp, *ops)),
            ("RBF basis, direct formula (7)-(9)", count_operations(direct, *ops)),
            ("RBF basis, shared-centre recurrence, per step", count_operations(shared_fast, *ops))]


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
    parser.add_argument("--batches", type=int, default=15)
    parser.add_argument("--rounds", type=int, default=5, help="the four C programs run in turn this many times")
    add_record_option(parser)
    args = parser.parse_args()
    rec = Recorder("step_latency", record=args.record)

    with tempfile.TemporaryDirectory() as tmp:
        c_ns = c_latencies(Path(tmp), args.iterations, args.batches, args.rounds)

    sc = ScenarioParams.section4()
    controller = build_controller("dnismco", sc)
    f = controller.step_function()
    y = np.array(sc.initial.vector)
    p = controller_params(controller, 1e-4)
    xs = np.asarray(controller.parametric.init_sampled(0.0, y, p)).ravel()
    casadi_ns = python_latency(lambda: f(0.0, y, xs, p), 2000, 9)
    oracle = FamilyOracle(nominal=sc.nominal, gains=sc.gains, ref=sc.reference)
    numpy_ns = python_latency(lambda: oracle.sampled_step(0.0, y, xs, 1e-4), 300, 9)

    counts = op_counts(controller, sc)
    print("SX operation counts (total, exp, expm1, div):")
    for label, c in counts:
        print(f"  {label:<46} {c['total']:6d} {c['exp']:4d} {c['expm1']:4d} {c['div']:4d}")
    runtime = c_ns["prepared"]
    print("2-link DNISMCO, one controller step (torque + next internal state), median:")
    print(f"  generated C, step_prepared (runtime p), -O3: {runtime:10.1f} ns  ({casadi_ns / runtime:,.0f}x the "
          f"CasADi call; goal >= {RUNTIME_GOAL_RATIO:g}x)")
    print(f"  generated C, baked parameters,        -O3: {c_ns['baked']:10.1f} ns  ({casadi_ns / c_ns['baked']:,.0f}x; "
          f"goal >= {BAKED_GOAL_RATIO:g}x)")
    print(f"  generated C, step with p checked,     -O3: {c_ns['step']:10.1f} ns")
    check_ns = runtime - c_ns["prepared-unchecked"]
    print(f"  of step_prepared, the prepared block's check (tag and finiteness): {check_ns:.1f} ns "
          f"({100 * check_ns / c_ns['prepared-unchecked']:.1f} % of the step without it, "
          f"{c_ns['prepared-unchecked']:.1f} ns, in the same run)")
    print(f"  CasADi Function called from Python       : {casadi_ns:10.1f} ns  ({casadi_ns / runtime:,.0f}x the C step)")
    print(f"  numpy oracle (Python)                    : {numpy_ns:10.1f} ns  ({numpy_ns / runtime:,.0f}x the C step)")
    ok = casadi_ns / runtime >= RUNTIME_GOAL_RATIO and casadi_ns / c_ns["baked"] >= BAKED_GOAL_RATIO
    rec.emit({"step_prepared_ns": runtime, "baked_ns": c_ns["baked"], "step_ns": c_ns["step"],
              "step_prepared_unchecked_ns": c_ns["prepared-unchecked"], "prep_check_ns": check_ns,
              "casadi_python_ns": casadi_ns, "numpy_oracle_ns": numpy_ns,
              "runtime_goal_ratio": RUNTIME_GOAL_RATIO, "baked_goal_ratio": BAKED_GOAL_RATIO, "goals_met": ok,
              "iterations": args.iterations, "batches": args.batches, "rounds": args.rounds,
              "op_counts": [{"function": label, **c} for label, c in counts]})
    rec.close()
    print(f"goals (the CasADi call over the C step: prepared >= {RUNTIME_GOAL_RATIO:g}x, baked >= "
          f"{BAKED_GOAL_RATIO:g}x): {'met' if ok else 'MISSED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
