"""A generated module's demo program (plant and C step in compiled C) run as a stream: its CSV
read block by block, so that a check over any horizon keeps what it reports, not every row
(docs/reliability.md "Faults tried": ``crosscheck --T 1000`` reached 21.7 GB holding the
demo's 10 million rows as text, then as arrays).
"""

from __future__ import annotations

import csv
import io
import subprocess
import tempfile
from pathlib import Path
from typing import Iterator

import numpy as np

__all__ = ["DEMO_BLOCK_ROWS", "DemoRun", "read_demo_csv"]

#: Rows of a demo's CSV parsed at a time: 10,000 rows of a 7-joint arm's ~50 columns are 4 MB.
DEMO_BLOCK_ROWS = 10_000


def read_demo_csv(text: str) -> tuple[list[str], np.ndarray]:
    """(header, rows (k, columns)) of a demo's CSV text: numpy's C reader, correctly rounded like
    ``float`` (0.4 s for the 100,000 rows of a closed loop instead of 0.6 s with the csv module)."""
    head, _, body = text.partition("\n")
    header = next(csv.reader([head]))
    return header, _rows(body, len(header))


def _rows(body: str, columns: int) -> np.ndarray:
    if not body.strip():
        return np.zeros((0, columns))
    return np.loadtxt(io.StringIO(body), delimiter=",", dtype=float, ndmin=2)


class DemoRun:
    """``exe T [EVERY]`` running (in ``cwd``, default this process's folder), its rows read by
    :meth:`blocks`; a context manager that ends the program if the reader stops early.

    After the rows are exhausted, :attr:`status` is its exit status, :attr:`stderr` what it
    wrote there (kept in a temporary file, so that a full pipe cannot stall it) and
    :attr:`t_end` the last row's time (nan without a row).
    """

    def __init__(self, exe: Path | str, T: float, every: int | None = None, *, cwd: Path | str | None = None) -> None:
        cmd = [str(Path(exe).resolve()), repr(float(T))] + ([str(int(every))] if every is not None else [])
        self._err = tempfile.TemporaryFile(mode="w+")
        # cwd: where the program finds its files (the MuJoCo loop's model.xml); ours stays put
        self._proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=self._err, text=True, cwd=cwd)
        self.header = next(csv.reader([self._proc.stdout.readline()]), [])
        self.status: int | None = None
        self.stderr = ""
        self.t_end = float("nan")
        self._done = False

    def blocks(self, rows: int = DEMO_BLOCK_ROWS) -> Iterator[dict[str, np.ndarray]]:
        """The CSV's columns by name, ``rows`` rows at a time (the last block shorter)."""
        while not self._done:
            lines = []
            for line in self._proc.stdout:
                lines.append(line)
                if len(lines) == rows:
                    break
            if len(lines) < rows:
                self._finish()
            if lines:
                data = _rows("".join(lines), len(self.header))
                self.t_end = float(data[-1, 0])
                yield {name: data[:, k] for k, name in enumerate(self.header)}

    def table(self) -> dict[str, np.ndarray]:
        """Every row at once: for short runs and for tests only (memory grows with the rows)."""
        parts = list(self.blocks())
        if not parts:
            return {name: np.zeros(0) for name in self.header}
        return {name: np.concatenate([p[name] for p in parts]) for name in self.header}

    def _finish(self) -> None:
        self._done = True
        self.status = self._proc.wait()
        self._err.seek(0)
        self.stderr = self._err.read()

    def close(self) -> None:
        """End the program if it still runs, and release its pipes."""
        if self._proc.poll() is None:
            self._proc.kill()
        self._proc.wait()
        if self._proc.stdout is not None:
            self._proc.stdout.close()
        self._err.close()
        if self.status is None:
            self.status = self._proc.returncode

    def __enter__(self) -> "DemoRun":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
