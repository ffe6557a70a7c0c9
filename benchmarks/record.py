"""What a benchmark prints and keeps: one JSON line per measurement on stdout, and with
``--record`` the whole run in ``benchmarks/results/<benchmark>.jsonl``.

The docs' benchmark tables are rendered from those files by ``python benchmarks/tables.py``
(docs/performance.md "How these tables are made"), so a number in a table is the one a run
printed.  A results file is written whole or not at all (temporary file, then rename): its
first line is the run's provenance (command, date, machine, commit), then the measurements in
the order they were printed.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import shlex
import subprocess
import sys
from pathlib import Path

__all__ = ["RESULTS_DIR", "Recorder", "add_record_option", "read_results"]

#: Where ``--record`` keeps each benchmark's last recorded run.
RESULTS_DIR = Path(__file__).resolve().parent / "results"
_REPO = Path(__file__).resolve().parents[1]


def add_record_option(parser: argparse.ArgumentParser) -> None:
    """The ``--record`` flag every benchmark takes."""
    parser.add_argument("--record", action="store_true",
                        help=f"also keep this run in {RESULTS_DIR.relative_to(_REPO)}/<benchmark>.jsonl, "
                             "from which `python benchmarks/tables.py` renders the docs' tables")


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


#: The packages a benchmark measures: a change to them not yet committed is marked in the
#: provenance (a change to the benchmark scripts or the docs is not).
_MEASURED = ("symbolic", "codegen", "verification", "fjrm_cg")


def _commit() -> str:
    """The short commit of the measured code, ``+uncommitted`` when its packages differ from it."""
    try:
        head = subprocess.run(["git", "-C", str(_REPO), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=False, timeout=10)
        dirty = subprocess.run(["git", "-C", str(_REPO), "status", "--porcelain", "--", *_MEASURED],
                               capture_output=True, text=True, check=False, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    if head.returncode != 0 or not head.stdout.strip():
        return "unknown"
    return head.stdout.strip() + ("+uncommitted" if dirty.stdout.strip() else "")


class Recorder:
    """Prints a benchmark's JSON lines and, when ``record``, keeps them for the tables.

    Parameters
    ----------
    benchmark : the benchmark's name (``step_latency``, ...): the ``benchmark`` key of every line
        and the results file's stem.
    record : keep the run in :data:`RESULTS_DIR` when :meth:`close` is called.
    argv : the command line, for the provenance line (default ``sys.argv``).
    """

    def __init__(self, benchmark: str, *, record: bool, argv: list[str] | None = None) -> None:
        self.benchmark = benchmark
        self.record = record
        args = list(sys.argv if argv is None else argv)
        script = Path(args[0]).resolve() if args else Path()
        try:
            args[0] = str(script.relative_to(_REPO))
        except (ValueError, IndexError):
            pass
        self.meta = {"command": "python " + shlex.join([a for a in args if a != "--record"]),
                     "date": datetime.date.today().isoformat(), "cpu": _cpu(), "cores": os.cpu_count(),
                     "python": platform.python_version(), "commit": _commit()}
        self.lines: list[dict] = []

    def emit(self, line: dict) -> None:
        """Print one measurement as a JSON line (and keep it)."""
        line = {"benchmark": self.benchmark, **line}
        print(json.dumps(line), flush=True)
        self.lines.append(line)

    def close(self) -> Path | None:
        """Write the results file (when recording); its path."""
        if not self.record:
            return None
        RESULTS_DIR.mkdir(parents=True, exist_ok=True)
        path = RESULTS_DIR / f"{self.benchmark}.jsonl"
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        text = "".join(json.dumps(x, sort_keys=True) + "\n"
                       for x in [{"benchmark": self.benchmark, "meta": self.meta}, *self.lines])
        tmp.write_text(text)
        os.replace(tmp, path)
        return path


def read_results(benchmark: str, results_dir: Path = RESULTS_DIR) -> tuple[dict, list[dict]]:
    """(provenance, measurements) of a benchmark's recorded run.

    Raises
    ------
    FileNotFoundError, ValueError : no results file, or one that is not the benchmark's.
    """
    path = Path(results_dir) / f"{benchmark}.jsonl"
    lines = [json.loads(x) for x in path.read_text().splitlines() if x.strip()]
    if not lines or "meta" not in lines[0] or any(x.get("benchmark") != benchmark for x in lines):
        raise ValueError(f"{path}: not a recorded run of {benchmark} (first line: provenance, every line "
                         f"'benchmark': {benchmark!r})")
    return lines[0]["meta"], lines[1:]
