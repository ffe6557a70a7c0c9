"""``fjrm-cg mujoco``: the scenario's generated C controller on a MuJoCo model of its actual
plant, checked against the project's model and sampled-data loop (docs/mujoco.md)."""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path

from ..controllers import build_controller
from ..io.outputs import write_json_atomic, write_metrics_json, write_text_atomic, write_trajectory_csv
from ..report.figures import plot_paper_figures
from ..report.mujoco_pictures import choose_gl_backend, render_frames, skeleton_strip, skeletons
from ..report.render_html import to_html
from ..report.render_md import to_markdown
from ..run.mujoco_model import MujocoEffects, require_mujoco
from ..studies.cmodule import SHIPPED_REFERENCE
from ..studies.mujoco_study import (ROBUSTNESS_GRID, arm_urdf_text, mujoco_document, mujoco_study, robustness,
                                    robustness_document)
from .context import Context, add_scenario_options, controller_name, load_scenario
from .parser import add_out, nonnegative_float
from .status import EXIT_FAILED, EXIT_OK


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_scenario_options(p)
    add_out(p, "mujoco")
    p.add_argument("--no-figures", action="store_true", help="skip the figures (PNG)")
    grid = "; ".join(f"{name} {', '.join(f'{v:g}' for v in values)}" for name, values in ROBUSTNESS_GRID)
    p.add_argument("--robustness", action="store_true",
                   help=f"also run the robustness grid, each effect alone ({grid}), and write robustness.md and "
                        "robustness.json")
    for f in dataclasses.fields(MujocoEffects):
        p.add_argument(f"--{f.name.replace('_', '-')}", type=nonnegative_float, default=0.0, metavar=f.metadata["unit"],
                       help=f"unmodelled physics in the MuJoCo model only: {f.metadata['doc']} [{f.metadata['unit']}] "
                            f"(MuJoCo's {f.metadata['mujoco']}; default 0)")


def run(args: argparse.Namespace, ctx: Context) -> int:
    choose_gl_backend()         # before mujoco is imported: it fixes its OpenGL platform then
    require_mujoco()
    scenario = load_scenario(args)
    controller = build_controller(controller_name(args, scenario), scenario, reference=SHIPPED_REFERENCE)
    folder = Path(args.scenario).resolve().parent if args.scenario is not None else Path.cwd()
    effects = MujocoEffects(**{f.name: getattr(args, f.name) for f in dataclasses.fields(MujocoEffects)})
    urdf = arm_urdf_text(scenario, folder)
    report = mujoco_study(controller, scenario, ctx.out, urdf_text=urdf, effects=effects,
                          reporter=ctx.reporter)
    out = ctx.out
    written = [out / "model.xml"]
    pictures = []
    if report.result is not None:
        written += [write_trajectory_csv(report.result, out / "trajectory.csv"),
                    write_metrics_json(report.result, out / "metrics.json")]
        if not args.no_figures:
            written += plot_paper_figures([report.result], out)
            r = report.result
            q = r.y[:, :scenario.n]
            times, points = skeletons(report.model_xml, report.links, r.t, q)
            pictures.append(skeleton_strip(times, points, out / "arm_motion.png",
                                           f"{scenario.name}: the arm in the MuJoCo run (link frames' origins)"))
            rendered, why = render_frames(report.model_xml, report.links, r.t, q, out / "mujoco_frames.png")
            if rendered is not None:
                pictures.append(rendered)
            else:
                print(f"  {why}")
            written += pictures
    # the page of the run: its checks, then the pictures and the joint-1 figures (Figs 3-10)
    figures = pictures + sorted(p for p in written if p.suffix == ".png" and p.name.startswith("fig") and "_joint" not in p.name)
    written.append(write_text_atomic(out / "report.html", to_html(mujoco_document(report), figures)))
    written.append(write_json_atomic(out / "mujoco.json", report.as_dict()))
    grid = None
    if args.robustness:
        rows = robustness(controller, scenario, out / "robustness", urdf_text=urdf, reporter=ctx.reporter)
        doc = robustness_document(scenario, controller.name, rows)
        written += [write_text_atomic(out / "robustness.md", to_markdown(doc)),
                    write_json_atomic(out / "robustness.json", {"scenario": scenario.name, "controller": controller.name,
                                                                "T": scenario.T, "rows": [r.as_dict() for r in rows]})]
        grid = to_markdown(doc).rstrip()
    print(f"mujoco {controller.name}: {scenario.name}, {scenario.n} links, T = {scenario.T:g} s, the controller at "
          f"Ts = {scenario.Ts:g} s in C; MuJoCo loop {report.mujoco_wall_s:.2f} s, the project's sampled-data loop "
          f"{report.project_wall_s:.2f} s (wall)")
    for line in report.undone:
        print(f"  undone: {line}")
    for line in effects.describe():
        print(f"  added to the MuJoCo model: {line}")
    if effects.any and report.tails:
        print("  tail max|e| [rad], MuJoCo with the effects / the project's plant: "
              + ", ".join(f"joint {i + 1} {a:.3e} / {b:.3e}" for i, (a, b) in enumerate(report.tails)))
    for c in report.checks:
        if math.isnan(c.max_abs):
            print(f"FAIL  {c.name}: {c.method}")
            continue
        print(f"{'PASS' if c.passed else 'FAIL'}  {c.name}: max abs {c.max_abs:.3e}, max rel {c.max_rel:.3e} "
              f"(tol {c.tolerance:g})")
    if report.failure:
        print(f"FAIL  {report.failure}")
    if grid is not None:
        print(grid)
    print(f"wrote {', '.join(str(ctx.shown(p)) for p in written[:4])}" + (f" and {len(written) - 4} more" if len(written) > 4 else ""))
    return EXIT_OK if report.passed else EXIT_FAILED
