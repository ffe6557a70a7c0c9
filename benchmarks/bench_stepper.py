"""Benchmark: a generated step called from Python through the bound stepper
(:meth:`codegen.ctypes_api.CtypesModule.stepper`), against the same step in a bare C loop and
through the per-call wrapper, in one run (issue 35 item 5, docs/c-module.md "From Python").

Usage::

    python benchmarks/bench_stepper.py [--calls 20000] [--batches 15] [--record]

For Section 4 and the Panda (examples/), the module generated with the compiled reference
and built: the C harness's median ns per ``step_prepared`` (codegen.harness, as
bench_step_latency.py), then from Python the median per call over ``--batches`` of ``--calls``
of ``stepper.step(0)`` (every call at t = 0 and the initial measurement, as the C harness's),
of the same with the measurement written into ``stepper.y`` first
(what a loop does), of the wrapper's ``step_prepared`` (copies, checks, lookups), and per
row of one ``replay`` call over ``--calls`` recorded rows (codegen/replay.py: k steps in C).  Goal
(issue 35): the stepper with its measurement write at most 5 us above the C step.  Prints one
JSON line (``--record`` keeps it for ``benchmarks/tables.py``); exit status 1 when the goal is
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

import numpy as np  # noqa: E402

from codegen import OPT_FLAGS, STRICT_FLAGS  # noqa: E402
from codegen.harness import latency_harness_source  # noqa: E402
from fjrm_cg import build_controller  # noqa: E402
from fjrm_cg.io.scenario_file import read_scenario  # noqa: E402
from fjrm_cg.studies.cmodule import build_controller_module, controller_module_spec, generate_controller_module  # noqa: E402

from benchmarks.record import Recorder, add_record_option  # noqa: E402

#: Issue 35's goal: the stepper's overhead per call above the C step [us].
OVERHEAD_GOAL_US = 5.0
_EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
ARMS = ("section4.toml", "panda.toml")


def _median_us(fn, calls: int, batches: int) -> float:
    times = []
    for _ in range(batches):
        t0 = time.perf_counter()
        fn(calls)
        times.append((time.perf_counter() - t0) / calls * 1e6)
    return statistics.median(times)


def measure(name: str, work: Path, calls: int, batches: int) -> dict:
    sc = read_scenario(_EXAMPLES / name)
    controller = build_controller(sc.controller, sc)
    src = generate_controller_module(controller, sc, work / "src")
    spec = controller_module_spec(controller, sc)
    y = np.asarray(sc.initial.vector, dtype=float)
    harness = src / "latency.c"
    harness.write_text(latency_harness_source(spec, y, iterations=20_000, batches=15, prepared=True))
    exe = src / "latency"
    subprocess.run(["gcc", *STRICT_FLAGS, *OPT_FLAGS, "-I", str(src), str(harness), str(src / f"{spec.prefix}.c"),
                    str(src / f"{spec.prefix}_kernels.c"), "-o", str(exe), "-lm"], check=True)
    c_ns = float(subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout
                 .split("median_ns_per_step=")[1].split()[0])
    # the same -O3 build as the harness, as a shared library for ctypes
    mod = build_controller_module(src, work / "lib", prefix=spec.prefix, flags=STRICT_FLAGS + OPT_FLAGS,
                                  replay=True).ctypes()
    p = mod.default_params()
    xi0 = mod.init(0.0, y, p)
    stepper = mod.stepper(xi0, p)
    stepper.y[:] = y
    # every call at t = 0 and the initial measurement (a moving reference would carry the error
    # past its bound within a few thousand steps, and a failed step returns early: cheaper)
    step, buffer, errors = stepper.step, stepper.y, ~mod.limited_flag

    def bound(k: int) -> None:
        bad = sum(bool(step(0.0) & errors) for _ in range(k))
        if bad:
            raise RuntimeError(f"{name}: {bad} of {k} stepper calls failed")

    def bound_with_write(k: int) -> None:
        for _ in range(k):
            buffer[:] = y
            step(0.0)

    prep = mod.prepare(p)

    def wrapper(k: int) -> None:
        for _ in range(k):
            mod.step_prepared(0.0, y, xi0, prep)

    rows_t, rows_y = np.zeros(calls), np.tile(y, (calls, 1))

    def replay(k: int) -> None:
        done = mod.replay(rows_t[:k], rows_y[:k], xi0, p).steps
        if done != k:
            raise RuntimeError(f"{name}: the replay stopped at row {done}")

    bound_us = _median_us(bound, calls, batches)
    replay_us = _median_us(replay, calls, batches)
    write_us = _median_us(bound_with_write, calls, batches)
    wrapper_us = _median_us(wrapper, max(calls // 20, 100), batches)
    return {"arm": name.removesuffix(".toml"), "n": sc.n, "c_step_ns": round(c_ns, 1), "stepper_us": round(bound_us, 3),
            "stepper_with_y_us": round(write_us, 3), "wrapper_us": round(wrapper_us, 2),
            "replay_us_per_step": round(replay_us, 3),
            "overhead_us": round(write_us - c_ns / 1000, 3)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=20_000, help="calls per batch (default 20,000)")
    parser.add_argument("--batches", type=int, default=15, help="batches, the median kept (default 15)")
    add_record_option(parser)
    args = parser.parse_args()
    rec = Recorder("stepper", record=args.record)
    with tempfile.TemporaryDirectory() as tmp:
        arms = [measure(name, Path(tmp) / name, args.calls, args.batches) for name in ARMS]
    ok = all(a["overhead_us"] <= OVERHEAD_GOAL_US for a in arms)
    rec.emit({"calls": args.calls, "batches": args.batches, "arms": arms, "goal_overhead_us": OVERHEAD_GOAL_US,
              "goal_met": ok})
    rec.close()
    for a in arms:
        print(f"{a['arm']}: C step {a['c_step_ns']:.0f} ns; stepper {a['stepper_us']:.2f} us, with the y write "
              f"{a['stepper_with_y_us']:.2f} us (overhead {a['overhead_us']:.2f} us); wrapper {a['wrapper_us']:.1f} us; "
              f"replay {a['replay_us_per_step']:.3f} us per row",
              file=sys.stderr)
    print(f"goal: overhead <= {OVERHEAD_GOAL_US:g} us: {'met' if ok else 'MISSED'}", file=sys.stderr)
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
