"""The ``fjrm-cg`` command line: one module per command (``fjrm_cg/cli/registry.py`` lists them).

Importing this package loads only the standard library; the command's libraries load inside
:func:`main`, so that a Ctrl-C at any moment, while they load too, is one line and exit 130
(docs/reliability.md "Faults tried").
"""

from __future__ import annotations

import importlib
import sys

# Only importlib, sys and the status codes before main(): everything else, argparse included, loads inside
# its KeyboardInterrupt guard.
from .status import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, EXIT_RUN_FAILED

__all__ = ["main", "EXIT_OK", "EXIT_FAILED", "EXIT_BAD_INPUT", "EXIT_RUN_FAILED", "EXIT_INTERRUPTED"]


def main(argv=None) -> int:
    """Entry point of ``fjrm-cg``: runs the command ``argv`` (default ``sys.argv[1:]``) names;
    returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        # imported here, not above: the application (casadi, numpy, our packages) loads inside
        # the KeyboardInterrupt guard, and `fjrm-cg --help` never waits for a study module
        # the parser first: `fjrm-cg --help` loads argparse only, a command's help its module only
        parser = importlib.import_module(f"{__name__}.parser")
        args = parser.build_parser(parser.command_in(argv)).parse_args(argv)
        return importlib.import_module(f"{__name__}.app").run_command(args, argv)
    except KeyboardInterrupt:
        print("fjrm-cg: interrupted; no output written (the previous run, if any, is untouched)", file=sys.stderr)
        return EXIT_INTERRUPTED
