"""Benchmark: ``fjrm-cg reproduce`` end to end, compilation included (fresh compile cache).

Usage::

    python benchmarks/bench_reproduce.py [--out out/bench-reproduce]

Prints the wall time and how it splits (simulations with their compilation, figures, the
C cross-check that runs in parallel).  Goal (issue 13, docs/performance.md "Speed"): at most 12 s on
this 2-core machine, cross-checks unchanged and passing.  Exit status 1 when it is missed.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fjrm_cg.reproduce import run_reproduce  # noqa: E402

TARGET_S = 12.0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/bench-reproduce"))
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as cache:
        t0 = time.perf_counter()
        info = run_reproduce(args.out, cache_dir=cache)
        wall = time.perf_counter() - t0
    t = info.timing
    compile_total = sum(r.compile_s for r in t.per_run.values())
    run_total = sum(r.wall_s for r in t.per_run.values())
    print(f"fjrm-cg reproduce, fresh compile cache, {t.workers} workers: {wall:.1f} s wall")
    print(f"  simulations (10 runs, in parallel): {t.simulations_s:.1f} s wall; summed over runs "
          f"{run_total:.1f} s, of which code generation + gcc {compile_total:.1f} s")
    print(f"  C module regeneration + cross-check (in parallel with the runs): {t.crosscheck_s:.1f} s")
    print(f"  figures: {t.figures_s:.1f} s")
    ok = wall <= TARGET_S and info.crosscheck_passed
    print(json.dumps({"benchmark": "reproduce", "wall_s": wall, "simulations_s": t.simulations_s,
                      "compile_s": compile_total, "crosscheck_s": t.crosscheck_s, "figures_s": t.figures_s,
                      "per_run_s": {k: round(v.wall_s, 2) for k, v in t.per_run.items()}, "target_met": bool(ok)}))
    print(f"target <= {TARGET_S:g} s: {'met' if ok else 'MISSED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
