"""Benchmark: compiled closed-loop simulator vs the plain-numpy oracle, in one run.

Usage::

    python benchmarks/bench_simulator.py [--numpy-steps 2000] [--repeats 3] [--record]

Prints the steps per second of both on the Section 4 run (2 links, dt = 1e-4 s), their
ratio, and the wall time of the 10 s run after compilation.  Targets (docs/performance.md "Speed"): ratio
>= 200 and the 10 s run under 2 s.  Exit status 1 when a target is missed.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fjrm_cg import Simulator, build_controller  # noqa: E402
from symbolic import ScenarioParams  # noqa: E402
from verification.numpy_oracle import NumpyClosedLoop  # noqa: E402

from benchmarks.record import Recorder, add_record_option  # noqa: E402

RATIO_TARGET = 200.0
WALL_TARGET_S = 2.0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--numpy-steps", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=3)
    add_record_option(parser)
    args = parser.parse_args()
    rec = Recorder("simulator", record=args.record)

    sc = ScenarioParams.section4()
    with tempfile.TemporaryDirectory() as cache:
        t0 = time.perf_counter()
        sim = Simulator(sc, build_controller("dnismco", sc), cache_dir=cache)
        build_s = time.perf_counter() - t0
        walls = [sim.run().metrics.wall_s for _ in range(args.repeats)]
        t0 = time.perf_counter()
        Simulator(sc, build_controller("dnismco", sc), cache_dir=cache)      # the same library, from the cache
        cached_s = time.perf_counter() - t0
    wall = min(walls)
    compiled_sps = sc.steps / wall

    numpy_loop = NumpyClosedLoop(sc)
    numpy_times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        numpy_loop.run(args.numpy_steps)
        numpy_times.append(time.perf_counter() - t0)
    numpy_sps = args.numpy_steps / min(numpy_times)
    ratio = compiled_sps / numpy_sps

    print(f"symbolic build + C generation + gcc -O3: {build_s:.2f} s; again with the library cached: {cached_s:.2f} s")
    print(f"compiled simulator: {sc.steps} steps in {wall:.3f} s (best of {args.repeats}) "
          f"= {compiled_sps:,.0f} steps/s")
    print(f"numpy oracle:       {args.numpy_steps} steps in {min(numpy_times):.3f} s "
          f"(best of {args.repeats}) = {numpy_sps:,.0f} steps/s")
    print(f"ratio compiled/numpy: {ratio:,.0f}x (target >= {RATIO_TARGET:.0f}x)")
    print(f"10 s Section 4 run after compilation: {wall:.3f} s (target < {WALL_TARGET_S:g} s)")
    ok = ratio >= RATIO_TARGET and wall < WALL_TARGET_S
    rec.emit({"build_s": build_s, "cached_build_s": cached_s, "steps": sc.steps, "compiled_steps_per_s": compiled_sps,
              "numpy_steps": args.numpy_steps, "numpy_steps_per_s": numpy_sps, "ratio": ratio, "run_s": wall,
              "repeats": args.repeats, "ratio_target": RATIO_TARGET, "wall_target_s": WALL_TARGET_S,
              "targets_met": ok})
    rec.close()
    print("targets met" if ok else "TARGET MISSED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
