"""The controller's C module on a cross target, run in the unicorn emulator against the host
build of the same sources (issue 23 item 3, docs/deployment.md "On the target, emulated"):
seeded runs of ``step_prepared`` compared bit for bit, instructions and estimated cycles per
step, the stack's high-water mark against the header's bound.

unicorn, pyelftools and zig (the ``cross`` extra) are needed to run, not to import.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from codegen.cross import TARGETS, Target, link_firmware
from codegen.emulate import EmulatedModule, Emulator, expm1f_stub_text, module_exports
from codegen.pipeline import generate
from codegen.precision import REALS
from codegen.writer import read_manifest
from symbolic import Controller, ScenarioParams

from .cmodule import build_controller_module, controller_module_spec, generate_controller_module, module_prefix
from .crosscheck import random_points

__all__ = ["EMULATION_SEED", "MATH_VARIANTS", "SOFT_FLOAT_M4", "EmulatedRun", "firmware", "emulated_run"]

#: The seed of the emulated runs' starting points (crosscheck.random_points).
EMULATION_SEED = 23
#: How the float module's sinf, cosf, expf, expm1f are computed: the generator's own
#: (templates/mathf.c.in), or the target's libm (zig's compiler_rt on bare metal, which has no
#: expm1f: a stub e^x - 1 is linked, called by prepare only).
MATH_VARIANTS = ("own", "libm")
#: The Cortex-M4 without its FPU (the "cortex-m4f" target before issue 23): every float
#: operation a soft-float call.
SOFT_FLOAT_M4 = Target("cortex-m4-soft", "thumb-freestanding-eabihf", cpu="cortex_m4",
                       doc="Cortex-M4 built without its FPU (soft float)")
#: The machine each target's image runs on in the emulator.
_MACHINE = {"cortex-m4f": "cortex-m4f", "cortex-m4-soft": "cortex-m4f", "aarch64-linux-musl": "aarch64"}


@dataclass(frozen=True)
class EmulatedRun:
    """Seeded runs of a module's ``step_prepared`` on an emulated target and on the host.

    Attributes
    ----------
    target, real, math : the target, the module's real type, its math (:data:`MATH_VARIANTS`).
    steps : the steps compared (``points`` starting points, ``steps`` / ``points`` each).
    max_ulp : the largest distance, in units in the last place of the real type, between the
        emulated and the host results over every step (torque and next state; both steps from
        the host's prepared block).
    max_ulp_setup : the same for the prepared block and the initial state of each point.
    first_difference : the first step (counted over all points) whose results differ, or -1.
    max_rel : the largest normwise relative difference of a step's torque or next state
        (||emulated - host|| / ||host||, max norm).
    statuses_equal : every call returned the same status on both; nonzero_steps, the steps whose
        status was not OK (the guard, a non-finite value: the state and torque not written).
    instructions, cycles : per step, (mean, max); cycles from the Cortex-M4 model
        (codegen.emulate.CORTEX_M4_CYCLES), 0 on other machines.
    stack : the largest stack high-water mark of any call [bytes]; stack_bound the header's
        ``<PREFIX>_STACK_BYTES``.
    prepare_instructions, init_instructions : one call each (the first point's).
    """

    target: str
    real: str
    math: str
    steps: int
    max_ulp: float
    max_ulp_setup: float
    first_difference: int
    max_rel: float
    statuses_equal: bool
    nonzero_steps: int
    instructions: tuple[float, int]
    cycles: tuple[float, int]
    stack: int
    stack_bound: int
    prepare_instructions: int
    init_instructions: int

    def microseconds(self, mhz: float) -> float:
        """The mean step at ``mhz`` under the cycle model [us]."""
        return self.cycles[0] / mhz


def _ulps(a: np.ndarray, b: np.ndarray) -> float:
    """The largest distance in units in the last place between two arrays of one float type."""
    a, b = np.asarray(a), np.asarray(b)
    if a.size == 0:
        return 0.0
    bits, top = (np.int32, 2 ** 31) if a.dtype == np.float32 else (np.int64, 2 ** 63)
    ia, ib = a.view(bits).astype(object), b.view(bits).astype(object)
    fa = np.where(ia < 0, -top - ia, ia)
    fb = np.where(ib < 0, -top - ib, ib)
    return float(np.max(np.abs(fa - fb)))


def firmware(controller: Controller, scenario: ScenarioParams, target: Target, real: str, work: Path, *,
             math: str = "own") -> tuple[Path, Path]:
    """(the module's folder, its firmware image for ``target``) under ``work``: the module
    generated, with the target's libm for ``math="libm"`` (the kernels regenerated without the
    generator's own functions), linked at fixed addresses by :func:`codegen.cross.link_firmware`."""
    if math not in MATH_VARIANTS:
        raise ValueError(f"math {math!r}: one of {', '.join(MATH_VARIANTS)}")
    src = generate_controller_module(controller, scenario, work / f"{target.name}-{real}-{math}", real=real)
    px = module_prefix(controller, real)
    sources = [src / f"{px}.c", src / f"{px}_kernels.c"]
    if math == "libm" and REALS[real].own_math:
        spec = controller_module_spec(controller, scenario, real=real)
        generate(spec.kernels, src, f"{px}_kernels", real=replace(REALS[real], own_math=()), freestanding=True)
        if target.triple.startswith("thumb"):
            stub = src / "expm1f_stub.c"
            stub.write_text(expm1f_stub_text())
            sources.append(stub)
    elf = link_firmware(sources, target, src / f"{px}-{target.name}.elf", exports=module_exports(px))
    return src, elf


def emulated_run(controller: Controller, scenario: ScenarioParams, target: Target, real: str, work: Path, *,
                 math: str = "own", points: int = 20, steps: int = 1000, seed: int = EMULATION_SEED,
                 count: bool = True) -> EmulatedRun:
    """``points`` seeded starting points (t0, y, xi, p) of :func:`fjrm_cg.crosscheck.random_points`,
    each prepared, initialised (compared) and stepped ``steps / points`` times from its xi with
    the positions moving at the measured velocities (y_k = y + k Ts [dq; 0; dqm; 0]), on the
    emulated ``target`` and on the host build (gcc), the results compared bit for bit."""
    src, elf = firmware(controller, scenario, target, real, work, math=math)
    manifest = read_manifest(src)
    px = manifest["prefix"]
    host = build_controller_module(src, work / f"host-{target.name}-{real}-{math}", prefix=px).ctypes()
    emu = EmulatedModule(Emulator(elf, _MACHINE[target.name], count=count, soft_float=target is SOFT_FLOAT_M4),
                         manifest)
    dt = emu.dtype
    n = controller.n
    per = steps // points
    worst, worst_setup, first, rel, same, failed = 0.0, 0.0, -1, 0.0, True, 0
    instr, cycles, stack = [], [], 0
    prep_n = init_n = 0
    for k, (t0, y, xs, p) in enumerate(random_points(controller, scenario, points, seed)):
        p = p.astype(dt)
        prep_h, prep_e = np.zeros(max(host.nprep, 1), dt), np.zeros(max(host.nprep, 1), dt)
        status_h = host.prepare_raw(p, prep_h)
        status_e, cost = emu.prepare_raw(p, prep_e)
        same &= status_h == status_e
        # the entries only: the last is prepare's tag, a checksum of their bits, equal exactly when
        # they are (a 1-ulp libm difference makes another tag; each block's own tag is checked
        # by its step_prepared)
        worst_setup = max(worst_setup, _ulps(prep_h[:-1], prep_e[:-1]))
        stack = max(stack, cost.stack)
        if k == 0:
            prep_n = cost.instructions
        xi_h, xi_e = np.zeros(host.nx, dt), np.zeros(host.nx, dt)
        status_e, cost = emu.init_raw(t0, y.astype(dt), p, xi_e)
        same &= host.init_raw(t0, y.astype(dt), p, xi_h) == status_e
        worst_setup = max(worst_setup, _ulps(xi_h, xi_e))
        stack = max(stack, cost.stack)
        if k == 0:
            init_n = cost.instructions
        ts = float(p[_ts_index(manifest)])
        velocity = np.concatenate([y[n:2 * n], np.zeros(n), y[3 * n:4 * n], np.zeros(n)])
        xi_h, xi_e = xs.astype(dt), xs.astype(dt)
        u_h, u_e = np.zeros(host.nu, dt), np.zeros(host.nu, dt)
        for j in range(per):
            t = t0 + j * ts
            yk = (y + j * ts * velocity).astype(dt)
            status_h = host.step_prepared_raw(t, yk, xi_h, prep_h, u_h)
            status_e, cost = emu.step_prepared_raw(t, yk, xi_e, prep_h, u_e)
            same &= status_h == status_e
            failed += status_h != 0
            d = max(_ulps(u_h, u_e), _ulps(xi_h, xi_e))
            if d and first < 0:
                first = len(instr)
            worst = max(worst, d)
            for a, b in ((u_e, u_h), (xi_e, xi_h)):
                scale = float(np.max(np.abs(b.astype(np.float64))))
                if scale > 0:
                    rel = max(rel, float(np.max(np.abs(a.astype(np.float64) - b))) / scale)
            instr.append(cost.instructions)
            cycles.append(cost.cycles)
            stack = max(stack, cost.stack)
    header = (src / f"{px}.h").read_text()
    bound = int(re.search(rf"#define {px.upper()}_STACK_BYTES (\d+)", header).group(1))
    return EmulatedRun(target=target.name, real=real, math=math, steps=len(instr), max_ulp=worst,
                       max_ulp_setup=worst_setup, first_difference=first, max_rel=rel, statuses_equal=bool(same), nonzero_steps=int(failed), instructions=(float(np.mean(instr)), int(np.max(instr))),
                       cycles=(float(np.mean(cycles)), int(np.max(cycles))), stack=stack, stack_bound=bound,
                       prepare_instructions=prep_n, init_instructions=init_n)


def _ts_index(manifest: dict) -> int:
    """The offset of the sample time in p (the manifest's parameter blocks)."""
    name, off = manifest["parameters"]["sample_time"], 0
    for block, size in manifest["parameters"]["blocks"]:
        if block == name:
            return off
        off += size
    raise KeyError(name)
