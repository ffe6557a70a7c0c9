"""Benchmark: how long the ``fjrm-cg`` command takes to start (issue 20, docs/performance.md
"Startup").

Usage::

    python benchmarks/bench_startup.py [--repeat 7] [--record]

Times, as whole processes on this machine, ``fjrm-cg --help`` and ``fjrm-cg scenario --check
examples/three_link.toml`` (the console script's imports then ``main``, run as
``python -c "from fjrm_cg.cli import main; ..."`` so that no shim of a version manager is
timed), against the peer measured in the same run: ``python -c pass``, the interpreter's own
start.  Each command runs ``--repeat`` times in turn with the peer; the median is kept.
Goals: ``--help`` at most 1 s, ``scenario --check`` at most 2 s.  It also reports whether
the ``--help`` process loaded python-control, scipy or matplotlib (it must not).  Prints a
JSON line; exit status 1 when a goal is missed.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.record import Recorder, add_record_option  # noqa: E402

_REPO = Path(__file__).resolve().parents[1]
GOAL_HELP_S = 1.0
GOAL_CHECK_S = 2.0
_ENTRY = "import sys; from fjrm_cg.cli import main; sys.exit(main())"
_HEAVY = ("control", "scipy", "matplotlib")


def _wall(argv: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, capture_output=True, cwd=_REPO)
    return time.perf_counter() - t0


def _heavy_loaded(argv: list[str]) -> list[str]:
    """The heavy packages a run of ``fjrm-cg argv`` has loaded when it exits."""
    probe = ("import sys, atexit, json\n"
             f"atexit.register(lambda: print(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}} & {set(_HEAVY)!r}))))\n"
             "from fjrm_cg.cli import main\nmain(sys.argv[1:])\n")
    out = subprocess.run([sys.executable, "-c", probe, *argv], capture_output=True, text=True, cwd=_REPO)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    add_record_option(parser)
    args = parser.parse_args()
    rec = Recorder("startup", record=args.record)
    commands = {"help": ["--help"], "scenario_check": ["scenario", "--check", "examples/three_link.toml"]}
    _wall([sys.executable, "-c", _ENTRY, "--help"])        # warm the file cache and the bytecode
    times: dict[str, list[float]] = {"python_pass": [], **{k: [] for k in commands}}
    for _ in range(args.repeat):
        times["python_pass"].append(_wall([sys.executable, "-c", "pass"]))
        for key, argv in commands.items():
            times[key].append(_wall([sys.executable, "-c", _ENTRY, *argv]))
    med = {k: statistics.median(v) for k, v in times.items()}
    heavy = _heavy_loaded(["--help"])
    ok = med["help"] <= GOAL_HELP_S and med["scenario_check"] <= GOAL_CHECK_S and not heavy
    print(f"startup, median of {args.repeat}: python -c pass {med['python_pass']:.3f} s; fjrm-cg --help "
          f"{med['help']:.3f} s ({med['help'] / med['python_pass']:.1f}x); scenario --check "
          f"{med['scenario_check']:.3f} s ({med['scenario_check'] / med['python_pass']:.1f}x); heavy packages "
          f"loaded by --help: {', '.join(heavy) or 'none'}")
    rec.emit({"repeat": args.repeat, "python_pass_s": med["python_pass"], "help_s": med["help"],
              "scenario_check_s": med["scenario_check"], "help_heavy_modules": heavy,
              "goal_help_s": GOAL_HELP_S, "goal_scenario_check_s": GOAL_CHECK_S, "goal_met": ok})
    rec.close()
    print(f"goals --help <= {GOAL_HELP_S:g} s, scenario --check <= {GOAL_CHECK_S:g} s: {'met' if ok else 'MISSED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
