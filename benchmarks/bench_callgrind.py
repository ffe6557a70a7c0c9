"""Benchmark: instructions per ``step_prepared`` on the host (valgrind's callgrind), the current
generator beside the previous code, in one run (issue 35 item 1, docs/performance.md "Speed").

Usage::

    python benchmarks/bench_callgrind.py [--steps 4000] [--record]

Section 4's double module, in both reference forms (compiled, as the issue measured it, and at
run time, the committed modules' form), built with the latency harness of codegen.harness (gcc,
the strict flags and -O3) and run under ``valgrind --tool=callgrind`` collecting inside
``step_prepared`` only (the kernel included): its instructions per step, for

- the current generator;
- the same sources built with ``-D<PREFIX>_CHECK_EVERY_INPUT=1`` (every input checked before the
  kernel, as under a value-changing flag);
- the previous code: the generator of commit :data:`PREVIOUS` (before issue 35's checks),
  extracted with ``git archive`` and run in a subprocess (not run, and said so, without git).

Goal (issue 35): the current step at most :data:`GOAL_INSTRUCTIONS` per step with every check
kept.  Instruction counts do not depend on the machine's load.  Prints a table and one JSON
line (``--record`` keeps it for ``benchmarks/tables.py``); exit status 1 when the goal is missed.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from codegen import OPT_FLAGS, STRICT_FLAGS  # noqa: E402

from benchmarks.record import Recorder, add_record_option  # noqa: E402

#: Issue 35's goal: Section 4's step_prepared (compiled reference) at most this many
#: instructions per step with all checks (the count before issue 24's prepared-block check).
GOAL_INSTRUCTIONS = 2570
#: The last commit before issue 35's checks (the prepared block's tag and every input checked
#: before the kernel, CasADi's null tests in the kernels).
PREVIOUS = "74be0f4"
REPO = Path(__file__).resolve().parents[1]
FORMS = ("compiled", "runtime")
#: Writes the module of one reference form and its latency program (``latency.c``, which
#: follows the module's own prepared-block layout) with the generator found first on sys.path:
#: the previous commit's tree, the subprocess's working directory, or this one.
_GENERATE = """
import sys
from pathlib import Path
from codegen.harness import latency_harness_source
from fjrm_cg import build_controller
from fjrm_cg.studies.cmodule import controller_module_spec, generate_controller_module
from symbolic import ScenarioParams
form, out, steps = sys.argv[1], Path(sys.argv[2]), int(sys.argv[3])
sc = ScenarioParams.section4()
controller = build_controller("dnismco", sc, reference=form)
generate_controller_module(controller, sc, out)
y0 = list(sc.initial.vector) + ([0.0] * (3 * sc.n) if controller.reference_inputs else [])
(out / "latency.c").write_text(latency_harness_source(controller_module_spec(controller, sc), y0,
                                                      iterations=steps, batches=1, prepared=True))
"""


def sources(tree: Path, form: str, out: Path, steps: int) -> Path:
    """The module and latency program of ``form`` made by the generator of ``tree``."""
    subprocess.run([sys.executable, "-c", _GENERATE, form, str(out), str(steps)], cwd=tree, check=True,
                   capture_output=True, text=True)
    return out


def program(src: Path, flags: tuple[str, ...]) -> Path:
    """The latency program of the module in ``src``, built with ``flags`` added."""
    exe = src / f"latency{len(flags)}"
    subprocess.run(["gcc", *STRICT_FLAGS, *OPT_FLAGS, *flags, "-I", str(src), str(src / "latency.c"),
                    str(src / "fjrm_dnismco.c"), str(src / "fjrm_dnismco_kernels.c"), "-o", str(exe), "-lm"],
                   check=True)
    return exe


def per_step(exe: Path, steps: int) -> float:
    """Instructions per step_prepared call (inclusive) under callgrind."""
    out = exe.with_suffix(".callgrind")
    subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}",
                    "--toggle-collect=fjrm_dnismco_step_prepared", str(exe)],
                   check=True, capture_output=True, text=True)
    totals = re.search(r"^(?:summary|totals): (\d+)", out.read_text(), re.MULTILINE)
    if totals is None:
        raise RuntimeError(f"{out}: no callgrind totals")
    return int(totals.group(1)) / steps


def previous_tree(work: Path) -> tuple[Path | None, str]:
    """The tree of :data:`PREVIOUS` (``git archive``), or (None, why not)."""
    if shutil.which("git") is None:
        return None, "git not installed"
    tree = work / "previous-tree"
    archive = work / "previous.tar"
    proc = subprocess.run(["git", "-C", str(REPO), "archive", "-o", str(archive), PREVIOUS],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        return None, f"git archive {PREVIOUS}: {proc.stderr.strip() or 'failed'}"
    with tarfile.open(archive) as tar:
        tar.extractall(tree, filter="data")
    return tree, ""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_record_option(parser)
    parser.add_argument("--steps", type=int, default=4000, help="step_prepared calls counted per row (default 4000)")
    args = parser.parse_args()
    if shutil.which("valgrind") is None:
        print("valgrind not installed: no instruction counts (not run)", file=sys.stderr)
        return 2
    rec = Recorder("callgrind", record=args.record)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        prev_tree, why = previous_tree(work)
        for form in FORMS:
            src = sources(REPO, form, work / f"now-{form}", args.steps)
            rows.append((form, "issue 35: the inputs an output may hide checked first, the rest on a failure",
                         per_step(program(src, ()), args.steps), ""))
            rows.append((form, "every input checked first (-DFJRM_DNISMCO_CHECK_EVERY_INPUT=1)",
                         per_step(program(src, ("-DFJRM_DNISMCO_CHECK_EVERY_INPUT=1",)), args.steps), ""))
            prev = sources(prev_tree, form, work / f"previous-{form}", args.steps) if prev_tree else None
            rows.append((form, f"the previous code (generator of {PREVIOUS})",
                         per_step(program(prev, ()), args.steps) if prev else None, why))
    print("| reference | step_prepared | instructions / step |")
    print("| --- | --- | ---: |")
    for form, label, count, why in rows:
        print(f"| {form} | {label} | {f'{count:,.0f}' if count is not None else f'not run: {why}'} |")
    now = rows[0][2]
    met = now <= GOAL_INSTRUCTIONS
    print(f"goal: the compiled form's step at most {GOAL_INSTRUCTIONS:,} instructions: "
          f"{now:,.0f}, {'met' if met else 'MISSED'}")
    rec.emit({"steps": args.steps, "goal_instructions": GOAL_INSTRUCTIONS, "previous": PREVIOUS, "met": met,
              "rows": [{"reference": f, "variant": label, "instructions_per_step": c, "not_run": why}
                       for f, label, c, why in rows]})
    rec.close()
    return 0 if met else 1


if __name__ == "__main__":
    raise SystemExit(main())
