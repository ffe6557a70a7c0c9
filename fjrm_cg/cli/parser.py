"""The ``fjrm-cg`` argument parser and the option types the commands share.

Only the chosen command's module is imported to add its options, so ``fjrm-cg --help`` and
``fjrm-cg scenario --check`` load no study (docs/performance.md "Startup").
"""

from __future__ import annotations

import argparse
import importlib
import math
from pathlib import Path
from typing import Sequence

from .registry import COMMANDS
from .status import EXIT_BAD_INPUT

__all__ = ["Parser", "build_parser", "command_in", "positive_float", "nonnegative_float", "bounded_int", "add_common_options", "add_out"]


class Parser(argparse.ArgumentParser):
    """argparse, but a bad command line is one line on stderr and exit 2 (docs/reliability.md),
    not the usage block: ``fjrm-cg <command> --help`` prints that."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} ('{self.prog} --help' lists the options)\n")


def _finite(text: str, *, zero: bool) -> float:
    """``text`` as a finite number > 0 (>= 0 with ``zero``), else argparse's one-line error."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(v) and (v >= 0 if zero else v > 0)):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number {'>=' if zero else '>'} 0")
    return v


def positive_float(text: str) -> float:
    """An option's value: a finite number > 0."""
    return _finite(text, zero=False)


def nonnegative_float(text: str) -> float:
    """An option's value: a finite number >= 0 (0: the option's effect left out)."""
    return _finite(text, zero=True)


def bounded_int(low: int, high: int):
    """An option's type: an integer in [low, high] (a count's upper bound keeps a typo such as
    1000000000 from running for days or filling the memory; each command names its reason)."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer (allowed: {low} to {high:,})") from None
        if not low <= v <= high:
            raise argparse.ArgumentTypeError(f"{v:,} is out of range: an integer from {low} to {high:,}")
        return v
    return parse


def add_common_options(p: argparse.ArgumentParser) -> None:
    """The options of every command."""
    p.add_argument("--quiet", action="store_true", help="no progress on stderr (errors and warnings still are)")


def add_out(p: argparse.ArgumentParser, command: str) -> None:
    """``--out`` of a command that writes one run folder (default ``out/<command>``)."""
    p.add_argument("--out", type=Path, default=Path("out") / command,
                   help=f"output folder (default out/{command})")


def add_scheduler(p: argparse.ArgumentParser) -> None:
    """``--scheduler``: a study's runs on a Dask scheduler (README "Executors")."""
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on a Dask scheduler (tcp://host:port) instead of a local process pool")


def command_in(argv: Sequence[str]) -> str | None:
    """The command an argument list names (its first word that is not an option)."""
    return next((a for a in argv if not a.startswith("-")), None)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``fjrm-cg`` parser: every command listed, the options of ``command`` (if it is one)
    added from its module."""
    parser = Parser(prog="fjrm-cg",
                    description="DNISMCO for flexible-joint robots: symbolic models, simulation, C code.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for entry in COMMANDS:
        p = sub.add_parser(entry.name, help=entry.help, description=entry.help)
        if entry.name == command:
            add_common_options(p)
            importlib.import_module(entry.module).add_arguments(p)
    return parser
