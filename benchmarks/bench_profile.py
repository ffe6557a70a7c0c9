"""Benchmark: where the DNISMCO step's work goes, term by term, and what the step costs on the
emulated Cortex-M4F (issue 35 item 3, docs/performance.md "Where the step's work goes").

Usage::

    python benchmarks/bench_profile.py [--record]

For Section 4 and the Franka Panda (``examples/panda.toml``), with the reference at run time
as in the committed modules: the operations of the sampled step by term (:mod:`fjrm_cg.studies.step_profile`: SX instructions with CSE on, each charged to
the first term that needs it, parameter-only work left out), the module step's own count, and
the single-precision module's step on the emulated Cortex-M4F at :data:`MHZ` MHz (zero-wait
model; not run, and said so, without zig, unicorn or pyelftools).  Goal (issue 35): the
Panda's float step at most :data:`PANDA_GOAL_US`; exit status 1 when missed.  Operation counts
and emulated cycles do not depend on the machine's load.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from codegen.cross import TARGETS  # noqa: E402
from fjrm_cg import build_controller  # noqa: E402
from fjrm_cg.io.scenario_file import read_scenario  # noqa: E402
from fjrm_cg.studies.cmodule import SHIPPED_REFERENCE  # noqa: E402
from fjrm_cg.studies.codegen_study import require_cross_tools  # noqa: E402
from fjrm_cg.studies.step_profile import step_profile  # noqa: E402
from symbolic import ParameterError, ScenarioParams  # noqa: E402

from benchmarks.record import Recorder, add_record_option  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
MHZ = 168.0
#: How the M4F profile groups the image's functions (the first pattern a name contains).
FUNCTION_GROUPS = (("own math (sinf, cosf, expf, ...)", "mathf_"), ("the kernels", "_kernels"),
                   ("the kernels", "_k_"), ("finiteness checks", "finite"),
                   ("the API's own code (prepared-block tag, packing, copy-back, and the checks gcc inlined)", ""))
#: Issue 35: the Panda's float step on the M4F at 168 MHz, zero-wait model.
PANDA_GOAL_US = 100.0


def m4f_step(scenario: ScenarioParams, work: Path) -> tuple[dict | None, str]:
    """The float module's emulated step on the Cortex-M4F (instructions, cycles, us), or why not."""
    try:
        require_cross_tools("bench_profile", (TARGETS["cortex-m4f"],))
    except ParameterError as exc:
        return None, str(exc)
    # lazy: the emulation study loads the cross tool chain, which the profile itself does not need
    from fjrm_cg.studies.target_emulation import emulated_run
    r = emulated_run(build_controller("dnismco", scenario, reference=SHIPPED_REFERENCE), scenario,
                     TARGETS["cortex-m4f"], "float", work, points=2, steps=20, by_function=True)
    groups: dict[str, list[float]] = {}
    for name, n_instr, n_cycles in r.by_function:
        group = next(label for label, pattern in FUNCTION_GROUPS if pattern in name)
        acc = groups.setdefault(group, [0.0, 0.0])
        acc[0] += n_instr
        acc[1] += n_cycles
    return {"instructions": r.instructions[0], "cycles": r.cycles[0], "us": r.cycles[0] / MHZ,
            "max_ulp": r.max_ulp, "functions": [list(f) for f in r.by_function],
            "groups": [[label, i, c] for label, (i, c) in sorted(groups.items(), key=lambda kv: -kv[1][0])]}, ""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_record_option(parser)
    args = parser.parse_args()
    rec = Recorder("profile", record=args.record)
    cases = (("section4", "Section 4 (2 joints)", ScenarioParams.section4()),
             ("panda", "Franka Panda (7 joints)", read_scenario(REPO / "examples" / "panda.toml")))
    met = True
    with tempfile.TemporaryDirectory() as tmp:
        for key, label, sc in cases:
            pr = step_profile(sc, name=key, reference=SHIPPED_REFERENCE)     # the form the M4F runs
            m4f, why = m4f_step(sc, Path(tmp) / key)
            print(f"{label}: {pr.profiled:,} operations per step by term ({pr.module:,} in the module's step, "
                  "limits included)")
            for name, eq, cost in pr.terms:
                ops = ", ".join(f"{v} {k}" for k, v in sorted(cost.by_op.items()))
                print(f"  {name:48s} {eq:30s} {cost.operations:6,d} {100 * cost.operations / pr.profiled:5.1f} %"
                      + (f"  ({ops})" if ops else ""))
            print("  Cortex-M4F float step: " + (f"{m4f['instructions']:,.0f} instructions, {m4f['cycles']:,.0f} "
                                                   f"cycles = {m4f['us']:.1f} us at {MHZ:g} MHz, {m4f['max_ulp']:g} ulp"
                                                   if m4f else f"not run: {why}"))
            for label_g, n_instr, n_cycles in (m4f or {}).get("groups", []):
                print(f"    {label_g:60s} {n_instr:8,.0f} instructions {n_cycles:8,.0f} cycles "
                      f"{100 * n_cycles / m4f['cycles']:5.1f} %")
            if key == "panda" and m4f is not None:
                met = m4f["us"] <= PANDA_GOAL_US
                print(f"goal: the Panda's float step at most {PANDA_GOAL_US:g} us: {m4f['us']:.1f}, "
                      f"{'met' if met else 'MISSED'}")
            rec.emit({"case": key, "label": label, "n": pr.n, "profiled": pr.profiled, "module": pr.module,
                      "terms": [{"term": name, "equations": eq, "operations": c.operations, "by_op": dict(c.by_op)}
                                for name, eq, c in pr.terms],
                      "m4f": m4f, "not_run": why, "mhz": MHZ,
                      "goal_us": PANDA_GOAL_US if key == "panda" else None})
    rec.close()
    return 0 if met else 1


if __name__ == "__main__":
    raise SystemExit(main())
