"""Benchmark: the controller's step on the emulated targets (issue 23 item 3).

Usage::

    python benchmarks/bench_emulate.py [--record] [--steps 1000]

The Section 4 DNISMCO module's ``step_prepared`` linked at fixed addresses (zig cc) and run in
unicorn from seeded states (fjrm_cg/studies/target_emulation.py), compared with the host build (gcc) of
the same sources at every step: on the Cortex-M4 built without its FPU (soft float, the
"cortex-m4f" target before issue 23), on the Cortex-M4F with compiler_rt's sinf, cosf, expf (the
target's libm), on the Cortex-M4F with the float module's own single-precision functions, and
the double module on aarch64 (musl's libm); in the committed modules' form (the reference at
run time), and for comparison with the compiled reference and baked.  Prints instructions and estimated cycles per step
(codegen/emulate.py's Cortex-M4 model), the time at 168 MHz, the stack's high-water mark and the
bit comparison, one JSON line per row.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from dataclasses import asdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from codegen.cross import TARGETS, zig_command  # noqa: E402
from fjrm_cg import build_controller  # noqa: E402
from fjrm_cg.studies.cmodule import SHIPPED_REFERENCE  # noqa: E402
from fjrm_cg.studies.target_emulation import SOFT_FLOAT_M4, emulated_run  # noqa: E402
from symbolic import ScenarioParams  # noqa: E402

from benchmarks.record import Recorder, add_record_option  # noqa: E402

#: The clock the step's time is stated at [MHz] (an STM32F4's), and the goal [us]: issue 35's
#: (issue 23's was 40 us).
MHZ, GOAL_US = 168.0, 25.0

#: (label, target, real, math, reference form, baked).  The committed modules' form is the
#: reference at run time (SHIPPED_REFERENCE); one row keeps the compiled reference (the
#: sinusoid evaluated in the step) for comparison.  The goal is the runtime-parameter float
#: step with the own math in the shipped form.
ROWS = (("soft float (no FPU)", SOFT_FLOAT_M4, "float", "libm", SHIPPED_REFERENCE, False),
        ("FPU, compiler_rt math", TARGETS["cortex-m4f"], "float", "libm", SHIPPED_REFERENCE, False),
        ("FPU, own single-precision math", TARGETS["cortex-m4f"], "float", "own", SHIPPED_REFERENCE, False),
        ("FPU, own single-precision math", TARGETS["cortex-m4f"], "float", "own", "compiled", False),
        ("FPU, own single-precision math", TARGETS["cortex-m4f"], "float", "own", SHIPPED_REFERENCE, True),
        ("double, musl libm", TARGETS["aarch64-linux-musl"], "double", "own", SHIPPED_REFERENCE, False))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_record_option(parser)
    parser.add_argument("--steps", type=int, default=1000, help="steps compared per row (default 1000)")
    args = parser.parse_args()
    if zig_command() is None:
        print("zig cc not installed: pip install 'fjrm-cg[cross]'", file=sys.stderr)
        return 2
    rec = Recorder("emulate", record=args.record)
    sc = ScenarioParams.section4()
    controllers = {form: build_controller("dnismco", sc, reference=form) for form in {row[4] for row in ROWS}}
    with tempfile.TemporaryDirectory() as tmp:
        runs = [(label, form, baked, emulated_run(controllers[form], sc, target, real, Path(tmp) / str(k), math=math,
                                                  steps=args.steps, baked=baked))
                for k, (label, target, real, math, form, baked) in enumerate(ROWS)]
    print("| module | target, math | instructions / step | cycles / step | us at 168 MHz | stack [B] (bound) "
          "| vs host |")
    print("| --- | --- | ---: | ---: | ---: | ---: | --- |")
    for label, form, baked, r in runs:
        us = f"{r.microseconds(MHZ):.1f}" if r.cycles[0] else "-"
        print(f"| {r.real}{', baked' if baked else ''} | {r.target}: {label}, {form} reference | "
              f"{r.instructions[0]:,.0f} | {r.cycles[0]:,.0f} | {us} | "
              f"{r.stack:,} ({r.stack_bound:,}) | {r.max_ulp:g} ulp, rel. {r.max_rel:.1e} |")
    for (label, form, baked, r), row in zip(runs, ROWS):
        goal = row[2] == "float" and row[3] == "own" and form == SHIPPED_REFERENCE and not baked
        rec.emit({"row": label, "reference": form, "baked": baked, "goal_row": goal, "mhz": MHZ, "goal_us": GOAL_US,
                  **asdict(r)})
    rec.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
