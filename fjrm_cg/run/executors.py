"""Executors beyond the default process pool: a running Dask scheduler, and Ray (README
"Executors").  Any ``concurrent.futures.Executor`` serves ``run_sweep``, ``run_reproduce``
and ``run_deploy_study``; results are collected in submission order, so they do not
depend on the executor."""

from __future__ import annotations

import contextlib
from concurrent.futures import Executor, Future
from typing import Any, Callable, Iterator

from symbolic import ParameterError

__all__ = ["RayExecutor", "dask_executor", "DASK_CONNECT_TIMEOUT"]

#: Seconds to wait for a Dask scheduler to answer before ``--scheduler`` is an error.
DASK_CONNECT_TIMEOUT = 10.0


@contextlib.contextmanager
def dask_executor(address: str) -> Iterator[Executor]:
    """The executor of a Dask ``distributed.Client`` connected to the scheduler at ``address``
    (``tcp://host:port``); needs the ``dask`` extra."""
    try:
        from distributed import Client      # optional (the dask extra), and only --scheduler needs it
    except ImportError:
        raise ParameterError("--scheduler: needs dask.distributed (pip install 'fjrm-cg[dask]')") from None
    try:
        client = Client(address, timeout=DASK_CONNECT_TIMEOUT)
    except ValueError as exc:
        raise ParameterError(f"--scheduler {address!r}: not a scheduler address, expected tcp://HOST:PORT "
                             f"({exc})") from None
    except (OSError, TimeoutError) as exc:
        raise ParameterError(f"--scheduler {address}: no Dask scheduler answers there ({exc})") from None
    try:
        yield client.get_executor()
    finally:
        client.close()


class RayExecutor(Executor):
    """A ``concurrent.futures.Executor`` over ``ray.remote`` (needs the ``ray`` extra).

    Each :meth:`submit` runs ``fn(*args, **kwargs)`` as a Ray task; the returned future is
    the task's (``ObjectRef.future()``).  ``ray.init(**init)`` is called unless Ray already
    runs in this process.
    """

    def __init__(self, **init: Any) -> None:
        try:
            import ray      # optional (the ray extra), and only a RayExecutor needs it
        except ImportError:
            raise ParameterError("RayExecutor: needs ray (pip install 'fjrm-cg[ray]')") from None
        self._ray = ray
        self._owns = not ray.is_initialized()      # shut down only a Ray this executor started
        if self._owns:
            ray.init(**init)
        self._remote: dict = {}

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future:
        task = self._remote.get(fn)
        if task is None:
            task = self._remote[fn] = self._ray.remote(fn)
        return task.remote(*args, **kwargs).future()

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        if self._owns:
            self._ray.shutdown()
