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

from .errors import CodegenError, StepError

__all__ = ["CtypesModule", "Stepper", "Replay", "load_ctypes", "StepError"]

_PTR = {"double": np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS"),
        "float": np.ctypeslib.ndpointer(dtype=np.float32, flags="C_CONTIGUOUS")}
_SCALAR = {"double": ctypes.c_double, "float": ctypes.c_float}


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
    real: str = "double"
    nprep: int = 0
    replay_linked: bool = False

    @property
    def dtype(self) -> type:
        """The numpy dtype of the module's real type (float64 or float32)."""
        return np.float64 if self.real == "double" else np.float32

    def _arr(self, v) -> np.ndarray:
        return np.ascontiguousarray(v, dtype=self.dtype)

    @property
    def ny(self) -> int:
        """The measurement's size, every block's entries."""
        return sum(size for _, size in self.measurements)

    def _state(self, xi0: np.ndarray) -> np.ndarray:
        """A copy of the state ``xi0`` in the module's type, its size checked."""
        xi = np.array(xi0, dtype=self.dtype, copy=True).reshape(-1)
        if xi.size != self.nx:
            raise CodegenError(f"{self.prefix}: xi0 has {xi.size} entries, expected {self.nx}")
        return xi

    def _prepared_once(self, p: np.ndarray | None) -> np.ndarray | None:
        """The block a bound call steps on: ``p`` (default the defaults) prepared, or None for
        a baked module, which takes no ``p``."""
        if self.baked:
            if p is not None:
                raise CodegenError(f"{self.prefix}: a baked module takes no parameters")
            return None
        return self.prepare(self.default_params() if p is None else p)

    def _split(self, y: np.ndarray) -> list[np.ndarray]:
        total = self.ny
        if np.size(y) != total:     # a short y gave the C step empty buffers to read past (garbage torques)
            raise CodegenError(f"{self.prefix}: the measurement has {np.size(y)} entries, expected {total} "
                               f"({', '.join(f'{name}[{size}]' for name, size in self.measurements)})")
        out, off = [], 0
        for _, size in self.measurements:
            out.append(self._arr(y[off:off + size]))
            off += size
        return out

    def _t(self, t: float):
        return _SCALAR[self.real](t)

    def default_params(self) -> np.ndarray:
        p = np.zeros(max(self.np, 1), dtype=self.dtype)
        getattr(self.lib, f"{self.prefix}_default_params")(p)
        return p[:self.np]

    def param_index(self, name: str) -> int:
        """``<prefix>_param_index(name)``: the offset of block ``name`` in p, or -1."""
        return int(getattr(self.lib, f"{self.prefix}_param_index")(name.encode()))

    def param_problem(self, p: np.ndarray) -> str | None:
        """``<prefix>_param_problem(p)``: the first bound p (NP,) breaks, or None."""
        if self.baked:
            raise CodegenError(f"{self.prefix}: a baked module takes no parameters")
        out = getattr(self.lib, f"{self.prefix}_param_problem")(self._arr(p))
        return None if out is None else out.decode()

    def prepare_raw(self, p: np.ndarray, prep: np.ndarray) -> int:
        """Call ``<prefix>_prepare``; writes ``prep`` in place and returns the status."""
        return getattr(self.lib, f"{self.prefix}_prepare")(self._arr(p), prep)

    def prepare(self, p: np.ndarray) -> np.ndarray:
        """The prepared parameter block of ``p``; raises :class:`StepError` on a non-zero status."""
        if self.baked:
            raise CodegenError(f"{self.prefix}: a baked module has no prepare step")
        prep = np.zeros(max(self.nprep, 1), dtype=self.dtype)
        status = self.prepare_raw(p, prep)
        if status:
            raise StepError(f"{self.prefix}_prepare", status, self.status_string(status))
        return prep

    def step_prepared_raw(self, t: float, y: np.ndarray, xi: np.ndarray, prep: np.ndarray, u: np.ndarray) -> int:
        """Call ``<prefix>_step_prepared``; updates ``xi`` and writes ``u`` in place."""
        return getattr(self.lib, f"{self.prefix}_step_prepared")(self._t(t), *self._split(np.asarray(y)), xi,
                                                                  prep, u)

    def step_prepared(self, t: float, y: np.ndarray, xi: np.ndarray, prep: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
        """(u, xi_next) of ``<prefix>_step_prepared`` without modifying ``xi``."""
        return self._stepped("step_prepared", xi, lambda xi_next, u: self.step_prepared_raw(t, y, xi_next, prep, u))

    @property
    def limited_flag(self) -> int:
        """The status bit a step sets when a limit changed its output (0: the module has none)."""
        return self.status_codes.get(f"{self.prefix.upper()}_LIMITED", 0)

    def _stepped(self, function: str, xi: np.ndarray, call) -> tuple[np.ndarray, np.ndarray]:
        """(u, xi_next) of ``call(xi_next, u)``, a raw step on a copy of ``xi``; raises
        :class:`StepError` naming ``<prefix>_<function>`` on an error status (the LIMITED flag
        is none: the outputs were written)."""
        xi_next = np.array(xi, dtype=self.dtype, copy=True)
        u = np.zeros(self.nu, dtype=self.dtype)
        status = call(xi_next, u)
        if status & ~self.limited_flag:
            raise StepError(f"{self.prefix}_{function}", status, self.status_string(status))
        return u, xi_next

    def status_string(self, status: int) -> str:
        return getattr(self.lib, f"{self.prefix}_status_string")(int(status)).decode()

    def init_raw(self, t0: float, y0: np.ndarray, p: np.ndarray | None, xi: np.ndarray) -> int:
        """Call ``<prefix>_init``; writes ``xi`` in place and returns the status."""
        args = [self._t(t0), *self._split(np.asarray(y0))]
        if not self.baked:
            args.append(self._arr(p))
        return getattr(self.lib, f"{self.prefix}_init")(*args, xi)

    def step_raw(self, t: float, y: np.ndarray, xi: np.ndarray, p: np.ndarray | None,
                 u: np.ndarray) -> int:
        """Call ``<prefix>_step``; updates ``xi`` and writes ``u`` in place; returns the status."""
        args = [self._t(t), *self._split(np.asarray(y)), xi]
        if not self.baked:
            args.append(self._arr(p))
        return getattr(self.lib, f"{self.prefix}_step")(*args, u)

    def init(self, t0: float, y0: np.ndarray, p: np.ndarray | None = None) -> np.ndarray:
        """The initial internal state; raises :class:`StepError` on a non-zero status."""
        xi = np.zeros(self.nx, dtype=self.dtype)
        status = self.init_raw(t0, y0, p, xi)
        if status:
            raise StepError(f"{self.prefix}_init", status, self.status_string(status))
        return xi

    def step(self, t: float, y: np.ndarray, xi: np.ndarray, p: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray]:
        """(u, xi_next) without modifying ``xi``; raises :class:`StepError` on error."""
        return self._stepped("step", xi, lambda xi_next, u: self.step_raw(t, y, xi_next, p, u))

    def replay(self, t: np.ndarray, y: np.ndarray, xi0: np.ndarray, p: np.ndarray | None = None) -> "Replay":
        """k steps in one C call (``<prefix>_replay``, :mod:`codegen.replay`): the rows ``y``
        (k, NY) at the times ``t`` (k,) [s] from the state ``xi0``; ``p`` prepared once (a baked
        module takes none).  The library must be built with the helper
        (``build_controller_module(..., replay=True)``)."""
        fn = getattr(self.lib, f"{self.prefix}_replay", None) if self.replay_linked else None
        if fn is None:
            raise CodegenError(f"{self.prefix}: the library was built without {self.prefix}_replay "
                               "(build_controller_module(..., replay=True))")
        dt = self.dtype
        t = np.ascontiguousarray(t, dtype=dt).reshape(-1)
        y = np.ascontiguousarray(y, dtype=dt)
        if y.shape != (t.size, self.ny):
            raise CodegenError(f"{self.prefix}_replay: y has shape {y.shape}, expected ({t.size}, {self.ny}) for "
                               f"{t.size} times")
        xi = self._state(xi0)
        prep = self._prepared_once(p)
        u = np.zeros((t.size, self.nu), dtype=dt)
        status = np.zeros(t.size, dtype=np.intc)
        done = fn(t.size, t, y, xi, *(() if prep is None else (prep,)), u, status)
        return Replay(u=u[:done], status=status[:done + (done < t.size)], xi=xi, steps=int(done))

    def stepper(self, xi0: np.ndarray, p: np.ndarray | None = None) -> "Stepper":
        """A :class:`Stepper` from the state ``xi0`` (NX,): the step of a control loop with its
        buffers and C call bound once; ``p`` (NP,) is prepared once (a runtime-parameter
        module's ``step_prepared``; a baked module takes none)."""
        return Stepper(self, xi0, p)


@dataclass(frozen=True)
class Replay:
    """What :meth:`CtypesModule.replay` did: the outputs of the rows stepped (steps, NU), their
    statuses (and the failing row's, when one stopped it), the state after the last row
    stepped, and how many rows that was."""

    u: np.ndarray
    status: np.ndarray
    xi: np.ndarray
    steps: int


class Stepper:
    """A module's step bound once, for a control loop called from Python (docs/c-module.md
    "From Python"): the measurement buffer :attr:`y`, the state :attr:`xi` and the output
    :attr:`u` are allocated here, their addresses bound into a private C function object
    (argtypes of plain pointers: no per-call lookups, no ndpointer checks, no allocation), and
    :meth:`step` calls ``<prefix>_step_prepared`` (``<prefix>_step`` of a baked module) on them.

    The caller writes the measurement into :attr:`y` in place (``stepper.y[:] = ...``, in the
    manifest's order), calls ``status = stepper.step(t)`` and reads :attr:`u`; :attr:`xi` is
    advanced in place.  Keep the stepper (and so its module) alive while calling it.  A status
    with any bit but the LIMITED flag set means nothing was written (the generated C's contract):
    ``u`` and ``xi`` keep their previous values.
    """

    def __init__(self, module: CtypesModule, xi0: np.ndarray, p: np.ndarray | None = None) -> None:
        self.module = module
        dt = module.dtype
        self.y = np.zeros(module.ny, dtype=dt)
        self.xi = module._state(xi0)
        self.prep = module._prepared_once(p)
        self.u = np.zeros(module.nu, dtype=dt)
        size = np.dtype(dt).itemsize
        blocks, off = [], 0
        for _, n in module.measurements:
            blocks.append(self.y.ctypes.data + off * size)
            off += n
        scalar, vp = _SCALAR[module.real], ctypes.c_void_p
        if self.prep is None:
            name, tail = "step", (self.xi.ctypes.data, self.u.ctypes.data)
        else:
            name, tail = "step_prepared", (self.xi.ctypes.data, self.prep.ctypes.data, self.u.ctypes.data)
        args = (*blocks, *tail)
        # a function object of its own (the module's declared one keeps its ndpointer argtypes)
        prototype = ctypes.CFUNCTYPE(ctypes.c_int, scalar, *([vp] * len(args)))
        self._call = prototype((f"{module.prefix}_{name}", module.lib))
        self._args = tuple(vp(a) for a in args)
        self.name = f"{module.prefix}_{name}"

    def step(self, t: float) -> int:
        """One step at time ``t`` [s] on :attr:`y`: writes :attr:`u`, advances :attr:`xi`;
        returns the C status (0, or the LIMITED flag when a limit changed the output)."""
        return self._call(t, *self._args)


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
    real = info.get("real", "double")
    ptr = _PTR[real]
    common = [_SCALAR[real]] + [ptr] * len(meas)
    p_args = [] if baked else [ptr]

    def declare(name: str, restype, argtypes) -> None:
        fn = getattr(lib, f"{px}_{name}")
        fn.restype = restype
        fn.argtypes = argtypes

    declare("init", ctypes.c_int, common + p_args + [ptr])
    declare("step", ctypes.c_int, common + [ptr] + p_args + [ptr])
    declare("default_params", None, [ptr])
    declare("status_string", ctypes.c_char_p, [ctypes.c_int])
    declare("param_index", ctypes.c_int, [ctypes.c_char_p])
    if not baked:
        declare("param_problem", ctypes.c_char_p, [ptr])
        declare("prepare", ctypes.c_int, [ptr, ptr])
        declare("step_prepared", ctypes.c_int, common + [ptr, ptr, ptr])
    replay = hasattr(lib, f"{px}_replay")
    if replay:      # built with codegen.replay's helper: long <px>_replay(k, t, y, xi, [prep,] u, status)
        int_ptr = np.ctypeslib.ndpointer(dtype=np.intc, flags="C_CONTIGUOUS")
        declare("replay", ctypes.c_long, [ctypes.c_long, ptr, ptr, ptr] + ([] if baked else [ptr]) + [ptr, int_ptr])
    sizes = info["sizes"]
    return CtypesModule(lib=lib, prefix=px, measurements=meas, nx=int(sizes["nx"]), nu=int(sizes["nu"]),
                        np=int(sizes["np"]), baked=baked, status_codes=dict(info["status_codes"]), real=real,
                        nprep=int(sizes.get("nprep", 0)), replay_linked=replay)
