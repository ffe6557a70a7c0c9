"""What a command's handler gets besides its options: where it writes, how it reports
progress, and the scenario its options name."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from symbolic import REFERENCE_FORMS, ParameterError, ScenarioParams

from ..controllers import CONTROLLER_NAMES, UnknownControllerError, canonical_name
from ..run.executors import dask_executor
from ..studies.cmodule import SHIPPED_REFERENCE
from ..run.progress import Reporter
from ..io.scenario_file import read_scenario
from .parser import positive_float

__all__ = ["Context", "add_scenario_options", "add_reference_option", "load_scenario", "controller_name", "executor"]


@dataclass(frozen=True, kw_only=True)
class Context:
    """A command's run: ``out`` is where it writes (the staging folder of a run-folder command,
    which replaces ``final_out`` whole at the end; else ``--out`` itself); ``reporter`` shows
    progress; ``argv`` is the command line as given."""

    out: Path | None
    final_out: Path | None
    reporter: Reporter
    argv: tuple[str, ...] = ()

    def shown(self, path: Path) -> Path:
        """Where the user finds ``path`` (written below :attr:`out`) once the run is committed."""
        if self.out is None or self.final_out is None:
            return path
        try:
            return self.final_out / Path(path).relative_to(self.out)
        except ValueError:
            return path


def add_scenario_options(p: argparse.ArgumentParser, *, horizon: bool = True, dt: bool = False,
                         controller: bool = True) -> None:
    """The options every command shares: the scenario file and what may override it."""
    p.add_argument("--scenario", type=Path, default=None,
                   help="scenario TOML file (default: the paper's Section 4; see 'fjrm-cg scenario --show section4')")
    if controller:
        p.add_argument("--controller", default=None,
                       help=f"controller name (one of: {', '.join(CONTROLLER_NAMES)}; default: the scenario's)")
    if horizon:
        p.add_argument("--T", type=positive_float, default=None, help="horizon [s] (default: the scenario's, 10)")
    if dt:
        p.add_argument("--dt", type=positive_float, default=None,
                       help="RK4 step [s] (default: the scenario's, 1e-4)")


def add_reference_option(p: argparse.ArgumentParser) -> None:
    """``--reference``: q_d compiled into the generated step, or its input each sample."""
    p.add_argument("--reference", choices=tuple(REFERENCE_FORMS), default=SHIPPED_REFERENCE,
                   help=f"runtime (default): the step takes q_d, dq_d, ddq_d after the measurements each sample, as a "
                        "real controller receives its reference; compiled: the scenario's sinusoid q_d(t) is compiled "
                        "into the step instead (docs/c-module.md)")


def load_scenario(args: argparse.Namespace, *, overrides: bool = True) -> ScenarioParams:
    """The scenario of ``--scenario`` (default Section 4), with ``--T``/``--dt`` applied unless
    ``overrides`` is False (the scenario as ``codegen`` generates it)."""
    links = getattr(args, "links", None)
    if args.scenario is not None:
        if links is not None:
            raise ParameterError("--links: not with --scenario (the scenario file sets the number of links)")
        scenario = read_scenario(args.scenario)
    else:
        try:
            scenario = ScenarioParams.section4(links=2 if links is None else links)
        except ParameterError as exc:
            raise ParameterError(f"--links: {str(exc).removeprefix('ScenarioParams.section4: ')}") from None
    change = {k: getattr(args, k) for k in ("T", "dt") if overrides and getattr(args, k, None) is not None}
    if change:
        try:
            scenario = dataclasses.replace(scenario, **change)
        except ParameterError as exc:
            raise ParameterError(f"--{', --'.join(change)}: {str(exc).removeprefix('ScenarioParams.')}") from None
    return scenario


def controller_name(args: argparse.Namespace, scenario: ScenarioParams) -> str:
    """``--controller``'s canonical name, or the scenario's controller."""
    if args.controller is None:
        return scenario.controller
    try:
        return canonical_name(args.controller)
    except UnknownControllerError as exc:
        raise ParameterError(f"--controller: {exc}") from None


@contextlib.contextmanager
def executor(args: argparse.Namespace) -> Iterator[object | None]:
    """``--scheduler``'s Dask executor, or None (the default process pool)."""
    if getattr(args, "scheduler", None) is None:
        yield None
        return
    with dask_executor(args.scheduler) as ex:
        yield ex
