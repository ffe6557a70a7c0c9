"""Load a generated controller module through ctypes, as a user's own code would.

The module's plain C API (``<prefix>_init``, ``<prefix>_step``) is called with numpy
buffers; sizes and the parameter mode come from the module's ``manifest.json``.
"""

from __future__ import annotations

import ctypes
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .pipeline import CodegenError

__all__ = ["CtypesModule", "load_ctypes", "StepError"]

_DOUBLE_P = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")


class StepError(RuntimeError):
    """A C call returned a non-zero status; ``status`` and ``message`` say which."""

    def __init__(self, function: str, status: int, message: str) -> None:
        super().__init__(f"{function} returned {status}: {message}")
        self.status = status
        self.message = message


@dataclass
class CtypesModule:
    """Callable view of a compiled module (keep a reference while in use)."""

    lib: ctypes.CDLL
    prefix: str
    measurements: tuple[tuple[str, int], ...]
    nx: int
    nu: int
    np: int
    baked: bool
    status_codes: dict[str, int]

    def _split(self, y: np.ndarray) -> list[np.ndarray]:
        out, off = [], 0
        for _, size in self.measurements:
            out.append(np.ascontiguousarray(y[off:off + size], dtype=np.float64))
            off += size
        return out

    def default_params(self) -> np.ndarray:
        p = np.zeros(max(self.np, 1))
        getattr(self.lib, f"{self.prefix}_default_params")(p)
        return p[:self.np]

    def status_string(self, status: int) -> str:
        return getattr(self.lib, f"{self.prefix}_status_string")(int(status)).decode()

    def init_raw(self, t0: float, y0: np.ndarray, p: np.ndarray | None, xi: np.ndarray) -> int:
        """Call ``<prefix>_init``; writes ``xi`` in place and returns the status."""
        args = [ctypes.c_double(t0), *self._split(np.asarray(y0, float))]
        if not self.baked:
            args.append(np.ascontiguousarray(p, dtype=np.float64))
        return getattr(self.lib, f"{self.prefix}_init")(*args, xi)

    def step_raw(self, t: float, y: np.ndarray, xi: np.ndarray, p: np.ndarray | None,
                 u: np.ndarray) -> int:
        """Call ``<prefix>_step``; updates ``xi`` and writes ``u`` in place; returns the status."""
        args = [ctypes.c_double(t), *self._split(np.asarray(y, float)), xi]
        if not self.baked:
            args.append(np.ascontiguousarray(p, dtype=np.float64))
        return getattr(self.lib, f"{self.prefix}_step")(*args, u)

    def init(self, t0: float, y0: np.ndarray, p: np.ndarray | None = None) -> np.ndarray:
        """The initial internal state; raises :class:`StepError` on a non-zero status."""
        xi = np.zeros(self.nx)
        status = self.init_raw(t0, y0, p, xi)
        if status:
            raise StepError(f"{self.prefix}_init", status, self.status_string(status))
        return xi

    def step(self, t: float, y: np.ndarray, xi: np.ndarray, p: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray]:
        """(u, xi_next) without modifying ``xi``; raises :class:`StepError` on error."""
        xi_next = np.array(xi, dtype=np.float64, copy=True)
        u = np.zeros(self.nu)
        status = self.step_raw(t, y, xi_next, p, u)
        if status:
            raise StepError(f"{self.prefix}_step", status, self.status_string(status))
        return u, xi_next


def load_ctypes(library: Path | str, manifest: Path | str) -> CtypesModule:
    """Open ``library`` (a shared build of the module) with the sizes from ``manifest``."""
    library = Path(library)
    if not library.is_file():
        raise CodegenError(f"load_ctypes: library {library} does not exist")
    info = json.loads(Path(manifest).read_text())
    px = info["prefix"]
    lib = ctypes.CDLL(str(library.resolve()))
    meas = tuple((name, int(size)) for name, size in info["sizes"]["measurements"])
    baked = bool(info["baked"])
    common = [ctypes.c_double] + [_DOUBLE_P] * len(meas)
    getattr(lib, f"{px}_init").restype = ctypes.c_int
    getattr(lib, f"{px}_init").argtypes = common + ([] if baked else [_DOUBLE_P]) + [_DOUBLE_P]
    getattr(lib, f"{px}_step").restype = ctypes.c_int
    getattr(lib, f"{px}_step").argtypes = common + [_DOUBLE_P] + ([] if baked else [_DOUBLE_P]) + [_DOUBLE_P]
    getattr(lib, f"{px}_default_params").restype = None
    getattr(lib, f"{px}_default_params").argtypes = [_DOUBLE_P]
    getattr(lib, f"{px}_status_string").restype = ctypes.c_char_p
    getattr(lib, f"{px}_status_string").argtypes = [ctypes.c_int]
    sizes = info["sizes"]
    return CtypesModule(lib=lib, prefix=px, measurements=meas, nx=int(sizes["nx"]), nu=int(sizes["nu"]),
                        np=int(sizes["np"]), baked=baked, status_codes=dict(info["status_codes"]))
