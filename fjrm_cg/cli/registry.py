"""The one registry of ``fjrm-cg`` commands.

A command is a module of this package named after it (``deploy-study`` ->
``fjrm_cg/cli/deploy_study.py``) that defines ``add_arguments(parser)`` and
``run(args, ctx) -> int``.  Its line here gives the one-line help of ``fjrm-cg --help`` and
whether its ``--out`` holds one whole run (docs/reliability.md "Faults tried"), so that
listing the commands imports none of them (docs/performance.md "Startup") and a bad ``--out``
is refused before the command's libraries load.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["CommandEntry", "COMMANDS", "command_entry"]


@dataclass(frozen=True, kw_only=True)
class CommandEntry:
    """One command: its name on the command line, its one-line help, and whether its ``--out``
    is a run folder (written whole, by :class:`~fjrm_cg.io.rundir.RunFolder`)."""

    name: str
    help: str
    run_folder: bool = True

    @property
    def module(self) -> str:
        """The module that implements it."""
        return f"{__package__}.{self.name.replace('-', '_')}"


COMMANDS = (
    CommandEntry(name="scenario", help="print a built-in scenario file, or check one", run_folder=False),
    CommandEntry(name="simulate", help="simulate a scenario and write CSV, JSON, figures"),
    CommandEntry(name="codegen", help="generate the C controller module (or check the committed one)",
                 run_folder=False),
    CommandEntry(name="crosscheck", help="cross-check the generated C against the CasADi Functions"),
    CommandEntry(name="fmu", help="export the controller and its plant as FMI 2.0 co-simulation FMUs, validate them "
                                  "with fmpy, replay the controller FMU against the C API and co-simulate the two"),
    CommandEntry(name="mujoco", help="the generated C controller on a MuJoCo model of the scenario's plant, checked "
                                     "against the project's model and sampled-data loop (the mujoco extra)"),
    CommandEntry(name="deploy-study", help="sampled-data runs over controller sample times Ts"),
    CommandEntry(name="tune", help="a controller's gains (DNISMCO's or a real-arm baseline's) chosen by simulation for the scenario's plant and actuator limits"),
    CommandEntry(name="verify", help="Lyapunov identities, gain conditions, feasibility, linear analysis"),
    CommandEntry(name="sweep", help="Monte Carlo over plant uncertainty (masses, inertias, disturbance)"),
    CommandEntry(name="claims", help="every claim of comparisons I-VI on the paper's window, on later windows of a "
                                     "longer run and over uncertain plants"),
    CommandEntry(name="reproduce", help="the main job: every Section 4 run, Figs 3-12, comparison, claims, C check"),
)

_BY_NAME = {c.name: c for c in COMMANDS}


def command_entry(name: str) -> CommandEntry | None:
    """The entry of command ``name``, or None."""
    return _BY_NAME.get(name)
