"""Benchmark: Monte Carlo throughput of ``fjrm-cg sweep --controller dnismco --n 400 --T 10``.

Usage::

    python benchmarks/bench_sweep.py [--n 400] [--T 10] [--record]

Ours: samples in batches, each batch building its simulator once and rebinding it to each
sample's plant (the library built once, the runtime inputs changed).  The peer, in the same
run: the per-run path, a simulator built for every sample (batches of one).  Both on the
default process pool (one worker per core), the library compiled before the timings, and
the results compared.  Goal (issue 13): at least 8 runs per second (each run is 100,000 RK4
steps).  Prints a JSON line; exit status 1 when the goal is missed or the results differ.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fjrm_cg.studies.sweep import run_sweep  # noqa: E402
from benchmarks.record import Recorder, add_record_option  # noqa: E402


GOAL_RUNS_PER_S = 8.0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=400)
    parser.add_argument("--T", type=float, default=10.0)
    add_record_option(parser)
    args = parser.parse_args()
    rec = Recorder("sweep", record=args.record)
    with tempfile.TemporaryDirectory() as cache:
        run_sweep(["dnismco"], 2, 0, T=0.01, cache_dir=cache)       # compile once, outside the timings
        t0 = time.perf_counter()
        ours = run_sweep(["dnismco"], args.n, 1, T=args.T, cache_dir=cache)
        ours_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        peer = run_sweep(["dnismco"], args.n, 1, T=args.T, cache_dir=cache, batch_size=1)
        peer_s = time.perf_counter() - t0
    same = ours == peer
    rate, peer_rate = args.n / ours_s, args.n / peer_s
    ok = rate >= GOAL_RUNS_PER_S and same
    print(f"sweep --controller dnismco --n {args.n} --T {args.T:g}, 2 cores: batched {ours_s:.1f} s "
          f"({rate:.2f} runs/s); per-run path {peer_s:.1f} s ({peer_rate:.2f} runs/s); ratio {peer_s / ours_s:.2f}; "
          f"results identical: {same}")
    rec.emit({"n": args.n, "T": args.T, "batched_s": ours_s, "runs_per_s": rate,
              "per_run_s": peer_s, "per_run_runs_per_s": peer_rate, "identical": same,
              "goal_runs_per_s": GOAL_RUNS_PER_S, "goal_met": ok})
    rec.close()
    print(f"goal >= {GOAL_RUNS_PER_S:g} runs/s: {'met' if ok else 'MISSED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
