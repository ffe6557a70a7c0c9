"""Benchmark: the tuner's two searches, Nelder-Mead (the default) and CMA-ES, on the same arms at
the same evaluation budget and seeds (issue 30 item 3: choose the search method by measurement;
docs/robot.md "Tuning").

Usage::

    python benchmarks/bench_tune_search.py [--evaluations 40] [--record]

For each arm (examples/quanser_like.toml, vertical_2link.toml, xarm7.toml and iiwa14.toml) and each search, runs
``fjrm-cg tune --search S --evaluations E`` (3 uncertain plants, seed 0: the defaults) with one
compile cache per arm, so that both searches pay the same compile, and records the best score
(the tuner's objective: the worst plant's tail error with the torque's cost, docs/robot.md "Tuning"), the actual plant's tail errors,
the candidates run and the wall time.  The peer of each search is the other, in the same run.
Prints a JSON line per run.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fjrm_cg.cli import main as fjrm_cg  # noqa: E402
from fjrm_cg.studies.tune import SEARCHES  # noqa: E402

from benchmarks.record import Recorder, add_record_option  # noqa: E402

_EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
ARMS = ("quanser_like.toml", "vertical_2link.toml", "xarm7.toml", "iiwa14.toml")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--evaluations", type=int, default=40)
    add_record_option(parser)
    args = parser.parse_args()
    rec = Recorder("tune_search", record=args.record)
    with tempfile.TemporaryDirectory() as tmp:
        for arm in ARMS:
            cache = Path(tmp) / f"cache-{arm}"
            # the compile once, before either search is timed
            with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
                fjrm_cg(["simulate", "--scenario", str(_EXAMPLES / arm), "--T", "0.01", "--cache", str(cache),
                         "--out", str(Path(tmp) / "warm"), "--no-figures", "--quiet"])
            for search in SEARCHES:
                out = Path(tmp) / f"{arm}-{search}"
                t0 = time.perf_counter()
                with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
                    rc = fjrm_cg(["tune", "--scenario", str(_EXAMPLES / arm), "--search", search, "--evaluations",
                                  str(args.evaluations), "--cache", str(cache), "--out", str(out), "--no-figures",
                                  "--quiet"])
                wall = time.perf_counter() - t0
                record = json.loads((out / "tune.json").read_text())
                actual = record["scores"][0]
                line = {"arm": arm, "search": search, "evaluations": args.evaluations, "exit": rc,
                        "objective": record.get("objective", "tracking"),
                        "candidates": record["evaluations"], "best_score": min(record["history"]),
                        "start_score": record["history"][0], "passed": record["passed"],
                        "actual_tail_max_abs_e": actual["tail_max_abs_e"], "wall_s": wall}
                print(f"{arm} {search}: best score {line['best_score']:.3f} (start {line['start_score']:.3f}), "
                      f"actual tail {actual['tail_max_abs_e']}, {record['evaluations']} candidates, {wall:.1f} s")
                rec.emit(line)
    rec.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
