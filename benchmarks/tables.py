"""The docs' benchmark tables, rendered from the recorded runs (``benchmarks/results``).

Usage::

    python benchmarks/tables.py            # rewrite every marked block from the results
    python benchmarks/tables.py --check    # exit 1 if a marked block differs from its rendering

A block in ``README.md`` or ``docs/*.md`` between ``<!-- bench:KEY -->`` and
``<!-- /bench:KEY -->`` is what :data:`RENDERERS` [KEY] makes of the benchmark's results
file, which ``python benchmarks/bench_<name>.py --record`` writes; each table ends with the
command, date, machine and commit of the run (docs/performance.md "How these tables are
made").  tests/benchmarks/test_bench_tables.py runs the check, so a typed number cannot stay.
"""

from __future__ import annotations

import argparse
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Callable

if not __package__:      # run as a script (python benchmarks/tables.py): the repository's root
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.record import RESULTS_DIR, read_results  # noqa: E402
from fjrm_cg.io.outputs import write_text_atomic  # noqa: E402

__all__ = ["RENDERERS", "TablesError", "doc_files", "render_text", "stale_blocks", "update_docs"]

_REPO = Path(__file__).resolve().parents[1]
_MARKER = re.compile(r"<!-- bench:(?P<key>[a-z0-9_.]+) -->(?P<body>.*?)<!-- /bench:(?P=key) -->", re.S)
#: Anything that looks like a marker, well formed or not: each must belong to a block above.
_TOKEN = re.compile(r"<!--\s*/?\s*bench\s*:[^>]*?-->|<!--\s*/?\s*bench\s*:", re.I)


class TablesError(ValueError):
    """A marker without a renderer, or a renderer without its results."""


@dataclass(frozen=True)
class Renderer:
    """How one marked block is made: the benchmark whose results it reads, and the function
    from (provenance, measurements) to the block's text; ``inline`` blocks are a few words in
    a sentence, the others a table on lines of their own."""

    benchmark: str
    render: Callable[[dict, list[dict]], str]
    inline: bool = False


def _provenance(meta: dict) -> str:
    return (f"Measured by `{meta['command']}` on {meta['date']} ({meta['cpu']}, {meta['cores']} cores, "
            f"Python {meta['python']}, commit {meta['commit']}).")


def _table(header: list[str], rows: list[list[str]], align: list[str] | None = None) -> str:
    align = align or ["---"] * len(header)
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join(align) + " |"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _goal(value: float, goal: float, *, at_most: bool, unit: str) -> str:
    met = value <= goal if at_most else value >= goal
    return f"{'<=' if at_most else '>='} {goal:g}{unit}: {'met' if met else '**missed**'}"


def _only(lines: list[dict], benchmark: str) -> dict:
    if len(lines) != 1:
        raise TablesError(f"{benchmark}: expected one measurement line, the results hold {len(lines)}")
    return lines[0]


def _step_ops(meta: dict, lines: list[dict]) -> str:
    r = _only(lines, "step_latency")
    rows = [[c["function"], f"{c['total']:,}", str(c["exp"]), str(c["expm1"]), str(c["div"])] for c in r["op_counts"]]
    return _table(["SX Function", "operations", "exp", "expm1", "div"], rows,
                  ["---", "---:", "---:", "---:", "---:"]) + "\n\n" + _provenance(meta)


def _step_latency(meta: dict, lines: list[dict]) -> str:
    r = _only(lines, "step_latency")
    c = r["step_prepared_ns"]
    py = r["casadi_python_ns"]

    def goal(ns: float, kind: str) -> str:       # issue 10's goals as ratios to the CasADi call of the same run
        if f"{kind}_goal_ratio" in r:
            return f"the CasADi call / this {_goal(py / ns, r[f'{kind}_goal_ratio'], at_most=False, unit='x')}"
        return _goal(ns, r[f"{kind}_goal_ns"], at_most=True, unit=" ns")     # a record before the ratios
    rows = [
        ["generated C, `step_prepared` (runtime parameters, prepared once), -O3", f"{c:.0f}", goal(c, "runtime")],
        ["generated C, baked parameters, -O3", f"{r['baked_ns']:.0f}", goal(r["baked_ns"], "baked")],
        ["generated C, `step` (p checked and prepared on every call), -O3", f"{r['step_ns']:.0f}", ""],
        ["CasADi Function called from Python", f"{r['casadi_python_ns']:,.0f} ({r['casadi_python_ns'] / c:,.0f}x)", ""],
        ["numpy oracle (Python)", f"{r['numpy_oracle_ns']:,.0f} ({r['numpy_oracle_ns'] / c:,.0f}x)", ""],
    ]
    note = (f"The C programs run in turn, {r['rounds']} rounds of {r['batches']} batches x "
            f"{r['iterations']:,} steps; the median of the rounds' medians.")
    return _table(["implementation", "ns per step", "goal"], rows, ["---", "---:", "---"]) + "\n\n" + note + " " \
        + _provenance(meta)


def _step_prepared_inline(meta: dict, lines: list[dict]) -> str:
    return f"{_only(lines, 'step_latency')['step_prepared_ns']:.0f} ns ({meta['cpu']})"   # an absolute time names its CPU


def _reproduce(meta: dict, lines: list[dict]) -> str:
    rows = [[str(r["run"]), f"{r['wall_s']:.1f}", f"{r['simulations_s']:.1f}", f"{r['compile_s']:.1f}",
             f"{r['crosscheck_s']:.1f}" + ("" if r["crosscheck_passed"] else " (FAILED)"), f"{r['figures_s']:.1f}",
             "met" if r["target_met"] else "**missed**"] for r in lines]
    met = sum(r["target_met"] for r in lines)
    target = lines[0]["target_s"]
    return (_table(["run", "wall [s]", "simulations [s]", "of which generation + gcc, summed [s]",
                    "C regeneration + cross-check [s]", "figures [s]", f"goal <= {target:g} s"], rows,
                   ["---:", "---:", "---:", "---:", "---:", "---:", "---"])
            + f"\n\nGoal met in {met} of {len(lines)} runs, each with a fresh compile cache and "
              f"{lines[0]['workers']} workers; the cross-check passed in every run: "
              f"{'yes' if all(r['crosscheck_passed'] for r in lines) else 'NO'}. " + _provenance(meta))


def _reproduce_inline(meta: dict, lines: list[dict]) -> str:
    walls = [r["wall_s"] for r in lines]
    lo, hi = min(walls), max(walls)
    span = f"{lo:.1f} s" if f"{lo:.1f}" == f"{hi:.1f}" else f"{lo:.1f}-{hi:.1f} s"
    return f"{span} ({meta['cpu']})"      # an absolute time names its CPU (AMD EPYC vs Intel Xeon: 2.5x apart)


def _tune(meta: dict, lines: list[dict]) -> str:
    r = _only(lines, "tune")
    rows = [[f"sample {k}" if k else "actual", ", ".join(f"{v:.3e}" for v in t), f"{tau:.3g}"]
            for k, (t, tau) in enumerate(zip(r["tails"], r["max_abs_tau"]))]
    hand = ", ".join(f"{v:.3g}" for v in r["hand_tuned_tail"])
    return (_table(["plant", "tail max abs e per joint [rad]", "max abs tau [N m]"], rows, ["---", "---:", "---:"])
            + f"\n\n{r['evaluations']} candidates over {r['plants']} plants; `fjrm-cg tune` took {r['wall_s']:.1f} s "
              f"(goal {_goal(r['wall_s'], r['target_s'], at_most=True, unit=' s')}; the tuner itself {r['tuner_s']:.1f} s); "
              f"one `simulate` of the same file in the same run {r['simulate_s']:.1f} s. Gains at least the "
              f"hand-tuned ones ({hand} rad) within the limit on every plant: {'yes' if r['gains_good'] else 'NO'}. "
            + _provenance(meta))


def _certify(meta: dict, lines: list[dict]) -> str:
    label = {"section4": "Section 4", "panda": "`examples/panda.toml` (URDF, joint-limit box)"}

    def interval(r: dict, which: str) -> list[str]:
        ci = r[which]
        return [f"[{ci['lo']:.9g}, {ci['hi']:.9g}]" + (" (capped: " + ("box budget" if "budget" in ci["method"] else "time cap") + ")" if ci["capped"] else ""), f"{ci['rel_width']:.1e}"]

    rows = []
    for r in lines:
        v = r["verdicts"]
        width_goal = "" if r["width_goal"] is None else _goal(
            max(r["lambda_min"]["rel_width"], r["lambda_max"]["rel_width"]), r["width_goal"], at_most=True, unit="")
        rows.append([label.get(r["scenario"], f"`examples/{r['scenario']}.toml`") + f", n = {r['n']}",
                     *interval(r, "lambda_min"), *interval(r, "lambda_max"), width_goal,
                     f"{v['proven holds']} / {v['proven violated']} / {v['undecided']}"
                     + (f" ({r['gain_sets']} gain sets)" if r["gain_sets"] > 1 else ""),
                     "yes" if r["lambda_min"]["inside"] and r["lambda_max"]["inside"] else "NO",
                     f"{r['certify_s']:.1f} ({r['search_s']:.1f})"])
    first = lines[0] if lines else {}
    cap = (f"box budget {first['max_boxes']} per extreme" if first.get("max_boxes") is not None
           else f"time cap {first.get('time_cap_s') or 0:g} s per extreme")
    return (_table(["scenario", "lambda_min(M) certified", "width", "lambda_max(M) certified", "width",
                    "width goal", "proven holds / violated / undecided", "searched inside", "wall [s] (searched)"],
                   rows, ["---", "---", "---:", "---", "---:", "---", "---", "---", "---:"])
            + f"\n\nEach `fjrm-cg verify --only conditions --certify [--scenario FILE]` ({cap}), beside the same command without `--certify` (the searched lambda(M)) in the same run; "
              "verdicts over the evaluable conditions of every gain set. " + _provenance(meta))


def _sweep(meta: dict, lines: list[dict]) -> str:
    r = _only(lines, "sweep")
    rows = [["batched (the default: one simulator per batch, rebound per sample)", f"{r['batched_s']:.1f}",
             f"{r['runs_per_s']:.2f}", _goal(r["runs_per_s"], r["goal_runs_per_s"], at_most=False, unit=" runs/s")],
            ["per run (`batch_size=1`, the peer)", f"{r['per_run_s']:.1f}", f"{r['per_run_runs_per_s']:.2f}", ""]]
    return (_table([f"`sweep --controller dnismco --n {r['n']} --T {r['T']:g}`", "wall [s]", "runs/s", "goal"], rows,
                   ["---", "---:", "---:", "---"])
            + f"\n\nRows of the two sweeps identical: {'yes' if r['identical'] else 'NO'}. " + _provenance(meta))


def _simulator(meta: dict, lines: list[dict]) -> str:
    r = _only(lines, "simulator")
    numpy_run = r["steps"] / r["numpy_steps_per_s"]
    rows = [["compiled simulator (C, -O3)", f"{r['compiled_steps_per_s']:,.0f}",
             f"{r['run_s']:.3f} s (< {r['wall_target_s']:g} s: {'met' if r['run_s'] < r['wall_target_s'] else '**missed**'})"],
            ["plain-numpy oracle (Python RK4 loop)", f"{r['numpy_steps_per_s']:,.0f}", f"(about {numpy_run:,.0f} s)"],
            ["ratio", f"{r['ratio']:,.0f}x ({_goal(r['ratio'], r['ratio_target'], at_most=False, unit='x')})", ""]]
    return (_table(["", "steps/s", f"{r['steps']:,}-step run (10 s)"], rows, ["---", "---:", "---"])
            + f"\n\nBest of {r['repeats']} runs each; the numpy loop over {r['numpy_steps']:,} steps. Building "
              f"the symbolic model, generating the C and compiling it: {r['build_s']:.1f} s; the same with the "
              f"library in the compile cache: {r['cached_build_s']:.2f} s. " + _provenance(meta))


_SCALING = ("rk4_step_instructions", "c_step_instructions", "simulator_compile_s", "steps_per_s", "c_step_ns")


def _scaling(meta: dict, lines: list[dict]) -> str:
    rows_in = [r for r in lines if "n" in r]
    fits = [r["growth_exponent"] for r in lines if "growth_exponent" in r]
    if len(fits) != 1:
        raise TablesError("scaling: the results hold no growth-exponent line")
    fit = fits[0]
    rows = [[str(r["n"]), f"{r['rk4_step_instructions']:,}", f"{r['c_step_instructions']:,}", str(r["controller_state"]),
             f"{r['simulator_compile_s']:.1f}", f"{r['steps_per_s']:,.0f}", f"{r['c_step_ns']:.0f}"] for r in rows_in]
    rows.append(["growth exponent", f"{fit[_SCALING[0]]:.2f}", f"{fit[_SCALING[1]]:.2f}", "-",
                 *(f"{fit[k]:.2f}" for k in _SCALING[2:])])
    return (_table(["n", "RK4 step instr.", "C step instr.", "controller state", "sim. gen+gcc [s]", "sim. steps/s",
                    "C step [ns]"], rows, ["---", "---:", "---:", "---:", "---:", "---:", "---:"])
            + "\n\n" + _provenance(meta))


def _targets(meta: dict, lines: list[dict]) -> str:
    rows = [[r["module"], r["target"], f"{r['text']:,}", str(r["data"]), str(r["bss"]),
             f"{r['worst_frame']['bytes']:,} (`{r['worst_frame']['function']}`)"] for r in lines]
    return (_table(["module", "target", "text [B]", "data [B]", "bss [B]", "worst stack frame [B]"], rows,
                   ["---", "---", "---:", "---:", "---:", "---"]) + "\n\n" + _provenance(meta))


def _m4f_float_inline(lines: list[dict]) -> str:
    (r,) = [x for x in lines if x["module"] == "float" and x["target"] == "cortex-m4f"]
    return f"{r['text'] / 1000:.0f} kB"


def _emulate(meta: dict, lines: list[dict]) -> str:
    rows = []
    for r in lines:
        us = r["cycles"][0] / r["mhz"]
        goal = r.get("goal_row", r["real"] == "float" and r["math"] == "own")
        form = f", {r['reference']} reference" if "reference" in r else ""
        rows.append([r["real"] + (", baked" if r.get("baked") else ""), f"{r['target']}, {r['row']}{form}",
                     f"{r['instructions'][0]:,.0f} ({r['instructions'][1]:,})",
                     f"{r['cycles'][0]:,.0f}" if r["cycles"][0] else "-",
                     (f"{us:.1f} ({_goal(us, r['goal_us'], at_most=True, unit=' us')})" if goal
                      else f"{us:.1f}") if r["cycles"][0] else "-",
                     f"{r['stack']:,} ({r['stack_bound']:,})",
                     (f"0 ulp" if r["max_ulp"] == 0 else f"{r['max_ulp']:g} ulp, {r['max_rel']:.1e} normwise")
                     + f", {r['steps'] - r['nonzero_steps']:,} of {r['steps']:,} steps OK"])
    return (_table(["module", "target, math", "instructions / step, mean (max)", "cycles / step (model)",
                    "us at 168 MHz", "stack [B] (bound)", "vs the host build"], rows,
                   ["---", "---", "---:", "---:", "---", "---:", "---"]) + "\n\n" + _provenance(meta))


def _mathf(meta: dict, lines: list[dict]) -> str:
    rows = [[f"`{r['function']}f`", f"[{min(r['lo'], r['hi']):g}, {max(r['lo'], r['hi']):g}]",
             f"{r['count']:,}" + ("" if r["stride"] == 1 else f" (every {r['stride']}th)"), f"{r['max_ulp']:.2f}",
             f"{r['worst_x']:.9g}", f"{100 * r['correctly_rounded'] / r['count']:.2f}%"] for r in lines]
    return (_table(["function", "range", "floats", "max error [ulp]", "at x", "correctly rounded"], rows,
                   ["---", "---", "---:", "---:", "---:", "---:"]) + "\n\n" + _provenance(meta))


def _startup(meta: dict, lines: list[dict]) -> str:
    r = _only(lines, "startup")
    base = r["python_pass_s"]
    rows = [["`python -c pass` (the peer: the interpreter's own start)", f"{base:.3f}", "1.0x", ""],
            ["`fjrm-cg --help`", f"{r['help_s']:.3f}", f"{r['help_s'] / base:.1f}x",
             _goal(r["help_s"], r["goal_help_s"], at_most=True, unit=" s")],
            ["`fjrm-cg scenario --check examples/three_link.toml`", f"{r['scenario_check_s']:.3f}",
             f"{r['scenario_check_s'] / base:.1f}x",
             _goal(r["scenario_check_s"], r["goal_scenario_check_s"], at_most=True, unit=" s")]]
    heavy = ", ".join(r["help_heavy_modules"]) or "none of python-control, scipy, matplotlib"
    return (_table(["command", "wall [s]", "against the peer", "goal"], rows, ["---", "---:", "---:", "---"])
            + f"\n\nMedian of {r['repeat']} runs each, taken in turn; `--help` loaded {heavy}. " + _provenance(meta))


def _suite(meta: dict, lines: list[dict]) -> str:
    r = _only(lines, "suite")
    rows = [["`python -m pytest -p no:xdist` (the peer: one process, no xdist)", f"{r['serial_s']:.0f}", str(r["serial_passed"]), "1.00", ""],
            ["`python -m pytest` (the README's command: every core)", f"{r['parallel_s']:.0f}", str(r["parallel_passed"]),
             f"{r['ratio']:.2f}", _goal(r["ratio"], r["goal_ratio"], at_most=True, unit=" of serial")],
            ["`python -m pytest -m \"not slow\"` (the fast subset, every core)", f"{r['fast_s']:.1f}",
             str(r["fast_passed"]), f"{r['fast_s'] / r['serial_s']:.2f}",
             _goal(r["fast_s"], r["goal_fast_s"], at_most=True, unit=" s")]]
    passed = ("every test passed in all three runs" if r["all_passed"] else
              "**not every test passed in this run** (the goals count only a green run: missed)")
    return (_table(["run", "wall [s]", "passed", "of serial", "goal"], rows, ["---", "---:", "---:", "---:", "---"])
            + f"\n\n{passed}. " + _provenance(meta))


def _executors(meta: dict, lines: list[dict]) -> str:
    r = _only(lines, "executors")
    n = r["sweep_n"]
    rows = [[f"sampled-data loop, {r['nlsys_T']:g} s at Ts = {r['Ts']:g} s", f"compiled loop {r['compiled_loop_s']:.4f} s",
             f"python-control `input_output_response` on `closed_loop_nlsys` {r['nlsys_s']:.2f} s",
             f"{r['nlsys_ratio']:,.0f}x"],
            [f"`sweep --controller dnismco --n {n} --T {r['sweep_T']:g}`",
             f"default process pool {r['pool_s']:.1f} s ({n / r['pool_s']:.1f} runs/s)",
             f"local Dask cluster, 2 worker processes, {r['dask_s']:.1f} s ({n / r['dask_s']:.1f} runs/s)",
             f"{r['dask_s'] / r['pool_s']:.2f}x"]]
    return (_table(["measurement", "ours", "peer", "peer / ours"], rows)
            + f"\n\nSweep rows identical on both executors: {'yes' if r['identical'] else 'NO'}. " + _provenance(meta))


def _rbd(meta: dict, lines: list[dict]) -> str:
    r = _only(lines, "rbd")
    ns, goals = r["ns"], r["goals"]
    pin_three = ns["pin_crba"] + ns["pin_nle"] + ns["pin_gravity"]
    kernels = [("M, h, G together (vs `crba` + `nonLinearEffects` + `computeGeneralizedGravity`)", "mhg",
                pin_three, "M, h, G <= crba + nle + gravity"),
               ("M (vs `crba`)", "M", ns["pin_crba"], "M <= crba"),
               ("h = C dq + G (vs `nonLinearEffects`)", "h", ns["pin_nle"], "h <= nle"),
               ("G (vs `computeGeneralizedGravity`)", "G", ns["pin_gravity"], None),
               ("forward dynamics, unrolled L^T D L (vs `aba`)", "fd", ns["pin_aba"], "fd <= aba")]
    ckd = r.get("casadi_kin_dyn", {})
    peer = bool(ckd) and not ckd.get("not_run")
    ops = r["sx_instructions"]
    rows = []
    for label, key, pin_ns, goal in kernels:
        row = [label, f"{ns['ours_' + key]:.0f}", f"{pin_ns:.0f}", f"{ns['ours_' + key] / pin_ns:.2f}",
               "" if goal is None else f"<= 1: {'met' if goals[goal] else '**missed**'}"]
        if peer:
            sx_met = ckd["sx_goals"][f"SX {key} <= casadi_kin_dyn"]
            row += [f"{ns['ckd_' + key]:.0f}", f"{ops['rbd_' + key]:,} / {ops['ckd_' + key]:,}",
                    f"<= 1: {'met' if sx_met else '**larger**'}"]
        rows.append(row)
    header = ["kernel", "ours [ns]", f"pinocchio {r['pinocchio']} [ns]", "ours / pinocchio", "goal"]
    if peer:
        header += [f"casadi_kin_dyn {ckd['casadi_kin_dyn']} [ns]", "SX instructions, ours / casadi_kin_dyn",
                   "ours / casadi_kin_dyn SX"]
    sides = {"": "ours", "ckd_": "casadi_kin_dyn's"}
    agree = "; ".join(f"{side} " + ", ".join(f"{k} {r['agreement'][p + k]:.1e}" for k in ("M", "h", "G", "ddq"))
                      for p, side in sides.items() if p + "M" in r["agreement"])
    (tol_key,) = [k for k in goals if k.startswith("agreement <= ")]
    second = (f" casadi_kin_dyn {ckd['casadi_kin_dyn']} (pinocchio {ckd['pin']}'s algorithms on CasADi "
              f"{ckd['casadi']} SX) through our generator, gcc and flags, in the same program." if peer else
              f" casadi_kin_dyn: not run ({ckd['not_run']})." if ckd else "")
    return (_table(header, rows, ["---", "---:", "---:", "---:", "---"] + (["---:", "---:", "---"] if peer else []))
            + f"\n\nMedian ns per call over {r['batches']} batches of {r['iterations']:,} calls, the kernels in turn, "
              f"on {r['samples']:,} random states of the {r['n']} joints.{second} Against pinocchio's C++ the "
              f"generated sides agree to {agree} (max normwise relative difference; goal "
              f"{tol_key.replace('agreement ', '')}: {'met' if goals[tol_key] else '**missed**'}). "
            + _provenance(meta))


def _callgrind(meta: dict, lines: list[dict]) -> str:
    r = _only(lines, "callgrind")
    rows = [[x["reference"], x["variant"],
             f"{x['instructions_per_step']:,.0f}" if x["instructions_per_step"] is not None else f"not run: {x['not_run']}"]
            for x in r["rows"]]
    now = r["rows"][0]["instructions_per_step"]
    return (_table(["reference", "step_prepared", "instructions / step"], rows, ["---", "---", "---:"])
            + f"\n\nvalgrind's callgrind inside `step_prepared` (its kernel included) over {r['steps']:,} calls, "
              f"Section 4's double module built by gcc -O3 with the strict flags. Goal (issue 35): the compiled "
              f"form at most {r['goal_instructions']:,}: {now:,.0f}, {'met' if r['met'] else '**missed**'}. "
            + _provenance(meta))


def _profile(meta: dict, lines: list[dict]) -> str:
    blocks = []
    for r in lines:
        rows = [[t["term"], t["equations"], f"{t['operations']:,}", f"{100 * t['operations'] / r['profiled']:.1f} %",
                 ", ".join(f"{v} {k}" for k, v in sorted(t["by_op"].items()))] for t in r["terms"]]
        rows.append(["**the laws' step (no limits)**", "", f"**{r['profiled']:,}**", "100 %", ""])
        m4f = r["m4f"]
        time = (f"{m4f['instructions']:,.0f} instructions, {m4f['cycles']:,.0f} cycles = {m4f['us']:.1f} us at "
                f"{r['mhz']:g} MHz ({m4f['max_ulp']:g} ulp against the host)" if m4f else f"not run: {r['not_run']}")
        goal = (f"; goal <= {r['goal_us']:g} us: {'met' if m4f['us'] <= r['goal_us'] else '**missed**'}"
                if m4f and r.get("goal_us") else "")
        split = "; ".join(f"{label} {c:,.0f} ({100 * c / m4f['cycles']:.1f} %)" for label, _, c in m4f.get("groups", [])
                          ) if m4f else ""
        blocks.append(f"**{r['label']}**: {r['module']:,} operations in the module's step (limits included). "
                      f"Cortex-M4F float step, emulated, zero-wait model: {time}{goal}."
                      + (f" Its cycles by the image's functions (what gcc did not inline): {split}." if split else "")
                      + "\n\n"
                      + _table(["term", "equations", "operations", "share", "of which"], rows,
                               ["---", "---", "---:", "---:", "---"]))
    return "\n\n".join(blocks) + "\n\n" + _provenance(meta)


def _arm_loop(meta: dict, lines: list[dict]) -> str:
    r = _only(lines, "arm_loop")
    lp, ns = r["loops"], r["step_prepared_ns"]
    names = {"panda": "Franka Panda (URDF, 7 joints)", "planar7": "planar 7-link chain"}
    rows = []
    for key in ("panda", "planar7"):
        x = lp[key]
        compile_goal = _goal(x["compile_s"], r["compile_goal_s"], at_most=True, unit=" s") if key == "panda" else ""
        run_goal = _goal(x["run_s"], r["run_goal_s"], at_most=True, unit=" s") if key == "panda" else ""
        rows.append([names[key], f"{x['compile_s']:.1f}", compile_goal, f"{x['run_s']:.2f}", run_goal,
                     f"{x['steps_per_s']:,.0f}", f"{ns[key]:,.0f}"])
    return (_table(["closed loop", "generation + gcc [s]", "goal", f"{r['T']:g} s run [s]", "goal", "steps/s",
                    "C step_prepared [ns]"], rows, ["---", "---:", "---", "---:", "---", "---:", "---:"])
            + f"\n\nDNISMCO, dt = {r['dt']:g} s, a fresh compile cache; the run is the best of {r['repeats']}. The "
              f"controller step of the Panda's module is {r['step_growth']:.2f}x the planar chain's (median over "
              f"{r['batches']} batches of {r['iterations']:,} steps). " + _provenance(meta))


def _memory(meta: dict, lines: list[dict]) -> str:
    rows = []
    for r in lines:
        opts = " ".join(r["options"])
        rows.append([f"`{r['command']}{' ' + opts if opts else ''}`", f"{r['peer_peak_mb']:.0f}",
                     f"{r['peak_mb']:.0f}", f"{r['peak_mb'] / r['peer_peak_mb']:.2f}x", f"{r['wall_s']:.0f}",
                     str(r["exit"]), _goal(r["peak_mb"], r["goal_mb"], at_most=True, unit=" MB")])
    T, peer = lines[0]["T"], lines[0]["peer_T"]
    return (_table(["command (Section 4)", f"peak RSS at T = {peer:g} s [MB]", f"peak RSS at T = {T:g} s [MB]",
                    "growth", f"wall at T = {T:g} s [s]", "exit", "goal"], rows,
                   ["---", "---:", "---:", "---:", "---:", "---:", "---"])
            + "\n\nThe largest resident set of the process and the descendants it waited for (`os.wait4`). "
            + _provenance(meta))


def _tune_search(meta: dict, lines: list[dict]) -> str:
    rows = [[f"`examples/{r['arm']}`", f"`{r['search']}`", f"`{r.get('objective', 'tracking')}`", str(r["candidates"]),
             f"{r['start_score']:.3f}", f"{r['best_score']:.3f}",
             "-" if r["actual_tail_max_abs_e"] is None else f"{max(r['actual_tail_max_abs_e']):.2e}",
             f"{r['wall_s']:.1f}", "yes" if r["passed"] else "no"] for r in lines]
    return (_table(["arm", "search", "objective", "candidates", "start score", "best score",
                    "actual plant's tail max abs e, largest joint [rad]", "wall [s]", "every plant held"], rows,
                   ["---", "---", "---", "---:", "---:", "---:", "---:", "---:", "---"])
            + "\n\nThe score is the tuner's objective (lower is better): the worst plant's mean over joints of "
              "log10(tail max abs e / ka), with the torque's cost where the record says so (`objective`); 3 uncertain "
              "plants and the actual one, seed 0, one compile cache per arm. "
            + _provenance(meta))


def _mujoco(meta: dict, lines: list[dict]) -> str:
    r = _only(lines, "mujoco")
    rows = [[a["arm"], str(a["n"]), f"{a['samples']:,}", f"{a['mujoco_s']:.3f}", f"{a['project_s']:.3f}",
             f"{a['mujoco_samples_per_s']:,}", f"{a['project_samples_per_s']:,}", f"{a['ratio']:.2f}"] for a in r["arms"]]
    return (_table(["arm", "joints", "samples", "MuJoCo loop [s]", "project's loop [s]", "MuJoCo samples/s",
                    "project's samples/s", "MuJoCo / project's"], rows,
                   ["---", "---:", "---:", "---:", "---:", "---:", "---:", "---:"])
            + f"\n\nT = {r['T']:g} s, the best of {r['repeats']} runs of each program (its build excluded). "
            + _provenance(meta))


def _stepper(meta: dict, lines: list[dict]) -> str:
    r = _only(lines, "stepper")
    rows = [[a["arm"], str(a["n"]), f"{a['c_step_ns']:.0f} ns", f"{a['stepper_us']:.2f} us",
             f"{a['stepper_with_y_us']:.2f} us", f"{a['overhead_us']:.2f} us",
             _goal(a["overhead_us"], r["goal_overhead_us"], at_most=True, unit=" us"), f"{a['wrapper_us']:.1f} us",
             f"{a['replay_us_per_step']:.3f} us"] for a in r["arms"]]
    return (_table(["arm", "joints", "C step (bare loop)", "stepper.step", "with the y write", "overhead",
                    "goal", "per-call wrapper", "replay, per row"], rows,
                   ["---", "---:", "---:", "---:", "---:", "---:", "---", "---:", "---:"])
            + f"\n\nMedians over {r['batches']} batches of {r['calls']:,} calls (the wrapper: a twentieth of them); "
            "the module built -O3 for both. " + _provenance(meta))


def _arms(meta: dict, lines: list[dict]) -> str:
    def g(v, f=".2e"):
        return "-" if v is None else format(v, f)

    def short(label: str) -> str:       # a sensor variant's description, its zero parts left out
        return label.replace(", noise 0 rad", "").replace(", noise seed 0", "").replace(", delay 0 sample", "")

    rows, refused_shown = [], set()
    for r in lines:
        arm = f"`{r['example']}`" + (f" ({r['note']})" if r["note"] else "")
        if "refused" in r:
            # an arm the task check refuses is refused for every controller: one row, the reason once
            if arm in refused_shown:
                continue
            refused_shown.add(arm)
            reason = r["refused"].split("the task does not fit the arm: ", 1)[-1].replace(r["controller"], "it")
            rows.append([arm, "every one", f"refused (exit {r['exit']}): {reason}", "", "", "", "", "",
                         f"{r['wall_s']:.1f}"])
            continue
        what = f"`{r['controller']}`" + (" (tracking only)" if r["objective"] == "tracking" else "")
        status = "held" if r["passed"] else f"exit {r['exit']}: {r['status']}"
        worst = short(r["worst_run"]) + ("" if r["worst_status"] == "ok" else f" ({r['worst_status']})")
        rows.append([arm, what, status, g(r.get("tail_max_abs_e")), g(r.get("peak_over_limit"), ".2f"),
                     g(r.get("tail_tv_over_limit_per_s"), ".3g"), g(r.get("at_limit_s"), ".3g"), worst,
                     f"{r['wall_s']:.1f}"])
    first = lines[0]
    return (_table(["arm", "controller", "every run", "tail max abs e [rad]", "peak abs tau / limit",
                    "tail tau variation / limit [1/s]", "at the limit [s]", "worst run", "tune wall [s]"], rows,
                   ["---", "---", "---", "---:", "---:", "---:", "---:", "---", "---:"])
            + f"\n\nEach row is one `fjrm-cg tune --controller C` at {first['evaluations']} candidates over the actual "
              f"plant and {first['plants']} uncertain ones (seed 0, Nelder-Mead), its wall time with its compiles; "
              "the measures are the actual plant's run at the tuned gains, each the largest joint's; \"every run\" "
              "says whether every plant (and sensor variant) held the constraint with no tail time at the limit; "
              "\"worst run\" is the plant and sensor variant of the tuned gains' highest score. The SO-101 rows run "
              "the sampled-data loop at Ts = 1 ms with its declared sensors and `--sensor-variants` (five runs per "
              "plant); the others the continuous loop. " + _provenance(meta))


#: Marker key -> renderer.  A key names its benchmark; ``.suffix`` keys are other views of it.
RENDERERS: MappingProxyType[str, Renderer] = MappingProxyType({
    "step_latency": Renderer("step_latency", _step_latency),
    "step_latency.ops": Renderer("step_latency", _step_ops),
    "step_latency.prepared": Renderer("step_latency", _step_prepared_inline, inline=True),
    "reproduce": Renderer("reproduce", _reproduce),
    "reproduce.wall": Renderer("reproduce", _reproduce_inline, inline=True),
    "tune": Renderer("tune", _tune),
    "tune.wall": Renderer("tune", lambda meta, lines: f"{_only(lines, 'tune')['wall_s']:.1f} s ({meta['cpu']})",
                          inline=True),
    "sweep": Renderer("sweep", _sweep),
    "certify": Renderer("certify", _certify),
    "simulator": Renderer("simulator", _simulator),
    "scaling": Renderer("scaling", _scaling),
    "targets": Renderer("targets", _targets),
    "emulate": Renderer("emulate", _emulate),
    "mathf": Renderer("mathf", _mathf),
    "executors": Renderer("executors", _executors),
    "startup": Renderer("startup", _startup),
    "suite": Renderer("suite", _suite),
    "rbd": Renderer("rbd", _rbd),
    "callgrind": Renderer("callgrind", _callgrind),
    "profile": Renderer("profile", _profile),
    "arm_loop": Renderer("arm_loop", _arm_loop),
    "memory": Renderer("memory", _memory),
    "tune_search": Renderer("tune_search", _tune_search),
    "arms": Renderer("arms", _arms),
    "mujoco": Renderer("mujoco", _mujoco),
    "stepper": Renderer("stepper", _stepper),
    "targets.m4f_float": Renderer("targets", lambda meta, lines: _m4f_float_inline(lines), inline=True),
})


def doc_files(root: Path = _REPO) -> list[Path]:
    """The files whose marked blocks are rendered: README.md and docs/*.md."""
    return [root / "README.md", *sorted((root / "docs").glob("*.md"))]


def _block(key: str, results_dir: Path) -> str:
    renderer = RENDERERS.get(key)
    if renderer is None:
        raise TablesError(f"marker bench:{key}: no such table (known: {', '.join(sorted(RENDERERS))})")
    name = f"{renderer.benchmark}.jsonl"
    rerun = f"python benchmarks/bench_{renderer.benchmark}.py --record"
    try:
        meta, lines = read_results(renderer.benchmark, results_dir)
    except FileNotFoundError:
        raise TablesError(f"marker bench:{key}: no results file {name} in {results_dir}; run {rerun}") from None
    except ValueError as exc:
        raise TablesError(f"marker bench:{key}: {exc}; run {rerun}") from None
    try:
        text = renderer.render(meta, lines)
    except KeyError as exc:
        raise TablesError(f"marker bench:{key}: {name} lacks {exc} (recorded by an older benchmark? run "
                          f"{rerun})") from None
    except (TypeError, ValueError, IndexError, ZeroDivisionError, AttributeError) as exc:
        raise TablesError(f"marker bench:{key}: {name} holds a field of the wrong type or value ({exc}); run "
                          f"{rerun}") from None
    return text if renderer.inline else "\n" + text + "\n"


def _check_markers(path: Path, text: str) -> None:
    """Every marker-like token must open or close a well-formed block: an unclosed, misspelt or
    mismatched marker would leave a typed number unchecked."""
    blocks = list(_MARKER.finditer(text))
    # a block's own opening and closing markers start at its two ends
    ends = {m.start() for m in blocks} | {m.end() - len(f"<!-- /bench:{m['key']} -->") for m in blocks}
    for tok in _TOKEN.finditer(text):
        if tok.start() in ends:
            continue
        if any(m.start() < tok.start() < m.end() for m in blocks):
            raise TablesError(f"{path}:{text.count(chr(10), 0, tok.start()) + 1}: marker {tok.group(0)!r} inside "
                              "the block of another")
        raise TablesError(f"{path}:{text.count(chr(10), 0, tok.start()) + 1}: {tok.group(0)!r} is not half of a "
                          "block '<!-- bench:key -->...<!-- /bench:key -->' (key: lower-case letters, digits, _ and .)")


def _read(path: Path) -> str:
    try:
        return path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise TablesError(f"{path}: cannot be read ({exc})") from None


def render_text(text: str, results_dir: Path = RESULTS_DIR, *, path: Path = Path("<text>")) -> str:
    """``text`` with every marked block rendered from ``results_dir``.

    Raises
    ------
    TablesError
        A malformed or unpaired marker, a key without a renderer, or missing or damaged results.
    """
    _check_markers(path, text)
    return _MARKER.sub(lambda m: f"<!-- bench:{m['key']} -->{_block(m['key'], results_dir)}<!-- /bench:{m['key']} -->",
                       text)


def stale_blocks(root: Path = _REPO, results_dir: Path = RESULTS_DIR) -> list[str]:
    """``file: key`` of every marked block that differs from its rendering."""
    out = []
    for path in doc_files(root):
        text = _read(path)
        _check_markers(path.relative_to(root), text)
        for m in _MARKER.finditer(text):
            if _block(m["key"], results_dir) != m["body"]:
                out.append(f"{path.relative_to(root)}: bench:{m['key']}")
    return out


def update_docs(root: Path = _REPO, results_dir: Path = RESULTS_DIR) -> list[Path]:
    """Rewrite the files whose blocks are stale; the rewritten paths.  Every file is rendered
    before any is written, so an error leaves all of them as they were; each is written whole."""
    new = {}
    for path in doc_files(root):
        text = _read(path)
        rendered = render_text(text, results_dir, path=path.relative_to(root))
        if rendered != text:
            new[path] = rendered
    for path, text in new.items():
        write_text_atomic(path, text)
    return list(new)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="do not write: exit 1 if a block is stale")
    parser.add_argument("--root", type=Path, default=_REPO, help="the checkout whose README.md and docs/ to render")
    parser.add_argument("--results", type=Path, default=RESULTS_DIR, help="the folder of the recorded runs")
    args = parser.parse_args(argv)
    try:
        if args.check:
            stale = stale_blocks(args.root, args.results)
            for s in stale:
                print(f"stale: {s} (python benchmarks/tables.py rewrites it)")
            return 1 if stale else 0
        for path in update_docs(args.root, args.results):
            print(f"rewrote {path.relative_to(args.root)}")
    except TablesError as exc:
        print(f"benchmarks/tables.py: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
