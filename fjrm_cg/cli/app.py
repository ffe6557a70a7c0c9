"""Running one ``fjrm-cg`` command: parse, open its run folder, call its handler, map the
library's errors to one line and an exit status (docs/reliability.md "Exit codes")."""

from __future__ import annotations

import argparse
import contextlib
import importlib
import logging
import signal
import sys
import threading
from pathlib import Path
from typing import Callable, Sequence

from codegen import CodegenError
from symbolic import ParameterError

from ..controllers import UnknownControllerError
from ..run.progress import make_reporter
from ..io.rundir import RunFolder
from ..errors import divergence_hint
from ..run.simulate import SimulationError
from .context import Context
from .registry import command_entry
from . import Terminated
from .status import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_RUN_FAILED, EXIT_TERMINATED, STATUS_WORDS

__all__ = ["run_command"]


class _StderrLines(logging.Handler):
    """Library warnings (a cache rebuilt or replaced) as one line each on the current stderr."""

    def emit(self, record: logging.LogRecord) -> None:
        print(f"fjrm-cg: warning: {record.getMessage()}", file=sys.stderr)


@contextlib.contextmanager
def _log_to_stderr():
    """The library's warnings as one stderr line each while the command runs; the logger is
    left as it was found afterwards (a program or test that calls main() keeps its logging)."""
    logger = logging.getLogger("fjrm_cg")
    handler, propagate = _StderrLines(), logger.propagate
    logger.addHandler(handler)
    logger.propagate = False
    try:
        yield
    finally:
        logger.removeHandler(handler)
        logger.propagate = propagate


def _scenario_source(args) -> str | None:
    """The scenario file's text for the run manifest (None: the built-in Section 4)."""
    path = getattr(args, "scenario", None)
    if path is None:
        return None
    try:
        return Path(path).read_text()
    except (OSError, UnicodeDecodeError):
        return None


@contextlib.contextmanager
def _signals_held():
    """SIGINT and SIGTERM deferred while the block runs: a run folder's commit swaps --out in
    steps, and a signal between them left --out missing while the message said the previous run
    was untouched.  The handlers only note a signal meanwhile (a thread mask would not do: the
    kernel gives a process's signal to any thread that does not block it), and the one noted is
    raised by the handler in force once the block ends, the commit done."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    noted: list[int] = []
    held = (signal.SIGINT, signal.SIGTERM)
    previous = {sig: signal.signal(sig, lambda signum, frame: noted.append(signum)) for sig in held}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if noted:
            handler = previous[noted[0]]
            if callable(handler):
                handler(noted[0], None)         # raises (the command's handlers, or Python's)
            elif handler == signal.SIG_DFL:
                signal.raise_signal(noted[0])


def run_command(args: argparse.Namespace, argv: Sequence[str], check_signals: Callable[[], None] = lambda: None
                ) -> int:
    """Run the command of ``args`` (parsed from ``argv`` by :func:`~fjrm_cg.cli.parser.build_parser`);
    returns the exit status.  ``check_signals`` raises a SIGINT or SIGTERM that came during the
    command, also one Python swallowed (:class:`fjrm_cg.cli.Signals`): called before the run
    folder is committed and before the status is returned."""
    with _log_to_stderr():
        return _run(args, list(argv), check_signals)


def _run(args: argparse.Namespace, argv: list[str], check_signals: Callable[[], None]) -> int:
    entry = command_entry(args.command)
    reporter = make_reporter(args.quiet)
    run: RunFolder | None = None
    try:
        # --out is checked (and locked) before the command's module loads its libraries: a bad
        # folder is refused at once, with nothing computed
        if entry.run_folder:
            run = RunFolder(out=args.out, command=args.command, argv=argv, scenario_text=_scenario_source(args))
            ctx = Context(out=run.open(), final_out=Path(args.out), reporter=reporter, argv=tuple(argv))
        else:
            ctx = Context(out=getattr(args, "out", None), final_out=None, reporter=reporter, argv=tuple(argv))
        status = importlib.import_module(entry.module).run(args, ctx)
        check_signals()             # an interrupt Python swallowed is one all the same: nothing committed
        if run is not None:
            committed = False
            try:
                with _signals_held():   # the swap of --out is not cut in two by a signal
                    run.commit(status=STATUS_WORDS.get(status, str(status)))
                    run, committed = None, True
            except KeyboardInterrupt as exc:     # delivered once the commit was done: the run is whole
                if not committed:
                    raise
                print("fjrm-cg: interrupted just after the run was written whole to --out", file=sys.stderr)
                return EXIT_TERMINATED if isinstance(exc, Terminated) else EXIT_INTERRUPTED
        return status
    except (ParameterError, UnknownControllerError) as exc:
        print(f"fjrm-cg: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except CodegenError as exc:
        print(f"fjrm-cg: code generation failed: {str(exc).splitlines()[0]}", file=sys.stderr)
        return EXIT_FAILED
    except SimulationError as exc:      # a run inside a check (crosscheck's continuous run) failed
        print(f"fjrm-cg: run failed: {exc}{divergence_hint(exc.kind)}", file=sys.stderr)
        return EXIT_RUN_FAILED
    except OSError as exc:      # a disk full, a folder gone mid-run: the previous run stays
        where = f" ({exc.filename})" if exc.filename else ""
        print(f"fjrm-cg: error: a file could not be read or written: {exc.strerror or exc}{where}; the previous "
              "run in --out, if any, is untouched", file=sys.stderr)
        return EXIT_FAILED
    finally:
        if run is not None:
            run.discard()
