"""Benchmark: the 7-joint Franka Panda's 10 s DNISMCO closed loop and controller step, against
the planar n = 7 chain, in one run.

Usage::

    python benchmarks/bench_arm_loop.py [--T 10] [--repeats 5] [--iterations 20000] [--record]

For each of the Panda (the scenario of tests/fjrm_cg/test_arm_controller.py) and the planar
7-link chain (benchmarks/bench_scaling.py's ``arm(7)``): the simulator's symbolic build, its
code generation + gcc (``metrics.compile_s``, a fresh cache), the best wall time of the 10 s
run at dt = 1e-4 s and its steps/s; and the generated controller module's ``step_prepared``
(median ns, the harness of codegen.harness as in bench_step_latency.py).  Goals (issue 21 item
5): the Panda's 10 s run at most 2 s, its generation + gcc at most 15 s.  Prints one JSON line
(``--record`` keeps it for ``benchmarks/tables.py``); exit status 1 when a goal is missed.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from codegen import OPT_FLAGS, STRICT_FLAGS  # noqa: E402
from codegen.harness import latency_harness_source  # noqa: E402
from fjrm_cg import Simulator, build_controller  # noqa: E402
from fjrm_cg.studies.cmodule import controller_module_spec, generate_controller_module  # noqa: E402

from benchmarks.bench_scaling import arm  # noqa: E402
from benchmarks.record import Recorder, add_record_option  # noqa: E402

#: Goals of issue 21 item 5 for the Panda's 10 s closed loop at dt = 1e-4 s.
RUN_GOAL_S = 2.0
COMPILE_GOAL_S = 15.0
_ARM_TEST = Path(__file__).resolve().parents[1] / "tests" / "fjrm_cg" / "test_arm_controller.py"


def panda(T: float):
    """The Panda scenario of the arm tests (``_panda``), read from that file so that the
    benchmark measures the scenario the tests track with."""
    scope: dict = {"__name__": "bench_arm_loop_panda"}
    exec(compile(_ARM_TEST.read_text(), str(_ARM_TEST), "exec"), scope)     # noqa: S102 - the repository's own file
    return scope["_panda"](T)


def loop(sc, cache: Path, repeats: int) -> dict:
    """Build (fresh cache), then run ``repeats`` times: seconds and steps/s."""
    t0 = time.perf_counter()
    controller = build_controller("dnismco", sc)
    sim = Simulator(sc, controller, cache_dir=cache)
    build_s = time.perf_counter() - t0
    runs = [sim.run().metrics for _ in range(repeats)]
    wall = min(m.wall_s for m in runs)
    return {"build_s": build_s, "compile_s": sim.compile_s, "run_s": wall,
            "run_slowest_s": max(m.wall_s for m in runs), "steps": runs[0].steps,
            "steps_per_s": runs[0].steps / wall, "constraint_held": runs[0].constraint_held,
            "tail_max_abs_e": max(runs[0].tail_max_abs_e)}


def step_ns(sc, work: Path, iterations: int, batches: int) -> float:
    """Median ns of the generated module's ``step_prepared`` (runtime parameters, -O3)."""
    controller = build_controller("dnismco", sc)
    src = generate_controller_module(controller, sc, work)
    spec = controller_module_spec(controller, sc)
    harness = src / "latency.c"
    harness.write_text(latency_harness_source(spec, sc.initial.vector, iterations=iterations, batches=batches,
                                              prepared=True))
    exe = src / "latency"
    subprocess.run(["gcc", *STRICT_FLAGS, *OPT_FLAGS, "-I", str(src), str(harness), str(src / "fjrm_dnismco.c"),
                    str(src / "fjrm_dnismco_kernels.c"), "-o", str(exe), "-lm"], check=True)
    out = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout
    return float(out.split("median_ns_per_step=")[1].split()[0])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--T", type=float, default=10.0, help="horizon of both loops [s]")
    # the best of 5: on this shared 2-core host the same library's 10 s run took 1.69 to 3.11 s
    # in two runs of this benchmark within minutes (2026-12-17, AMD EPYC); the spread is recorded too
    parser.add_argument("--repeats", type=int, default=5, help="runs of each loop; the best counts")
    parser.add_argument("--iterations", type=int, default=20_000, help="C steps per latency batch")
    parser.add_argument("--batches", type=int, default=15)
    add_record_option(parser)
    args = parser.parse_args()
    rec = Recorder("arm_loop", record=args.record)

    cases = {"panda": panda(args.T), "planar7": arm(7, args.T)}
    loops, ns = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for key, sc in cases.items():
            loops[key] = loop(sc, Path(tmp) / f"cache_{key}", args.repeats)
            print(f"{key}: symbolic build + generation + gcc {loops[key]['build_s']:.1f} s "
                  f"(generation + gcc {loops[key]['compile_s']:.1f} s); {args.T:g} s run {loops[key]['run_s']:.2f} s "
                  f"= {loops[key]['steps_per_s']:,.0f} steps/s", flush=True)
        for key, sc in cases.items():
            ns[key] = step_ns(sc, Path(tmp) / f"module_{key}", args.iterations, args.batches)
            print(f"{key}: controller step_prepared {ns[key]:.0f} ns", flush=True)
    p = loops["panda"]
    goals = {f"run <= {RUN_GOAL_S:g} s": p["run_s"] <= RUN_GOAL_S,
             f"generation + gcc <= {COMPILE_GOAL_S:g} s": p["compile_s"] <= COMPILE_GOAL_S}
    ok = all(goals.values())
    rec.emit({"T": args.T, "dt": cases["panda"].dt, "repeats": args.repeats, "loops": loops, "step_prepared_ns": ns,
              "step_growth": ns["panda"] / ns["planar7"], "iterations": args.iterations, "batches": args.batches,
              "run_goal_s": RUN_GOAL_S, "compile_goal_s": COMPILE_GOAL_S, "goals": goals, "goal_met": ok})
    rec.close()
    print("goals met" if ok else "GOAL MISSED: " + ", ".join(k for k, v in goals.items() if not v))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
