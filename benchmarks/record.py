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

from fjrm_cg.io.outputs import write_text_atomic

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
_MEASURED = ("symbolic", "codegen", "verification", "fjrm_cg", "pyproject.toml")


def _cores() -> int:
    """The CPUs this process may run on (the affinity mask where the system has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def _commit() -> str:
    """The short commit of the measured code, ``+uncommitted`` when its packages differ from it."""
    try:
        head = subprocess.run(["git", "-C", str(_REPO), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=False, timeout=10)
        dirty = subprocess.run(["git", "-C", str(_REPO), "status", "--porcelain", "--", *_MEASURED],
                               capture_output=True, text=True, check=False, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    if head.returncode != 0 or not head.stdout.strip() or dirty.returncode != 0:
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
        # the flag itself (or an abbreviation argparse accepted) is not part of what was measured
        kept = [a for a in args if not (len(a) > 4 and "--record".startswith(a))]
        self.meta = {"command": "python " + shlex.join(kept),
                     "date": datetime.date.today().isoformat(), "cpu": _cpu(), "cores": _cores(),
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
        text = "".join(json.dumps(x, sort_keys=True) + "\n"
                       for x in [{"benchmark": self.benchmark, "meta": self.meta}, *self.lines])
        write_text_atomic(path, text)
        return path


def read_results(benchmark: str, results_dir: Path = RESULTS_DIR) -> tuple[dict, list[dict]]:
    """(provenance, measurements) of a benchmark's recorded run.

    Parameters
    ----------
    benchmark : the benchmark's name (the file ``<benchmark>.jsonl``).
    results_dir : the folder of the results files.

    Raises
    ------
    FileNotFoundError
        No results file.
    ValueError
        A file that cannot be read, a line that is not a JSON object, or a file that is not the
        benchmark's run (first line the provenance, every line ``"benchmark": <benchmark>``,
        at least one measurement); the message names the file and line.
    """
    path = Path(results_dir) / f"{benchmark}.jsonl"
    if not path.exists():
        raise FileNotFoundError(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: cannot be read ({exc})") from None
    lines = []
    for k, raw in enumerate(text.splitlines(), start=1):
        if not raw.strip():
            continue
        try:
            line = json.loads(raw)
        except ValueError as exc:
            raise ValueError(f"{path}:{k}: not JSON ({exc})") from None
        if not isinstance(line, dict) or line.get("benchmark") != benchmark:
            raise ValueError(f"{path}:{k}: not a JSON object with \"benchmark\": {json.dumps(benchmark)}")
        lines.append(line)
    if not lines or not isinstance(lines[0].get("meta"), dict):
        raise ValueError(f"{path}: the first line must be the run's provenance (\"meta\")")
    if len(lines) < 2:
        raise ValueError(f"{path}: holds no measurement (only the provenance line)")
    return lines[0]["meta"], lines[1:]
