"""Benchmark: the generated C controller's closed loop through MuJoCo against the project's own
sampled-data loop (the module's demo), both compiled C, in one run (issue 34, docs/mujoco.md).

Usage::

    python benchmarks/bench_mujoco.py [--T 10] [--repeats 3] [--record]

For the Section 4 chain and the Panda (examples/): both programs built once (``fjrm-cg
mujoco``'s own, :func:`fjrm_cg.studies.mujoco_study.build_loops`), then each run over T at the
scenario's Ts, the best wall time of ``--repeats``, samples per second, and the MuJoCo loop's
time as a multiple of the project's.  The peer is the project's loop; there is no goal: MuJoCo
steps a general engine (its forward dynamics four times per RK4 step) where the demo calls one
fused CasADi kernel, and the figure says what a user's MuJoCo run costs.  Prints one JSON line
(``--record`` keeps it for ``benchmarks/tables.py``).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fjrm_cg import build_controller  # noqa: E402
from fjrm_cg.io.outputs import write_text_atomic  # noqa: E402
from fjrm_cg.io.scenario_file import read_scenario  # noqa: E402
from fjrm_cg.run.demo_run import DemoRun  # noqa: E402
from fjrm_cg.run.mujoco_model import mujoco_model  # noqa: E402
from fjrm_cg.studies.cmodule import SHIPPED_REFERENCE  # noqa: E402
from fjrm_cg.studies.mujoco_study import arm_urdf_text, build_loops  # noqa: E402

from benchmarks.record import Recorder, add_record_option  # noqa: E402

_EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
ARMS = ("section4.toml", "panda.toml")


def _best(exe: Path, T: float, cwd: Path, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        started = time.perf_counter()
        with DemoRun(exe, T, cwd=cwd) as run:
            for _block in run.blocks():
                pass
        if run.status != 0:
            raise RuntimeError(f"{exe} stopped with status {run.status}: {run.stderr.strip()[-300:]}")
        best = min(best, time.perf_counter() - started)
    return best


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--T", type=float, default=10.0, help="horizon [s] (default 10)")
    parser.add_argument("--repeats", type=int, default=3, help="runs of each program, the best kept (default 3)")
    add_record_option(parser)
    args = parser.parse_args()
    rec = Recorder("mujoco", record=args.record)
    arms = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in ARMS:
            scenario = dataclasses.replace(read_scenario(_EXAMPLES / name), T=args.T)
            model = mujoco_model(scenario, arm_urdf_text(scenario, _EXAMPLES))
            work = Path(tmp) / name
            write_text_atomic(work / "model.xml", model.xml)
            programs = build_loops(build_controller(scenario.controller, scenario, reference=SHIPPED_REFERENCE),
                                   scenario, model, work / "build")
            mj = _best(programs.mujoco, args.T, work, args.repeats)
            ours = _best(programs.project, args.T, work, args.repeats)
            samples = round(args.T / scenario.Ts)
            arms.append({"arm": name.removesuffix(".toml"), "n": scenario.n, "Ts": scenario.Ts, "samples": samples,
                         "mujoco_s": round(mj, 4), "project_s": round(ours, 4),
                         "mujoco_samples_per_s": round(samples / mj), "project_samples_per_s": round(samples / ours),
                         "ratio": round(mj / ours, 3)})
    rec.emit({"T": args.T, "repeats": args.repeats, "arms": arms})
    rec.close()
    for a in arms:
        print(f"{a['arm']}: MuJoCo loop {a['mujoco_s']:.3f} s, the project's loop {a['project_s']:.3f} s over T = "
              f"{args.T:g} s ({a['samples']:,} samples); MuJoCo {a['ratio']:.2f}x", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
