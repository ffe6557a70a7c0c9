"""Benchmark: ``fjrm-cg verify --only conditions --certify`` on the planar examples and the Panda
(issue 25), against the same command without ``--certify`` (the searched lambda(M), the peer)
in the same run.

Usage::

    python benchmarks/bench_certify.py [--scenarios section4 three_link ...] [--record]

For each scenario: the wall time of both commands, the certified lambda_min and lambda_max
intervals of M (actual plant) with their relative widths, the searched values (which must lie
inside), whether a search stopped at its time cap, and the verdicts of the evaluable conditions
over every gain set (proven holds / proven violated / undecided; a repeated condition counted
once).  Goals (issue 25): for n <= 3 both intervals at most 1e-3 relative wide (the width is
stated for larger n); every verdict proven (none undecided), both commands exit 0 and the
searched values inside the intervals.  Exit status 1 when a goal is missed.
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

_EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
#: Name -> scenario file (None: Section 4, the default of every command).
SCENARIOS = {"section4": None, "three_link": _EXAMPLES / "three_link.toml", "four_link": _EXAMPLES / "four_link.toml",
             "six_link": _EXAMPLES / "six_link.toml", "panda": _EXAMPLES / "panda.toml"}
#: Issue 25: the certified intervals at most this wide (relative) for n <= 3.
WIDTH_GOAL, WIDTH_GOAL_LINKS = 1e-3, 3


def _verify(scenario: Path | None, out: Path, *extra: str) -> tuple[float, int, dict]:
    argv = ["verify", "--only", "conditions", "--out", str(out), "--quiet", *extra]
    if scenario is not None:
        argv += ["--scenario", str(scenario)]
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()):
        rc = fjrm_cg(argv)
    return time.perf_counter() - t0, rc, json.loads((out / "report.json").read_text())


def measure(name: str, scenario: Path | None, work: Path) -> dict:
    """One scenario's row (module docstring)."""
    search_s, search_rc, searched = _verify(scenario, work / f"{name}-searched")
    cert_s, cert_rc, report = _verify(scenario, work / f"{name}-certified", "--certify")
    cert = report["certified"]
    n = len(next(iter(report["gain_sets"].values()))["K1"])
    # the distinct conditions: a repeated one (82.1 is 28.1) counted once
    repeated = {r["key"] for rows in report["conditions"].values() for r in rows if r.get("duplicate_of")}
    verdicts = {"proven holds": 0, "proven violated": 0, "undecided": 0}
    for rows in cert["margins"].values():
        for m in rows:
            if m["verdict"] in verdicts and m["key"] not in repeated:
                verdicts[m["verdict"]] += 1
    row = {"scenario": name, "n": n, "gain_sets": len(cert["margins"]), "certify_s": cert_s, "search_s": search_s,
           "exit": [search_rc, cert_rc], "time_cap_s": cert["time_cap"], "max_boxes": cert.get("max_boxes"),
           "verdicts": verdicts}
    for which in ("lambda_min", "lambda_max"):
        ci = cert["inertia"][which]
        found = searched["inertia_actual"][which]
        row[which] = {"lo": ci["lo"], "hi": ci["hi"], "rel_width": ci["rel_width"], "method": ci["method"],
                      "boxes": ci["boxes"], "capped": ci["capped"], "searched": found,
                      "inside": ci["lo"] <= found <= ci["hi"]}
    row["width_goal"] = WIDTH_GOAL if n <= WIDTH_GOAL_LINKS else None
    row["goal_met"] = (row["exit"] == [0, 0] and verdicts["undecided"] == 0
                       and all(row[w]["inside"] for w in ("lambda_min", "lambda_max"))
                       and (row["width_goal"] is None or all(row[w]["rel_width"] <= row["width_goal"]
                                                             for w in ("lambda_min", "lambda_max"))))
    return row


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", nargs="+", choices=tuple(SCENARIOS), default=list(SCENARIOS))
    add_record_option(parser)
    args = parser.parse_args()
    rec = Recorder("certify", record=args.record)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.scenarios:
            rows.append(measure(name, SCENARIOS[name], Path(tmp)))
            r = rows[-1]
            print(f"{name} (n = {r['n']}): certify {r['certify_s']:.1f} s, searched {r['search_s']:.1f} s; "
                  f"lambda_min [{r['lambda_min']['lo']:.9g}, {r['lambda_min']['hi']:.9g}] "
                  f"({r['lambda_min']['rel_width']:.1e}), lambda_max [{r['lambda_max']['lo']:.9g}, "
                  f"{r['lambda_max']['hi']:.9g}] ({r['lambda_max']['rel_width']:.1e}); {r['verdicts']}; "
                  f"goal {'met' if r['goal_met'] else 'MISSED'}", flush=True)
    for r in rows:
        rec.emit(r)
    rec.close()
    return 0 if all(r["goal_met"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
