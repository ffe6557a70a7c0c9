"""Benchmark: the arms, tuned (issue 30 item 5; docs/robot.md "The benchmark of arms").

Usage::

    python benchmarks/bench_arms.py [--evaluations 40] [--plants 3] [--arm NAME ...] [--record]

For each arm and each tunable controller (DNISMCO and the two real-arm baselines, the motor-side
PD with gravity compensation and the state feedback around the inverse-dynamics feedforward),
runs ``fjrm-cg tune --controller C`` with the same budget (``--evaluations`` candidates over the
actual plant and ``--plants`` uncertain ones, seed 0, the default search and objective), and
DNISMCO once more with ``--objective tracking`` (the tuner before the torque's cost: the peer of
the objective).  Each arm has one compile cache, warmed by nothing: a tune's wall time includes
its compiles.  The arm's loop is the tuner's default: the sampled-data loop at Ts with the
scenario's [sensors] where Ts > dt (the SO-101, with ``--sensor-variants``), else the continuous
one.  An arm the task check refuses (exit 2) is recorded with its one-line reason.

Per run: the exit status, the actual plant's tail max |e| (largest joint), peak |tau| over the
limit (largest joint), the tail torque variation per second over the limit (largest joint),
the time at the limit (largest joint), the worst run of the tuned gains (plant and sensor
variant, by score) and the tune's wall time.  Prints a JSON line per run.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fjrm_cg.cli import main as fjrm_cg  # noqa: E402
from fjrm_cg.io.scenario_file import portable, read_scenario, scenario_text  # noqa: E402
from fjrm_cg.studies.tune import TUNE_SPACES  # noqa: E402
from symbolic import SensorParams  # noqa: E402

from benchmarks.record import Recorder, add_record_option  # noqa: E402

_EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@dataclasses.dataclass(frozen=True)
class Arm:
    """One row group of the table: a scenario file (or one made from it) and what to expect."""

    name: str
    example: str
    note: str = ""
    #: [sensors] replaced (the SO-101 with both sides of each spring declared measured).
    sensors: SensorParams | None = None


ARMS = (
    Arm("quanser_like", "quanser_like.toml"),
    Arm("vertical_2link", "vertical_2link.toml", "reference at rest at t = 0"),
    Arm("vertical_2link_full_speed", "vertical_2link_full_speed.toml", "0.5 sin(pi t): expected refused"),
    Arm("panda", "panda.toml"),
    Arm("ur5", "ur5.toml"),
    Arm("iiwa14", "iiwa14.toml"),
    Arm("xarm7", "xarm7.toml"),
    Arm("so101", "so101.toml", "its servos as they are: expected refused"),
    Arm("so101_measured", "so101.toml", "both sides measured (12-bit), torque drive",
        sensors=SensorParams(link_position="encoder", motor_position="encoder", velocity="measured",
                             counts_link=(4096,) * 5, counts_motor=(4096,) * 5, drive="torque")),
)

#: (controller, objective) of each run of an arm: every tunable controller, then the peer.
RUNS = tuple((c, "tracking-torque") for c in TUNE_SPACES) + (("dnismco", "tracking"),)


def _scenario_file(arm: Arm, folder: Path) -> Path:
    """The example itself, or a copy with the arm's [sensors] (its URDF path made absolute)."""
    path = _EXAMPLES / arm.example
    if arm.sensors is None:
        return path
    sc = dataclasses.replace(portable(read_scenario(path), path.parent), sensors=arm.sensors, name=arm.name)
    out = folder / f"{arm.name}.toml"
    out.write_text(scenario_text(sc, title=f"{arm.example} with {arm.note}"))
    return out


def _tune(path: Path, controller: str, objective: str, evaluations: int, plants: int, sampled: bool,
          cache: Path, out: Path) -> tuple[int, str, float]:
    """Run one tune; (exit, last stderr line, wall s)."""
    argv = ["tune", "--scenario", str(path), "--controller", controller, "--objective", objective,
            "--evaluations", str(evaluations), "--plants", str(plants), "--cache", str(cache), "--out", str(out),
            "--no-figures", "--quiet"]
    if sampled:
        argv.append("--sensor-variants")
    err = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        rc = fjrm_cg(argv)
    wall = time.perf_counter() - t0
    lines = [ln for ln in err.getvalue().splitlines() if ln.startswith("fjrm-cg: error:")]
    return rc, lines[-1] if lines else "", wall


def _row(record: dict, limit) -> dict:
    """The table's measures of a tune record (the actual plant's run at the tuned gains)."""
    actual = record["scores"][0]
    worst = max(record["scores"], key=lambda s: s["score"])
    if actual["tail_max_abs_e"] is None:
        return {"status": actual["status"], "worst_run": worst["plant"], "worst_status": worst["status"]}
    lim = limit if limit is not None else [float("nan")] * len(actual["max_abs_tau"])
    return {"status": actual["status"], "tail_max_abs_e": max(actual["tail_max_abs_e"]),
            "peak_over_limit": max(t / L for t, L in zip(actual["max_abs_tau"], lim)),
            "tail_tv_over_limit_per_s": max(v / L for v, L in zip(actual["tail_tv_tau_per_s"], lim)),
            "at_limit_s": max(actual["saturated_s"]) if actual["saturated_s"] is not None else 0.0,
            "worst_run": worst["plant"], "worst_status": worst["status"],
            "worst_tail_max_abs_e": None if worst["tail_max_abs_e"] is None else max(worst["tail_max_abs_e"])}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--evaluations", type=int, default=40)
    parser.add_argument("--plants", type=int, default=3)
    parser.add_argument("--arm", action="append", choices=[a.name for a in ARMS], default=None,
                        help="only these arms (default all)")
    add_record_option(parser)
    args = parser.parse_args()
    rec = Recorder("arms", record=args.record)
    arms = [a for a in ARMS if args.arm is None or a.name in args.arm]
    with tempfile.TemporaryDirectory() as tmp:
        for arm in arms:
            path = _scenario_file(arm, Path(tmp))
            sc = read_scenario(path)
            sampled = sc.Ts > sc.dt
            cache = Path(tmp) / f"cache-{arm.name}"
            for controller, objective in RUNS:
                out = Path(tmp) / f"{arm.name}-{controller}-{objective}"
                rc, error, wall = _tune(path, controller, objective, args.evaluations, args.plants, sampled, cache,
                                        out)
                line = {"arm": arm.name, "example": arm.example, "note": arm.note, "controller": controller,
                        "objective": objective, "evaluations": args.evaluations, "plants": args.plants,
                        "loop": "sampled, sensor variants" if sampled else "continuous", "exit": rc, "wall_s": wall,
                        "n": sc.n, "limit": None if sc.torque_limit is None else list(sc.torque_limit)}
                if (out / "tune.json").is_file():
                    record = json.loads((out / "tune.json").read_text())
                    line.update(_row(record, sc.torque_limit), passed=record["passed"],
                                candidates=record["evaluations"], gains=record["gains"])
                else:
                    line["refused"] = error.removeprefix("fjrm-cg: error: ")
                print(f"{arm.name} {controller} ({objective}): exit {rc}, {wall:.1f} s, "
                      f"tail {line.get('tail_max_abs_e', '-')}", file=sys.stderr, flush=True)
                rec.emit(line)
    rec.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
