"""The ``fjrm-cg`` command line: one module per command (``fjrm_cg/cli/registry.py`` lists them).

Importing this package loads only the standard library; the command's libraries load inside
:func:`main`, so that a Ctrl-C at any moment, while they load too, is one line and exit 130
(docs/reliability.md "Faults tried").
"""

from __future__ import annotations

import importlib
import signal
import sys
import threading

# Only importlib, sys and the status codes before main(): everything else, argparse included, loads inside
# its KeyboardInterrupt guard.
from .status import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, EXIT_RUN_FAILED, EXIT_TERMINATED

__all__ = ["main", "EXIT_OK", "EXIT_FAILED", "EXIT_BAD_INPUT", "EXIT_RUN_FAILED", "EXIT_INTERRUPTED",
           "EXIT_TERMINATED", "Terminated"]


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the command is, so that its cleanups run as for a Ctrl-C: a
    compile's guard stops the compiler's group (codegen.pipeline.run_guarded), a run folder
    is not committed (docs/reliability.md "Faults tried": SIGTERM left gcc running)."""


class Signals:
    """SIGINT and SIGTERM for a command's duration: each raises (KeyboardInterrupt,
    :class:`Terminated`) where the command is, and is also remembered, so that one raised
    where Python swallows exceptions (a ``__del__``, a finalizer: "Exception ignored in ...")
    is raised again by :meth:`check`, which the command calls before it commits its outputs
    (docs/reliability.md "Faults tried": one SIGINT in about 140 gave exit 0 and a whole run)."""

    def __init__(self) -> None:
        self.pending: type[KeyboardInterrupt] | None = None

    def handle(self, signum, frame) -> None:
        self.pending = Terminated if signum == signal.SIGTERM else KeyboardInterrupt
        raise self.pending()

    def check(self) -> None:
        """Raise the signal's exception again if one came (swallowed or not)."""
        if self.pending is not None:
            raise self.pending()


def _stopped(kind: type[KeyboardInterrupt]) -> int:
    """The one line and the exit status of a command stopped by SIGTERM or SIGINT."""
    if issubclass(kind, Terminated):
        print("fjrm-cg: terminated; no output written (the previous run, if any, is untouched)", file=sys.stderr)
        return EXIT_TERMINATED
    print("fjrm-cg: interrupted; no output written (the previous run, if any, is untouched)", file=sys.stderr)
    return EXIT_INTERRUPTED


def main(argv=None) -> int:
    """Entry point of ``fjrm-cg``: runs the command ``argv`` (default ``sys.argv[1:]``) names;
    returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    signals = Signals()
    in_main = threading.current_thread() is threading.main_thread()
    # the handlers for the command's duration (the main thread only can set them; a caller's
    # own, pytest's, are put back after); None: a handler not set from Python, the default
    previous = {sig: signal.signal(sig, signals.handle) for sig in (signal.SIGINT, signal.SIGTERM)} if in_main else {}
    try:
        # imported here, not above: the application (casadi, numpy, our packages) loads inside
        # the KeyboardInterrupt guard, and `fjrm-cg --help` never waits for a study module
        # the parser first: `fjrm-cg --help` loads argparse only, a command's help its module only
        parser = importlib.import_module(f"{__name__}.parser")
        args = parser.build_parser(parser.command_in(argv)).parse_args(argv)
        return importlib.import_module(f"{__name__}.app").run_command(args, argv, signals.check)
    except Terminated:
        return _stopped(Terminated)
    except KeyboardInterrupt:
        return _stopped(KeyboardInterrupt)
    except ImportError:
        # a signal inside a C extension's import comes out as that import's ImportError, not as
        # the KeyboardInterrupt (numpy: "PyCapsule_Import could not import module datetime", seen
        # at 0.05 s on a loaded machine); the handler remembered it, so it is the interrupt
        if signals.pending is None:
            raise
        return _stopped(signals.pending)
    finally:
        for sig, handler in previous.items():
            default = signal.default_int_handler if sig == signal.SIGINT else signal.SIG_DFL
            signal.signal(sig, default if handler is None else handler)
