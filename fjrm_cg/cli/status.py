"""Exit statuses of ``fjrm-cg`` (docs/reliability.md "Exit codes")."""

from __future__ import annotations

__all__ = ["EXIT_OK", "EXIT_FAILED", "EXIT_BAD_INPUT", "EXIT_RUN_FAILED", "EXIT_INTERRUPTED", "EXIT_TERMINATED", "STATUS_WORDS"]

#: Every check passed, or the job ran.
EXIT_OK = 0
#: A check failed (a cross-check, an identity, ``--strict`` conditions), or a build failed.
EXIT_FAILED = 1
#: Bad input: an option, a scenario file, an ``--out`` folder (one line names it).
EXIT_BAD_INPUT = 2
#: A run stopped early (divergence, constraint), recorded in the outputs.
EXIT_RUN_FAILED = 3
#: Interrupted (128 + SIGINT, as shells report it).
EXIT_INTERRUPTED = 130
#: Terminated by SIGTERM (128 + SIGTERM), after the cleanups ran (a compile's group stopped).
EXIT_TERMINATED = 143

#: The word ``run.json`` records for a status.
STATUS_WORDS = {EXIT_OK: "ok", EXIT_FAILED: "check failed", EXIT_RUN_FAILED: "run failed"}
