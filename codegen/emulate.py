"""Running a linked firmware image (:func:`codegen.cross.link_firmware`) in the unicorn
instruction-set emulator, function by function: arguments passed as the target's procedure
call standard passes them, instructions counted, a cycle estimate for the Cortex-M4 from a
stated per-instruction model, and the stack's high-water mark.

Two machines: a Cortex-M4 with its FPU (Thumb-2, M profile: the ``cortex-m4f`` target's
image; AAPCS with the VFP variant, floats in s0-s15 and doubles in d0-d7) and an AArch64 core
(the ``aarch64-linux-musl`` target's static image, no operating system needed: the module
makes no system call).  Nothing here knows about robots; nothing prints.

The cycle model (:data:`CORTEX_M4_CYCLES`, from the Cortex-M4 Technical Reference Manual's
instruction timings, zero-wait-state memory): one cycle per instruction, with these
exceptions: a load or store of one register 2, of N registers (LDM, STM, PUSH, POP, VLDM,
VSTM, VPUSH, VPOP; N words) 1 + N, LDRD/STRD 3, MLA/MLS 2, SDIV/UDIV 12 (the manual's worst
case of 2-12), VMLA/VMLS/VNMLA/VNMLS/VFMA/VFMS/VFNMA/VFNMS 3, VDIV and VSQRT 14, and a taken
branch (any change of the program counter other than to the next instruction, a function's
return included) 2 more, the pipeline refill P of the manual's 1 + P, of 1-3.
"""

from __future__ import annotations

import bisect
import struct
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Sequence

import numpy as np

from .cross import CORTEX_M_MEMORY, MemoryMap
from .errors import CodegenError
from .render import render

__all__ = ["expm1f_stub_text", "CORTEX_M4_CYCLES", "FLASH_WAIT_STATES", "FLASH_LINE_BYTES", "ART_CACHE_LINES", "thumb_costs", "CallCost", "Emulator", "module_exports", "EmulatedModule"]

#: The cycle model of the Cortex-M4 (module docstring), by instruction class [cycles].
CORTEX_M4_CYCLES = MappingProxyType({
    "default": 1, "load_store": 2, "multiple_base": 1, "dual": 3, "mla": 2, "divide": 12,
    "fp_mac": 3, "fp_divide_sqrt": 14, "taken_branch": 2,
})

#: The flash models beside the zero-wait one (issue 35; an STM32F4 at 168 MHz, prefetch on): a
#: 128-bit flash line reached in sequence is prefetched while the one before it executes (no
#: stall: a line's 4-8 instructions take at least the 5 wait cycles); a line reached by a taken
#: branch costs FLASH_WAIT_STATES cycles, with the ART accelerator off whenever it is not the line
#: in the flash's buffer, with it on only on a miss of its instruction cache (ART_CACHE_LINES
#: lines, least recently used out, every fetched line kept).  Data read from flash (constants) is
#: not modelled: both count instruction fetches only.
FLASH_WAIT_STATES = 5
FLASH_LINE_BYTES = 16
ART_CACHE_LINES = 64

#: The word painted over the stack before a call: the high-water mark is the lowest word
#: changed (a stored value equal to it would hide one word: measured, never an upper bound).
_PAINT = 0xA5C3_5A3C
#: A counted call that executes more blocks than this is stopped (an emulated endless loop);
#: a count, not unicorn's timeout, which starts a timer thread per call (20 ms each).
_MAX_BLOCKS = 50_000_000
#: Bytes kept free above the entry stack pointer for the arguments passed on the stack.
_ARG_AREA = 256


def _thumb_instruction(hw1: int, hw2: int) -> tuple[int, int]:
    """(bytes, cycles) of the Thumb-2 instruction whose first halfwords are ``hw1``, ``hw2``,
    under :data:`CORTEX_M4_CYCLES` without the taken-branch refill."""
    c = CORTEX_M4_CYCLES
    if (hw1 >> 11) not in (0b11101, 0b11110, 0b11111):          # 16-bit
        if (hw1 & 0xF800) == 0x4800 or (hw1 & 0xF000) == 0x5000 or (hw1 & 0xE000) == 0x6000 \
                or (hw1 & 0xF000) in (0x8000, 0x9000):
            return 2, c["load_store"]                          # LDR literal, register/immediate/SP offset
        if (hw1 & 0xFE00) in (0xB400, 0xBC00):                  # PUSH, POP (bit 8: LR or PC)
            return 2, c["multiple_base"] + bin(hw1 & 0x1FF).count("1")
        if (hw1 & 0xF000) == 0xC000:                            # STM, LDM
            return 2, c["multiple_base"] + bin(hw1 & 0xFF).count("1")
        return 2, c["default"]
    if (hw1 & 0xFE00) == 0xE800:                                # load/store multiple, dual, table branch
        if hw1 & 0x0040 == 0:
            return 4, c["multiple_base"] + bin(hw2).count("1")
        if (hw1 & 0xFFF0) == 0xE8D0 and (hw2 & 0xFFE0) in (0xF000, 0xF010):
            return 4, c["load_store"]                          # TBB, TBH
        return 4, c["dual"]
    if (hw1 & 0xEC00) == 0xEC00 and ((hw2 >> 9) & 0x7) == 0b101:   # the FPU (coprocessors 10, 11)
        if hw1 & 0x0200 == 0:                                   # extension register load/store, 64-bit moves
            if (hw1 & 0xFFE0) == 0xEC40:
                return 4, c["default"] + 1                     # VMOV of two core registers
            if (hw1 >> 8) & 1 and not (hw1 >> 5) & 1:
                return 4, c["load_store"]                      # VLDR, VSTR
            return 4, c["multiple_base"] + (hw2 & 0xFF)        # VLDM, VSTM, VPUSH, VPOP: imm8 words
        if hw2 & 0x0010:
            return 4, c["default"]                             # VMOV core <-> single, VMRS, VMSR
        opc = ((hw1 >> 5) & 0x4) | ((hw1 >> 4) & 0x3)
        if opc in (0, 1, 5, 6):
            return 4, c["fp_mac"]
        if opc == 4 or (opc == 7 and (hw1 & 0xF) == 1 and ((hw2 >> 6) & 3) == 3):
            return 4, c["fp_divide_sqrt"]                      # VDIV, VSQRT
        return 4, c["default"]
    if (hw1 & 0xFE00) == 0xF800:                                # load/store single
        return 4, c["load_store"]
    if (hw1 & 0xFFF0) in (0xFB90, 0xFBB0):
        return 4, c["divide"]
    if (hw1 & 0xFFF0) == 0xFB00 and (hw2 & 0xF000) != 0xF000:
        return 4, c["mla"]                                     # MLA, MLS (MUL has Ra = 1111)
    return 4, c["default"]


def thumb_costs(code: bytes) -> tuple[int, int]:
    """(instructions, cycles) of a straight run of Thumb-2 code under :data:`CORTEX_M4_CYCLES`,
    without the taken-branch refill (which depends on where execution goes next)."""
    i = n = cycles = 0
    while i + 1 < len(code):
        hw1 = code[i] | code[i + 1] << 8
        hw2 = code[i + 2] | code[i + 3] << 8 if i + 3 < len(code) else 0
        size, cost = _thumb_instruction(hw1, hw2)
        i += size
        n += 1
        cycles += cost
    return n, cycles


@dataclass(frozen=True)
class CallCost:
    """What one emulated call cost.

    Attributes
    ----------
    instructions : instructions executed (a conditional one skipped in an IT block counts).
    cycles : the Cortex-M4 estimate under :data:`CORTEX_M4_CYCLES` (0 on AArch64: no model).
    stack : the stack's high-water mark below the entry stack pointer [bytes].
    flash_stalls : the wait cycles of the instruction fetches from flash at FLASH_WAIT_STATES,
        (ART off, ART on); (0, 0) on AArch64 (no model).
    calls : (name, times entered) of each function of the emulator's ``calls`` the call entered
        at least once (library functions and helpers: what a step still calls out to).
    by_function : (name, instructions, cycles) of each function of the image the call ran code
        of, most instructions first, when the emulator attributes (``by_function``); they sum to
        ``instructions`` and, the return's branch aside, to ``cycles``.
    """

    instructions: int
    cycles: int
    stack: int
    flash_stalls: tuple[int, int] = (0, 0)     # extra cycles, ART off and on (FLASH_WAIT_STATES)
    calls: tuple[tuple[str, int], ...] = ()
    by_function: tuple[tuple[str, int, int], ...] = ()


def _unicorn():
    try:
        # unicorn is optional (the cross and test extras): only emulating needs it
        import unicorn
        import unicorn.arm64_const     # (the same extra)
        import unicorn.arm_const       # (the same extra)
    except ImportError:
        raise CodegenError("emulating a firmware image needs unicorn: pip install 'fjrm-cg[cross]'") from None
    return unicorn


class Emulator:
    """One linked image in unicorn: ``arch`` ``"cortex-m4f"`` (Thumb-2 with the FPv4-SP FPU,
    flash and RAM of ``memory``; ``soft_float``: an image built without the FPU, floats passed
    in core registers) or ``"aarch64"``; buffers allocated in its RAM
    (:meth:`alloc`), functions called by name (:meth:`call`); with ``count``, every call's
    instructions and cycles counted (a Python hook per translated block: about 30 times slower),
    and the entries into each function named in ``calls`` (those the image has); with
    ``by_function`` too, the count of each function of the image (the one whose symbol is the
    nearest at or below a block's address: a profile, :attr:`CallCost.by_function`)."""

    _STACK_BYTES = 64 << 10      # the stack region: the top of the RAM (Cortex-M), its own map (AArch64)

    def __init__(self, elf: Path | str, arch: str, *, count: bool = False, soft_float: bool = False,
                 memory: MemoryMap = CORTEX_M_MEMORY, calls: Sequence[str] = (), by_function: bool = False) -> None:
        uc_mod = _unicorn()
        try:
            # pyelftools is optional (the cross extra): imported when an image is loaded
            from elftools.elf.elffile import ELFFile
        except ImportError:
            raise CodegenError("loading an ELF image needs pyelftools: pip install 'fjrm-cg[cross]'") from None
        self.arch = arch
        self.soft_float = soft_float and arch == "cortex-m4f"    # floats passed in core registers (AAPCS base)
        with open(elf, "rb") as fh:
            image = ELFFile(fh)
            symtab = image.get_section_by_name(".symtab")
            self.symbols = {s.name: s["st_value"] for s in symtab.iter_symbols()
                            if s.name and s["st_info"]["type"] == "STT_FUNC"}
            segments = [(seg["p_paddr"], seg.data(), seg["p_memsz"]) for seg in image.iter_segments()
                        if seg["p_type"] == "PT_LOAD"]
        arm, arm64 = uc_mod.arm_const, uc_mod.arm64_const
        if arch == "cortex-m4f":
            self.uc = uc_mod.Uc(uc_mod.UC_ARCH_ARM, uc_mod.UC_MODE_THUMB | uc_mod.UC_MODE_MCLASS)
            self.uc.ctl_set_cpu_model(arm.UC_CPU_ARM_CORTEX_M4)
            self.uc.mem_map(memory.flash_origin, memory.flash_length, uc_mod.UC_PROT_READ | uc_mod.UC_PROT_EXEC)
            self.uc.mem_map(memory.ram_origin, memory.ram_length)
            self._heap, self._heap_end = memory.ram_origin, memory.ram_origin + memory.ram_length - self._STACK_BYTES
            self._stack_top = memory.ram_origin + memory.ram_length
            self._stop = memory.flash_origin + memory.flash_length - 16
            self.uc.mem_write(self._stop, b"\x00\xbf" * 8)               # NOPs: never executed, only reached
            self._sp, self._lr = arm.UC_ARM_REG_SP, arm.UC_ARM_REG_LR
            self._int_regs = [arm.UC_ARM_REG_R0, arm.UC_ARM_REG_R1, arm.UC_ARM_REG_R2, arm.UC_ARM_REG_R3]
            self._ret = arm.UC_ARM_REG_R0
            self._word = 4
        elif arch == "aarch64":
            self.uc = uc_mod.Uc(uc_mod.UC_ARCH_ARM64, uc_mod.UC_MODE_ARM)
            self.uc.reg_write(arm64.UC_ARM64_REG_CPACR_EL1, 0x3 << 20)   # FP and SIMD enabled at EL1/EL0
            lo = min(a for a, _, _ in segments) & ~0xFFFF
            hi = (max(a + m for a, _, m in segments) + 0xFFFF) & ~0xFFFF
            self.uc.mem_map(lo, hi - lo)
            data = 0x7000_0000
            self.uc.mem_map(data, (1 << 20) + self._STACK_BYTES + 0x1000)
            self._heap, self._heap_end = data, data + (1 << 20)
            self._stack_top = data + (1 << 20) + self._STACK_BYTES
            self._stop = self._stack_top + 0x800
            self.uc.mem_write(self._stop, b"\x1f\x20\x03\xd5" * 4)      # NOPs
            self._sp, self._lr = arm64.UC_ARM64_REG_SP, arm64.UC_ARM64_REG_X30
            self._int_regs = [getattr(arm64, f"UC_ARM64_REG_X{i}") for i in range(8)]
            self._ret = arm64.UC_ARM64_REG_X0
            self._word = 8
        else:
            raise CodegenError(f"Emulator: unknown machine {arch!r} (cortex-m4f, aarch64)")
        self._fregs = {4: [getattr(arm if arch == "cortex-m4f" else arm64,
                                   f"UC_ARM{'' if arch == 'cortex-m4f' else '64'}_REG_S{i}") for i in range(8)],
                       8: [getattr(arm if arch == "cortex-m4f" else arm64,
                                   f"UC_ARM{'' if arch == 'cortex-m4f' else '64'}_REG_D{i}") for i in range(8)]}
        for addr, data, memsz in segments:
            self.uc.mem_write(addr, data + bytes(memsz - len(data)))
        self._entries = {self.symbols[name] & ~1: name for name in calls if name in self.symbols}
        self._calls: dict[str, int] = {}
        self._blocks: dict[tuple[int, int], tuple[int, int]] = {}
        self._count: list[int] = [0, 0, -1, 0]   # instructions, cycles, the address after the last block, blocks
        self._flash = [0, 0, -1]                 # stalls ART off, ART on, the line in the flash's buffer
        self._art: OrderedDict[int, None] = OrderedDict()   # ART's cache (kept across calls: a running loop's)
        self.count = count or by_function
        # (start address, name) of every function, sorted: the profile's attribution
        self._starts = sorted((a & ~1, n) for n, a in self.symbols.items()) if by_function else []
        self._start_keys = [a for a, _ in self._starts]
        self._by_function: dict[str, list[int]] = {}
        if self.count:       # installed once: blocks translated before a hook is added would never call it
            self.uc.hook_add(uc_mod.UC_HOOK_BLOCK, self._hook_block)

    def alloc(self, nbytes: int) -> int:
        """A buffer of ``nbytes`` in the image's RAM (8-byte aligned; never freed) [address]."""
        addr = (self._heap + 7) & ~7
        if addr + nbytes > self._heap_end:
            raise CodegenError(f"Emulator.alloc: {nbytes} B do not fit in the RAM left")
        self._heap = addr + nbytes
        return addr

    def write(self, addr: int, values: np.ndarray) -> None:
        self.uc.mem_write(addr, np.ascontiguousarray(values).tobytes())

    def read(self, addr: int, dtype: type, count: int) -> np.ndarray:
        return np.frombuffer(bytes(self.uc.mem_read(addr, count * np.dtype(dtype).itemsize)), dtype=dtype).copy()

    def _hook_block(self, uc, address: int, size: int, _user) -> None:
        key = (address, size)
        cost = self._blocks.get(key)
        if cost is None:
            cost = self._blocks[key] = (thumb_costs(bytes(uc.mem_read(address, size))) if self.arch == "cortex-m4f"
                                        else (size // 4, 0))
        count = self._count
        taken = count[2] >= 0 and address != count[2]
        branch = CORTEX_M4_CYCLES["taken_branch"] if taken and self.arch == "cortex-m4f" else 0
        count[1] += branch
        count[0] += cost[0]
        count[1] += cost[1]
        if self._starts:
            k = bisect.bisect_right(self._start_keys, address) - 1
            fn = self._by_function.setdefault(self._starts[k][1] if k >= 0 else "?", [0, 0])
            fn[0] += cost[0]
            fn[1] += cost[1] + branch
        count[2] = address + size
        if self.arch == "cortex-m4f" and self._in_flash(address):
            self._fetch_lines(address, size, taken or count[3] == 0)
        count[3] += 1
        entered = self._entries.get(address)
        if entered is not None:
            self._calls[entered] = self._calls.get(entered, 0) + 1
        if count[3] > _MAX_BLOCKS:
            count[0] = -1
            uc.emu_stop()

    def _in_flash(self, address: int) -> bool:
        m = CORTEX_M_MEMORY
        return m.flash_origin <= address < m.flash_origin + m.flash_length

    def _fetch_lines(self, address: int, size: int, branched: bool) -> None:
        """The flash lines of one executed block under the two flash models (FLASH_WAIT_STATES):
        only its first line can stall, and only when it was reached by a branch."""
        flash, art = self._flash, self._art
        first = address // FLASH_LINE_BYTES
        for line in range(first, (address + size - 1) // FLASH_LINE_BYTES + 1):
            jump = branched and line == first and line != flash[2]
            if jump:
                flash[0] += FLASH_WAIT_STATES
            if line in art:
                art.move_to_end(line)
            else:
                if jump:
                    flash[1] += FLASH_WAIT_STATES
                art[line] = None
                if len(art) > ART_CACHE_LINES:
                    art.popitem(last=False)
            flash[2] = line

    def call(self, name: str, args: Sequence[int | np.floating]) -> tuple[int, CallCost]:
        """Call the function ``name`` with ``args`` (Python ints: integers and addresses;
        ``np.float32``/``np.float64``: floating-point registers) and return (its integer
        result, its :class:`CallCost`; instructions and cycles when the emulator counts)."""
        uc_mod = _unicorn()
        if name not in self.symbols:
            raise CodegenError(f"Emulator.call: {name} is not a function of the image")
        if self.soft_float:          # the base standard: a float is its bits in the next core register
            args = [a if isinstance(a, int) else int(np.array([a]).view(np.uint32)[0]) for a in args]
        ints, floats = [a for a in args if isinstance(a, int)], [a for a in args if not isinstance(a, int)]
        stacked = ints[len(self._int_regs):]
        sp = self._stack_top - _ARG_AREA
        for k, v in enumerate(stacked):
            self.uc.mem_write(sp + self._word * k, struct.pack("<I" if self._word == 4 else "<Q", v))
        for reg, v in zip(self._int_regs, ints):
            self.uc.reg_write(reg, v)
        if self.arch == "cortex-m4f" and len({np.dtype(type(v)).itemsize for v in floats}) > 1:
            raise CodegenError("Emulator.call: floats and doubles mixed in one call (AAPCS-VFP back-filling: not done)")
        for k, v in enumerate(floats):          # s0, s1, ... or d0, d1, ... (AArch64: v0, v1, ... in order)
            size = np.dtype(type(v)).itemsize
            bits = np.array([v]).view(np.uint32 if size == 4 else np.uint64)[0]
            self.uc.reg_write(self._fregs[size][k], int(bits))
        bottom = self._stack_top - self._STACK_BYTES
        self.uc.mem_write(bottom, struct.pack("<I", _PAINT) * ((sp - bottom) // 4))
        self.uc.reg_write(self._sp, sp)
        self.uc.reg_write(self._lr, self._stop | (1 if self.arch == "cortex-m4f" else 0))
        self._count[:] = [0, 0, -1, 0]
        self._flash[:2] = [0, 0]
        self._calls = {}
        self._by_function = {}
        self.uc.emu_start(self.symbols[name] | (1 if self.arch == "cortex-m4f" else 0), self._stop)
        if self._count[0] < 0:
            raise CodegenError(f"Emulator.call: {name} ran more than {_MAX_BLOCKS:,} blocks (stopped)")
        pc = self.uc.reg_read(uc_mod.arm_const.UC_ARM_REG_PC if self.arch == "cortex-m4f"
                              else uc_mod.arm64_const.UC_ARM64_REG_PC)
        if pc & ~1 != self._stop:
            raise CodegenError(f"Emulator.call: {name} did not return (stopped at 0x{pc:x})")
        words = np.frombuffer(bytes(self.uc.mem_read(bottom, sp - bottom)), dtype="<u4")
        touched = np.flatnonzero(words != _PAINT)
        stack = int(sp - (bottom + 4 * touched[0])) if touched.size else 0
        instructions, cycles = self._count[0], self._count[1]
        if self.count and self.arch == "cortex-m4f":
            cycles += CORTEX_M4_CYCLES["taken_branch"]            # the return
        result = self.uc.reg_read(self._ret) & 0xFFFF_FFFF       # a C int
        result = result - (1 << 32) if result >= 1 << 31 else result
        return result, CallCost(instructions=instructions, cycles=cycles, stack=stack,
                                flash_stalls=(self._flash[0], self._flash[1]),
                                calls=tuple(sorted(self._calls.items())),
                                by_function=tuple(sorted(((n, i, c) for n, (i, c) in self._by_function.items()),
                                                         key=lambda x: (-x[1], x[0]))))


#: The API functions a firmware image of a module keeps (:func:`module_exports`).
_API = ("step_prepared", "init", "prepare", "default_params", "step")


def module_exports(prefix: str, baked: bool = False) -> list[str]:
    """The functions of a runtime-parameter (or baked) module a firmware image keeps, the step first."""
    names = ("step", "init") if baked else _API
    return [f"{prefix}_{name}" for name in names]


class EmulatedModule:
    """A generated module's API in an :class:`Emulator`, called as
    :class:`codegen.ctypes_api.CtypesModule` calls it on the host: the same arguments, the
    caller's arrays copied into the image's RAM and back.  ``manifest`` is the module's
    ``manifest.json`` (prefix, real type, sizes, baked).  A baked module has ``init`` and
    ``step`` without parameters (``p`` is then ignored) and no prepared block."""

    def __init__(self, emulator: Emulator, manifest: dict) -> None:
        self.em = emulator
        self.prefix = manifest["prefix"]
        self.baked = bool(manifest.get("baked"))
        self.dtype = np.float32 if manifest["real"] == "float" else np.float64
        sizes = manifest["sizes"]
        self.measurements = [size for _, size in sizes["measurements"]]
        self.nx, self.nu, self.np, self.nprep = sizes["nx"], sizes["nu"], sizes["np"], sizes["nprep"]
        item = np.dtype(self.dtype).itemsize
        self._y = [emulator.alloc(item * n) for n in self.measurements]
        self._p = emulator.alloc(item * max(self.np, 1))
        self._prep = emulator.alloc(item * max(self.nprep, 1))
        self._xi = emulator.alloc(item * self.nx)
        self._u = emulator.alloc(item * self.nu)

    def _put_y(self, y: np.ndarray) -> None:
        off = 0
        for addr, n in zip(self._y, self.measurements):
            self.em.write(addr, np.asarray(y[off:off + n], dtype=self.dtype))
            off += n

    def _runtime(self, function: str) -> None:
        if self.baked:
            raise CodegenError(f"EmulatedModule: {self.prefix} is baked; it has no {function}")

    def default_params(self) -> np.ndarray:
        self._runtime("default_params in the image")
        self.em.call(f"{self.prefix}_default_params", [self._p])
        return self.em.read(self._p, self.dtype, self.np)

    def prepare_raw(self, p: np.ndarray, prep: np.ndarray) -> tuple[int, CallCost]:
        """``<prefix>_prepare``: writes ``prep`` in place; (status, cost)."""
        self._runtime("prepare")
        self.em.write(self._p, np.asarray(p, dtype=self.dtype))
        status, cost = self.em.call(f"{self.prefix}_prepare", [self._p, self._prep])
        prep[:] = self.em.read(self._prep, self.dtype, len(prep))
        return status, cost

    def init_raw(self, t0: float, y0: np.ndarray, p: np.ndarray | None, xi: np.ndarray) -> tuple[int, CallCost]:
        """``<prefix>_init``: writes ``xi`` in place; (status, cost).  ``p`` is ignored for a
        baked module."""
        self._put_y(y0)
        self.em.write(self._xi, np.asarray(xi, dtype=self.dtype))
        args = [self.dtype(t0), *self._y]
        if not self.baked:
            self.em.write(self._p, np.asarray(p, dtype=self.dtype))
            args.append(self._p)
        status, cost = self.em.call(f"{self.prefix}_init", [*args, self._xi])
        xi[:] = self.em.read(self._xi, self.dtype, self.nx)
        return status, cost

    def _step(self, function: str, t: float, y: np.ndarray, xi: np.ndarray, block: list[int],
              u: np.ndarray) -> tuple[int, CallCost]:
        self._put_y(y)
        self.em.write(self._xi, np.asarray(xi, dtype=self.dtype))
        self.em.write(self._u, np.asarray(u, dtype=self.dtype))
        status, cost = self.em.call(f"{self.prefix}_{function}", [self.dtype(t), *self._y, self._xi, *block,
                                                                   self._u])
        xi[:] = self.em.read(self._xi, self.dtype, self.nx)
        u[:] = self.em.read(self._u, self.dtype, self.nu)
        return status, cost

    def step_prepared_raw(self, t: float, y: np.ndarray, xi: np.ndarray, prep: np.ndarray,
                          u: np.ndarray) -> tuple[int, CallCost]:
        """``<prefix>_step_prepared``: updates ``xi`` and writes ``u`` in place; (status, cost)."""
        self._runtime("step_prepared")
        self.em.write(self._prep, np.asarray(prep, dtype=self.dtype))
        return self._step("step_prepared", t, y, xi, [self._prep], u)

    def step_raw(self, t: float, y: np.ndarray, xi: np.ndarray, u: np.ndarray) -> tuple[int, CallCost]:
        """``<prefix>_step`` of a baked module: updates ``xi`` and writes ``u`` in place;
        (status, cost)."""
        if not self.baked:
            raise CodegenError(f"EmulatedModule: {self.prefix} takes parameters; step it with step_prepared_raw")
        return self._step("step", t, y, xi, [], u)


def expm1f_stub_text() -> str:
    """The C of an ``expm1f`` as e^x - 1 for a firmware linked against compiler_rt's math, which
    has none (the "compiler_rt" rows of the emulated builds; only ``prepare`` calls it)."""
    return render("expm1f_stub.c.in")
