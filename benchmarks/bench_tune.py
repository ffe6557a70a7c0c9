"""Benchmark: ``fjrm-cg tune`` on the Quanser-like arm of examples/ (issue 22), end to end with a
fresh compile cache, against one ``simulate`` of the same scenario in the same run (the peer).

Usage::

    python benchmarks/bench_tune.py [--out out/bench-tune] [--record]

Goal (issue 22): at most 120 s on 2 cores (an absolute figure: the table names the CPU), with
gains at least as good as the issue's hand-tuned ones (tail max |e| 1.76e-4 / 8.97e-5 rad), the
torque within the 10 N m limit and the output constraint held on every plant.  Exit status 1
when a run misses it.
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

from benchmarks.record import Recorder, add_record_option  # noqa: E402

SCENARIO = Path(__file__).resolve().parents[1] / "examples" / "quanser_like.toml"
TARGET_S = 120.0
HAND_TUNED_TAIL = (1.76e-4, 8.97e-5)
LIMIT = 10.0


def _timed(argv: list[str]) -> tuple[float, int]:
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()):
        rc = fjrm_cg(argv)
    return time.perf_counter() - t0, rc


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/bench-tune"))
    add_record_option(parser)
    args = parser.parse_args()
    rec = Recorder("tune", record=args.record)
    with tempfile.TemporaryDirectory() as cache:
        sim_s, sim_rc = _timed(["simulate", "--scenario", str(SCENARIO), "--out", str(args.out / "simulate"),
                                "--cache", cache, "--no-figures", "--quiet"])
    with tempfile.TemporaryDirectory() as cache:
        wall, rc = _timed(["tune", "--scenario", str(SCENARIO), "--out", str(args.out / "tune"), "--cache", cache,
                           "--quiet"])
    record = json.loads((args.out / "tune" / "tune.json").read_text())
    tails = [s["tail_max_abs_e"] for s in record["scores"]]
    taus = [max(s["max_abs_tau"]) for s in record["scores"]]
    good = rc == 0 and record["passed"] and all(all(e <= h for e, h in zip(t, HAND_TUNED_TAIL)) for t in tails) \
        and max(taus) <= LIMIT
    ok = good and wall <= TARGET_S
    print(f"fjrm-cg tune --scenario examples/quanser_like.toml, fresh compile cache: {wall:.1f} s wall "
          f"({record['evaluations']} candidates over {len(record['scores'])} plants; the tuner itself "
          f"{record['wall_s']:.1f} s); one simulate of the scenario (paper's gains, compile included, it "
          f"diverges: exit {sim_rc}) {sim_s:.1f} s")
    for s in record["scores"]:
        print(f"  {s['plant']}: {s['status']}, tail max|e| {', '.join(f'{v:.3e}' for v in s['tail_max_abs_e'])} "
              f"rad, max|tau| {max(s['max_abs_tau']):.3g} N m")
    rec.emit({"wall_s": wall, "tuner_s": record["wall_s"], "evaluations": record["evaluations"],
              "plants": len(record["scores"]), "simulate_s": sim_s, "tails": tails, "max_abs_tau": taus,
              "hand_tuned_tail": list(HAND_TUNED_TAIL), "gains_good": good, "target_s": TARGET_S, "target_met": ok})
    print(f"target <= {TARGET_S:g} s with gains at least the hand-tuned ones: {'met' if ok else 'MISSED'}")
    rec.close()
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
