"""The controller's C module on a cross target, run in the unicorn emulator against the host
build of the same sources (issue 23 item 3, docs/deployment.md "On the target, emulated"):
seeded runs of ``step_prepared`` compared bit for bit, instructions and estimated cycles per
step, the stack's high-water mark against the header's bound.

unicorn, pyelftools and zig (the ``cross`` extra) are needed to run, not to import.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from codegen.c_header import header_stack_bytes
from codegen.cross import TARGETS, Target, is_soft_float_helper, link_firmware
from codegen.emulate import (ART_CACHE_LINES, FLASH_LINE_BYTES, FLASH_WAIT_STATES, EmulatedModule, Emulator,
                             expm1f_stub_text, module_exports)
from codegen.errors import CodegenError
from codegen.pipeline import generate
from codegen.precision import LIBM_FUNCTIONS, REALS
from codegen.spec import step_failed
from codegen.writer import read_manifest
from symbolic import Controller, ScenarioParams

from .cmodule import build_controller_module, controller_module_spec, generate_controller_module
from .crosscheck import random_points
from ..run.sampled import controller_measurement

__all__ = ["EMULATION_SEED", "EMULATED_TARGETS", "NO_TIMING_MODEL", "MATH_VARIANTS", "SOFT_FLOAT_M4", "EmulatedRun", "firmware", "library_functions",
           "link_module", "emulated_run", "step_costs"]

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
#: The targets whose images the emulator runs, and the machine each runs on (codegen.emulate).
EMULATED_TARGETS = {"cortex-m4f": "cortex-m4f", "aarch64-linux-musl": "aarch64"}
#: Why a built target has no step time (codegen says so instead of a number; issue 35): no
#: emulation, or an emulated instruction count without a cycle model.
NO_TIMING_MODEL = {
    "cortex-m7": "not emulated, and no timing model: its dual issue, branch prediction, caches and TCM are not "
                 "modelled (the M4 model's count does not bound it either way)",
    "arm-linux-musleabihf": "not emulated: an application core under an operating system, time it on the board",
    "aarch64-linux-musl": "no cycle model: an application core (out of order, caches); time it on the board",
}
_MACHINE = {**EMULATED_TARGETS, "cortex-m4-soft": "cortex-m4f"}
#: The seeded steps a manifest's emulated cost is measured over (step_costs): 20 points of 10
#: steps, a few seconds per target; the benchmark takes 1,000.
MANIFEST_POINTS, MANIFEST_STEPS = 20, 200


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
    instructions, cycles : per step, (mean, max) over the steps that computed (an error status
        returns early); cycles from the Cortex-M4 model (codegen.emulate.CORTEX_M4_CYCLES), 0 on
        other machines.
    flash_cycles : the mean cycles per step with the code in flash at codegen.emulate's
        FLASH_WAIT_STATES, (ART off, ART on).
    stack : the largest stack high-water mark of any call [bytes]; stack_bound the header's
        ``<PREFIX>_STACK_BYTES``.
    prepare_instructions, init_instructions : one call each (the first point's).
    calls_per_step : (name, mean entries per step) of each library function or helper the
        computed steps called (:func:`library_functions`); none is a step with no call out.
    by_function : (name, mean instructions, mean cycles) per computed step of each function of
        the image the step ran, most instructions first (``emulated_run(..., by_function=True)``;
        empty otherwise): where the step's time goes.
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
    flash_cycles: tuple[float, float] = (0.0, 0.0)     # mean cycles with flash at 5 wait states: ART off, on
    calls_per_step: tuple[tuple[str, float], ...] = ()
    by_function: tuple[tuple[str, float, float], ...] = ()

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


def library_functions(elf: Path, manifest: dict) -> tuple[str, ...]:
    """The functions of the image ``elf`` that are not the module's code: the C library's math
    (every function of ``codegen.precision.LIBM_FUNCTIONS`` in double and float, and those the
    manifest lists), the soft-float helpers (``__aeabi_*``, ...), and memcpy, memset, memmove:
    what an emulated call's ``calls`` counts (issue 35 item 2)."""
    try:
        # pyelftools is optional (the cross extra): needed only where an image is emulated
        from elftools.elf.elffile import ELFFile
    except ImportError:
        raise CodegenError("reading an ELF image needs pyelftools: pip install 'fjrm-cg[cross]'") from None
    with open(elf, "rb") as fh:
        names = {s.name for s in ELFFile(fh).get_section_by_name(".symtab").iter_symbols()
                 if s.name and s["st_info"]["type"] == "STT_FUNC"}
    wanted = (set(manifest.get("libm", ())) | {"memcpy", "memset", "memmove"}
              | {name + suffix for name in LIBM_FUNCTIONS for suffix in ("", "f")})
    return tuple(sorted(name for name in names if name in wanted or is_soft_float_helper(name)))


def firmware(controller: Controller, scenario: ScenarioParams, target: Target, real: str, work: Path, *,
             math: str = "own", baked: bool = False) -> tuple[Path, Path]:
    """(the module's folder, its firmware image for ``target``) under ``work``: the module
    generated, with the target's libm for ``math="libm"`` (the kernels regenerated without the
    generator's own functions), linked at fixed addresses by :func:`codegen.cross.link_firmware`."""
    if math not in MATH_VARIANTS:
        raise ValueError(f"math {math!r}: one of {', '.join(MATH_VARIANTS)}")
    src = generate_controller_module(controller, scenario, work / f"{target.name}-{real}-{math}", real=real,
                                     baked=baked)
    extra = []
    if math == "libm" and REALS[real].own_math:
        spec = controller_module_spec(controller, scenario, real=real, baked=baked)
        generate(spec.kernels, src, f"{spec.prefix}_kernels", real=replace(REALS[real], own_math=()),
                 freestanding=True, reread=True)
        if target.triple.startswith("thumb"):
            stub = src / "expm1f_stub.c"
            stub.write_text(expm1f_stub_text())
            extra.append(stub)
    return src, link_module(src, read_manifest(src), target, src, extra=extra)


def link_module(folder: Path, manifest: dict, target: Target, work: Path, *, extra: list[Path] = ()) -> Path:
    """The firmware image of the generated module in ``folder`` (its API and kernels, with the
    ``extra`` sources) for ``target``, written under ``work``."""
    px = manifest["prefix"]
    sources = [folder / f"{px}.c", folder / f"{px}_kernels.c", *extra]
    Path(work).mkdir(parents=True, exist_ok=True)
    return link_firmware(sources, target, Path(work) / f"{px}-{target.name}.elf",
                         exports=module_exports(px, bool(manifest.get("baked"))))


def _trajectories(controller: Controller, scenario: ScenarioParams, manifest: dict, points: int, steps: int,
                  seed: int):
    """Per seeded point of :func:`fjrm_cg.studies.crosscheck.random_points`: (t0, y0, xs, p, [(t, y)]),
    ``steps / points`` samples from its state with the positions moving at the measured
    velocities, y_k = m(t_k, x + k Ts [dq; 0; dqm; 0]) with m what the controller measures
    (:func:`fjrm_cg.run.sampled.controller_measurement`: the scenario's reference at t_k appended
    for a runtime-reference module).  A baked module's p are its defaults (its constants)."""
    n = controller.n
    measured = controller_measurement(controller, scenario)
    defaults = controller.require_parametric().defaults_array()
    ts_at = _ts_index(manifest)
    per = steps // points
    for t0, y, xs, p in random_points(controller, scenario, points, seed):
        if manifest.get("baked"):
            p = defaults
        ts = float(p[ts_at])
        x = y[:4 * n]
        velocity = np.concatenate([x[n:2 * n], np.zeros(n), x[3 * n:4 * n], np.zeros(n)])
        yield t0, y, xs, p, [(t0 + j * ts, measured(t0 + j * ts, x + j * ts * velocity)) for j in range(per)]


def emulated_run(controller: Controller, scenario: ScenarioParams, target: Target, real: str, work: Path, *,
                 math: str = "own", points: int = 20, steps: int = 1000, seed: int = EMULATION_SEED,
                 count: bool = True, baked: bool = False, by_function: bool = False) -> EmulatedRun:
    """``points`` seeded starting points (t0, y, xi, p) of :func:`fjrm_cg.studies.crosscheck.random_points`,
    each prepared, initialised (compared) and stepped ``steps / points`` times from its xi
    (:func:`_trajectories`), on the emulated ``target`` and on the host build (gcc), the results
    compared bit for bit.  A baked module is initialised and stepped with its constants; with
    ``by_function``, each step's cost by function (:attr:`EmulatedRun.by_function`)."""
    src, elf = firmware(controller, scenario, target, real, work, math=math, baked=baked)
    manifest = read_manifest(src)
    host = build_controller_module(src, work / f"host-{target.name}-{real}-{math}",
                                   prefix=manifest["prefix"]).ctypes()
    emu = EmulatedModule(Emulator(elf, _MACHINE[target.name], count=count, soft_float=target is SOFT_FLOAT_M4,
                                  calls=library_functions(elf, manifest), by_function=by_function), manifest)
    return _drive(emu, host, _trajectories(controller, scenario, manifest, points, steps, seed), target,
                  real, math, src / f"{manifest['prefix']}.h")


def _drive(emu: EmulatedModule, host, trajectories, target: Target, real: str, math: str,
           header: Path) -> EmulatedRun:
    """Run the ``trajectories`` on the emulated module and, unless ``host`` is None, on the
    host's; the comparison and the costs."""
    dt = emu.dtype
    worst, worst_setup, first, rel, same, failed = 0.0, 0.0, -1, 0.0, True, 0
    instr, cycles, stalls, computed, stack = [], [], [], [], 0
    calls: dict[str, int] = {}
    by_function: dict[str, dict[str, list[int]]] = {"ok": {}, "all": {}}
    prep_n = init_n = 0
    for k, (t0, y, xs, p, samples) in enumerate(trajectories):
        p = p.astype(dt)
        prep_h = prep_e = np.zeros(1, dt)
        if not emu.baked:
            prep_h, prep_e = np.zeros(max(emu.nprep, 1), dt), np.zeros(max(emu.nprep, 1), dt)
            status_e, cost = emu.prepare_raw(p, prep_e)
            if host is not None:
                same &= host.prepare_raw(p, prep_h) == status_e
                # the entries only: the last is prepare's tag, a checksum of their bits, equal
                # exactly when they are (a 1-ulp libm difference makes another tag; each block's
                # own tag is checked by its step_prepared)
                worst_setup = max(worst_setup, _ulps(prep_h[:-1], prep_e[:-1]))
            else:
                prep_h = prep_e
            stack = max(stack, cost.stack)
            prep_n = prep_n or cost.instructions
        xi_h, xi_e = np.zeros(emu.nx, dt), np.zeros(emu.nx, dt)
        status_e, cost = emu.init_raw(t0, y.astype(dt), p, xi_e)
        if host is not None:
            same &= host.init_raw(t0, y.astype(dt), None if emu.baked else p, xi_h) == status_e
            worst_setup = max(worst_setup, _ulps(xi_h, xi_e))
        stack = max(stack, cost.stack)
        init_n = init_n or cost.instructions
        xi_h, xi_e = xs.astype(dt), xs.astype(dt)
        u_h, u_e = np.zeros(emu.nu, dt), np.zeros(emu.nu, dt)
        for t, yk in samples:
            yk = yk.astype(dt)
            if emu.baked:
                status_e, cost = emu.step_raw(t, yk, xi_e, u_e)
            else:
                status_e, cost = emu.step_prepared_raw(t, yk, xi_e, prep_h, u_e)
            instr.append(cost.instructions)
            cycles.append(cost.cycles)
            if not step_failed(status_e):
                for name, times in cost.calls:
                    calls[name] = calls.get(name, 0) + times
            # the profile of the computed steps, or of all when none computed (as the means below)
            for key in ("ok", "all") if not step_failed(status_e) else ("all",):
                for name, n_instr, n_cycles in cost.by_function:
                    acc = by_function[key].setdefault(name, [0, 0])
                    acc[0] += n_instr
                    acc[1] += n_cycles
            stalls.append(cost.flash_stalls)
            computed.append(not step_failed(status_e))
            stack = max(stack, cost.stack)
            if host is None:
                failed += step_failed(status_e)
                continue
            status_h = (host.step_raw(t, yk, xi_h, None, u_h) if emu.baked
                        else host.step_prepared_raw(t, yk, xi_h, prep_h, u_h))
            same &= status_h == status_e
            failed += step_failed(status_h)
            d = max(_ulps(u_h, u_e), _ulps(xi_h, xi_e))
            if d and first < 0:
                first = len(instr) - 1
            worst = max(worst, d)
            for a, b in ((u_e, u_h), (xi_e, xi_h)):
                scale = float(np.max(np.abs(b.astype(np.float64))))
                if scale > 0:
                    rel = max(rel, float(np.max(np.abs(a.astype(np.float64) - b))) / scale)
    bound = header_stack_bytes(header.read_text(), emu.prefix)
    # the cost of a step is that of the steps that computed: an error status returns early
    ok = np.asarray(computed) if any(computed) else np.ones(len(instr), bool)
    instr_ok, cycles_ok = np.asarray(instr)[ok], np.asarray(cycles)[ok]
    stalls_ok = np.asarray(stalls, dtype=float).reshape(-1, 2)[ok]
    return EmulatedRun(target=target.name, real=real, math=math, steps=len(instr), max_ulp=worst,
                       max_ulp_setup=worst_setup, first_difference=first, max_rel=rel, statuses_equal=bool(same),
                       nonzero_steps=int(failed), instructions=(float(np.mean(instr_ok)), int(np.max(instr_ok))),
                       cycles=(float(np.mean(cycles_ok)), int(np.max(cycles_ok))),
                       flash_cycles=(float(np.mean(cycles_ok + stalls_ok[:, 0])), float(np.mean(cycles_ok + stalls_ok[:, 1]))),
                       stack=stack, stack_bound=bound,
                       prepare_instructions=prep_n, init_instructions=init_n,
                       calls_per_step=tuple((name, times / max(int(np.sum(ok)), 1)) for name, times in sorted(calls.items())),
                       by_function=tuple(sorted(((name, i / max(int(np.sum(ok)), 1), c / max(int(np.sum(ok)), 1))
                                                 for name, (i, c) in by_function["ok" if any(computed) else "all"].items()),
                                                key=lambda x: (-x[1], x[0]))))


def step_costs(folder: Path, manifest: dict, controller: Controller, scenario: ScenarioParams, work: Path, *,
               points: int = MANIFEST_POINTS, steps: int = MANIFEST_STEPS,
               seed: int = EMULATION_SEED) -> dict[str, dict]:
    """The emulated cost of the module in ``folder`` on each target of its manifest the emulator
    runs (:data:`EMULATED_TARGETS`; the Cortex-M4F for a float module only), for its manifest
    (issue 23 item 3): instructions and model cycles per step (mean, max) over the seeded steps
    of :func:`_trajectories`, instructions of
    prepare and init, the stack's high-water mark, and how they were measured.  Deterministic:
    the image, the points and the count are."""
    out = {}
    for target in (TARGETS[name] for name in manifest.get("targets", {}) if name in TARGETS):
        machine = EMULATED_TARGETS.get(target.name)
        # a double module on bare metal does not link: zig's compiler_rt has no expm1 (and its
        # double is soft on the M4F's single-precision FPU anyway; docs/deployment.md)
        if machine is None or (machine == "cortex-m4f" and manifest["real"] != "float"):
            continue
        elf = link_module(folder, manifest, target, work)
        emu = EmulatedModule(Emulator(elf, machine, count=True, calls=library_functions(elf, manifest)), manifest)
        r = _drive(emu, None, _trajectories(controller, scenario, manifest, points, steps, seed), target,
                   manifest["real"], "own", folder / f"{manifest['prefix']}.h")
        entry = {"steps": r.steps, "seed": seed, "points": points, "error_steps": r.nonzero_steps,
                 "instructions_per_step": {"mean": round(r.instructions[0], 1), "max": r.instructions[1]},
                 "stack_high_water": r.stack, "init_instructions": r.init_instructions,
                 # what a step still calls out to: a library function's or helper's entries
                 "library_calls_per_step": {name: round(mean, 2) for name, mean in r.calls_per_step}}
        if not emu.baked:
            entry["prepare_instructions"] = r.prepare_instructions
        if machine == "cortex-m4f":
            entry["cycles_per_step"] = {"mean": round(r.cycles[0], 1), "max": r.cycles[1],
                                        "model": "codegen.emulate.CORTEX_M4_CYCLES"}
            entry["cycles_per_step_flash"] = {
                "art_off": round(r.flash_cycles[0], 1), "art_on": round(r.flash_cycles[1], 1),
                "model": f"prefetch on: a {FLASH_LINE_BYTES}-byte flash line reached in sequence is free, one reached "
                         f"by a branch costs {FLASH_WAIT_STATES} wait states unless in the flash's buffer (ART off) or "
                         f"in ART's {ART_CACHE_LINES}-line LRU cache (ART on); data reads from flash not modelled "
                         "(codegen.emulate)"}
        out[target.name] = entry
    return out


def _ts_index(manifest: dict) -> int:
    """The offset of the sample time in p (the manifest's parameter blocks)."""
    name, off = manifest["parameters"]["sample_time"], 0
    for block, size in manifest["parameters"]["blocks"]:
        if block == name:
            return off
        off += size
    raise KeyError(name)
