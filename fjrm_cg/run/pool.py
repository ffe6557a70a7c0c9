"""The process pool of the studies: no more workers than tasks, and workers that end with
their parent (docs/reliability.md "Faults tried": a killed ``reproduce`` leaves no orphan)."""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
from concurrent.futures import Executor, ProcessPoolExecutor
from typing import Iterator

__all__ = ["worker_count", "study_pool"]

#: prctl(2) option: the signal a process receives when its parent dies (Linux).
_PR_SET_PDEATHSIG = 1


def _die_with_parent(parent: int) -> None:
    """Pool initializer: ask the kernel to kill this worker when the parent process dies, and
    leave SIGINT to the parent (which stops the pool; a worker would print a traceback); SIGTERM,
    which the pool sends its workers to stop them, ends a worker silently (the command's own
    handler, inherited by the fork, raised in the idle worker: a 25-line traceback)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):
        return                  # not Linux: workers still end when the pool is shut down
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)


def worker_count(tasks: int, requested: int | None = None) -> int:
    """Workers for ``tasks`` tasks: ``requested`` (default one per core), at most ``tasks``."""
    wanted = requested if requested is not None else (os.cpu_count() or 1)
    return max(1, min(wanted, tasks))


@contextlib.contextmanager
def study_pool(executor: Executor | None, tasks: int, requested: int | None = None) -> Iterator[Executor]:
    """``executor`` as given, or a process pool of :func:`worker_count` workers that die with
    this process, shut down (pending work cancelled) on the way out."""
    if executor is not None:
        yield executor
        return
    pool = ProcessPoolExecutor(max_workers=worker_count(tasks, requested), initializer=_die_with_parent,
                               initargs=(os.getpid(),))
    try:
        yield pool
    except BaseException:
        # Interrupted or failed: stop the running tasks too, not only the pending ones
        # (the executor has no public call for it).
        for proc in list(getattr(pool, "_processes", {}).values()):
            proc.terminate()
        raise
    finally:
        pool.shutdown(cancel_futures=True)
