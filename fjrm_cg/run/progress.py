"""Progress of the long commands: a tqdm bar on a terminal (runs done/total, ETA), one plain
line per stage otherwise, nothing when quiet.  Library functions take a reporter and never
print themselves; the CLI chooses which (docs/getting-started.md "fjrm-cg simulate", "--quiet")."""

from __future__ import annotations

import sys
import time
from concurrent.futures import Future, as_completed
from typing import IO, Sequence, TypeVar

__all__ = ["Reporter", "SILENT", "LineReporter", "BarReporter", "SimClock", "make_reporter", "collect", "Stages"]

T = TypeVar("T")


class Counter:
    """Runs done of one stage."""

    def advance(self, k: int = 1) -> None:
        pass

    def close(self) -> None:
        pass


class SimClock:
    """A simulation's progress, ``(t, T) -> None``: prints ``t = ... s of T`` at most every
    ``period`` seconds of wall time, starting once the run has taken ``after`` seconds (short
    runs stay quiet)."""

    def __init__(self, stream: IO[str], label: str, *, after: float = 2.0, period: float = 1.0) -> None:
        self.stream, self.label = stream, label
        self.start = time.perf_counter()
        self.last = self.start
        self.after, self.period = after, period

    def __call__(self, t: float, T: float) -> None:
        now = time.perf_counter()
        if now - self.start < self.after or now - self.last < self.period:
            return
        self.last = now
        print(f"{self.label}: t = {t:.3f} s of {T:g} s ({100.0 * t / T:3.0f}%), "
              f"{now - self.start:.1f} s elapsed", file=self.stream, flush=True)


class Reporter:
    """Stages, counted runs and simulated time of a long command; this base reports nothing."""

    def stage(self, text: str) -> None:
        """A new stage begins (one line where lines are shown)."""

    def clock(self, label: str) -> SimClock | None:
        """The progress callback of one simulation (None: none)."""
        return None

    def runs(self, label: str, total: int) -> Counter:
        """``total`` runs of one kind begin; advance the returned counter as each ends."""
        return Counter()


#: Reports nothing (``--quiet``, and the default of every library function).
SILENT = Reporter()


class _LineCounter(Counter):
    def __init__(self, stream: IO[str], label: str, total: int) -> None:
        self.stream, self.label, self.total = stream, label, total
        self.done = 0
        self.started = time.perf_counter()
        self.last = -1

    def advance(self, k: int = 1) -> None:
        self.done += k
        # one line per tenth of the runs (and the last), not one per run
        tenth = (10 * self.done) // max(self.total, 1)
        if tenth != self.last or self.done == self.total:
            self.last = tenth
            print(f"fjrm-cg: {self.label}: {self.done}/{self.total} done, "
                  f"{time.perf_counter() - self.started:.1f} s", file=self.stream, flush=True)


class LineReporter(Reporter):
    """One plain line per stage and per tenth of a stage's runs (stderr not a terminal)."""

    def __init__(self, stream: IO[str]) -> None:
        self.stream = stream

    def stage(self, text: str) -> None:
        print(f"fjrm-cg: {text}", file=self.stream, flush=True)

    def clock(self, label: str) -> SimClock:
        return SimClock(self.stream, label)

    def runs(self, label: str, total: int) -> Counter:
        self.stage(f"{label}: {total} to run")
        return _LineCounter(self.stream, label, total)


class _BarCounter(Counter):
    def __init__(self, bar) -> None:
        self.bar = bar

    def advance(self, k: int = 1) -> None:
        self.bar.update(k)

    def close(self) -> None:
        self.bar.close()


class BarReporter(Reporter):
    """A tqdm bar per stage with runs (done/total, rate, ETA); stage lines above it."""

    def __init__(self, stream: IO[str]) -> None:
        self.stream = stream

    def stage(self, text: str) -> None:
        from tqdm import tqdm       # lazy: only a bar on a terminal needs it, not the startup
        tqdm.write(f"fjrm-cg: {text}", file=self.stream)

    def clock(self, label: str) -> SimClock:
        return SimClock(self.stream, label)

    def runs(self, label: str, total: int) -> Counter:
        from tqdm import tqdm       # lazy: only a bar on a terminal needs it, not the startup
        return _BarCounter(tqdm(total=total, desc=label, unit="run", file=self.stream, leave=False,
                                dynamic_ncols=True))


def make_reporter(quiet: bool, stream: IO[str] | None = None) -> Reporter:
    """The reporter for a command: silent, a bar on a terminal, else lines."""
    s = stream if stream is not None else sys.stderr
    if quiet:
        return SILENT
    return BarReporter(s) if getattr(s, "isatty", lambda: False)() else LineReporter(s)


def collect(futures: Sequence[Future[T]], counter: Counter, weights: Sequence[int] | None = None) -> list[T]:
    """The futures' results in submission order, advancing ``counter`` as each completes (by
    its weight: the runs a batch holds; default 1)."""
    weight = dict(zip(futures, weights if weights is not None else [1] * len(futures)))
    try:
        for f in as_completed(futures):
            counter.advance(int(weight[f]))
    finally:
        counter.close()
    return [f.result() for f in futures]


class Stages:
    """Named stages of one command counted as runs (a bar with stages done/total and the
    ETA on a terminal): ``begin(text)`` ends the previous stage and starts the next."""

    def __init__(self, reporter: Reporter, label: str, total: int) -> None:
        self.reporter = reporter
        self.counter = reporter.runs(label, total)
        self.open = False

    def begin(self, text: str) -> None:
        if self.open:
            self.counter.advance()
        self.reporter.stage(text)
        self.open = True

    def close(self) -> None:
        if self.open:
            self.counter.advance()
            self.open = False
        self.counter.close()
