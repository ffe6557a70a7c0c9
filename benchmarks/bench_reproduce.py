"""Benchmark: ``fjrm-cg reproduce`` end to end, compilation included (fresh compile cache).

Usage::

    python benchmarks/bench_reproduce.py [--out out/bench-reproduce] [--repeat 1] [--record]

Prints the wall time and how it splits (simulations with their compilation, figures, the
C cross-check that runs in parallel), one JSON line per run, each with a fresh compile cache.
Goal (issue 13, docs/performance.md "Speed"): at most 12 s on this 2-core machine, cross-checks
unchanged and passing.  Exit status 1 when a run misses it.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fjrm_cg.studies.reproduce import run_reproduce  # noqa: E402

from benchmarks.record import Recorder, add_record_option  # noqa: E402

TARGET_S = 12.0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/bench-reproduce"))
    parser.add_argument("--repeat", type=int, default=1, help="runs, each with a fresh compile cache")
    add_record_option(parser)
    args = parser.parse_args()
    rec = Recorder("reproduce", record=args.record)
    all_ok = True
    for run in range(1, args.repeat + 1):
        with tempfile.TemporaryDirectory() as cache:
            t0 = time.perf_counter()
            info = run_reproduce(args.out, cache_dir=cache)
            wall = time.perf_counter() - t0
        t = info.timing
        compile_total = sum(r.compile_s for r in t.per_run.values())
        run_total = sum(r.wall_s for r in t.per_run.values())
        print(f"run {run}: fjrm-cg reproduce, fresh compile cache, {t.workers} workers: {wall:.1f} s wall")
        print(f"  simulations (10 runs, in parallel): {t.simulations_s:.1f} s wall; summed over runs "
              f"{run_total:.1f} s, of which code generation + gcc {compile_total:.1f} s")
        print(f"  C module regeneration + cross-check (in parallel with the runs): {t.crosscheck_s:.1f} s")
        print(f"  figures: {t.figures_s:.1f} s")
        ok = wall <= TARGET_S and bool(info.crosscheck_passed)
        all_ok = all_ok and ok
        rec.emit({"run": run, "wall_s": wall, "workers": t.workers, "simulations_s": t.simulations_s,
                  "runs_summed_s": run_total, "compile_s": compile_total, "crosscheck_s": t.crosscheck_s,
                  "figures_s": t.figures_s, "crosscheck_passed": bool(info.crosscheck_passed),
                  "per_run_s": {k: round(v.wall_s, 2) for k, v in t.per_run.items()},
                  "target_s": TARGET_S, "target_met": ok})
        print(f"target <= {TARGET_S:g} s: {'met' if ok else 'MISSED'}")
    rec.close()
    return 0 if all_ok else 1


if __name__ == "__main__":
    sys.exit(main())
