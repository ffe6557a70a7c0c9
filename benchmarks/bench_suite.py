"""Benchmark: the test suite's wall time, serial and in parallel, and the fast subset (issue 20,
docs/verification.md "Verification in the test suite").

Usage::

    python benchmarks/bench_suite.py [--record]

Runs, one after the other on this machine, ``python -m pytest -p no:xdist`` (the peer: every
test in one process, pytest-xdist not even loaded, as a packager's or a debugger's run), ``python -m pytest`` (the suite as the README's command runs it: pytest-xdist,
one worker per core, work stealing) and ``python -m pytest -m "not slow"`` (the fast subset,
in parallel), each with a fresh compile cache (the suite makes its own per session).  Goals:
the parallel suite in at most 0.6 of the serial time, measured in this one run, and the
fast subset in at most 60 s.  A run that fails a test is reported and fails the benchmark.
Prints a JSON line; exit status 1 when a goal is missed.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.record import Recorder, add_record_option  # noqa: E402

_REPO = Path(__file__).resolve().parents[1]
GOAL_PARALLEL_RATIO = 0.6
GOAL_FAST_S = 60.0
_SUMMARY = re.compile(r"(\d+) passed")


def _run(extra: list[str]) -> tuple[float, int, bool]:
    """Wall time [s], tests passed, and whether the run passed."""
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *extra], cwd=_REPO,
                          capture_output=True, text=True, env={**os.environ, "PYTHONDONTWRITEBYTECODE": "1"})
    wall = time.perf_counter() - t0
    tail = done.stdout.strip().splitlines()[-1] if done.stdout.strip() else ""
    m = _SUMMARY.search(tail)
    return wall, int(m.group(1)) if m else 0, done.returncode == 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_record_option(parser)
    args = parser.parse_args()
    rec = Recorder("suite", record=args.record)
    serial_s, serial_n, serial_ok = _run(["-p", "no:xdist"])
    parallel_s, parallel_n, parallel_ok = _run([])
    fast_s, fast_n, fast_ok = _run(["-m", "not slow"])
    ratio = parallel_s / serial_s
    ok = serial_ok and parallel_ok and fast_ok and ratio <= GOAL_PARALLEL_RATIO and fast_s <= GOAL_FAST_S
    print(f"suite on {os.cpu_count()} CPUs: serial {serial_s:.0f} s ({serial_n} passed), parallel {parallel_s:.0f} s "
          f"({parallel_n} passed; {ratio:.2f} of serial), fast subset {fast_s:.1f} s ({fast_n} passed); all passed: "
          f"{serial_ok and parallel_ok and fast_ok}")
    rec.emit({"serial_s": serial_s, "serial_passed": serial_n, "parallel_s": parallel_s, "parallel_passed": parallel_n,
              "fast_s": fast_s, "fast_passed": fast_n, "ratio": ratio, "all_passed": serial_ok and parallel_ok and fast_ok,
              "goal_ratio": GOAL_PARALLEL_RATIO, "goal_fast_s": GOAL_FAST_S, "goal_met": ok})
    rec.close()
    print(f"goals parallel <= {GOAL_PARALLEL_RATIO:g} x serial, fast subset <= {GOAL_FAST_S:g} s: "
          f"{'met' if ok else 'MISSED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
