"""Cross-compiling a generated module for other targets with ``zig cc`` (the ``ziglang`` pip
package), and what it costs there: section sizes read from the objects' ELF headers and the
worst stack frame from clang's stack-usage file.

The module's API and kernels include no C library header, so the same sources build for a
Linux target and for bare-metal Cortex-M4F and M7 with their FPUs (docs/deployment.md
"Deployment"); for Arm targets the float ABI, FPU and soft-float calls of the objects are read
from their build attributes and symbol tables.  Nothing here knows about
robots; nothing prints, changes directory or uses a shell.
"""

from __future__ import annotations

import importlib.util
import re
import shutil
import struct
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Sequence

from .errors import CodegenError, CompileError
from .render import render
from .spec import MODULE_FLAGS

__all__ = ["Target", "TARGETS", "zig_command", "CrossBuild", "ArmFloat", "arm_float", "is_soft_float_helper", "cross_compile", "elf_sizes",
           "stack_frames", "worst_frame", "MemoryMap", "CORTEX_M_MEMORY", "link_firmware"]


@dataclass(frozen=True)
class Target:
    """A cross target: ``zig cc -target <triple> [-mcpu=<cpu>]``."""

    name: str
    triple: str
    cpu: str = ""
    doc: str = ""

    def flags(self) -> list[str]:
        return ["-target", self.triple] + ([f"-mcpu={self.cpu}"] if self.cpu else [])


#: The targets, by name.  The Cortex-M CPUs name their FPU feature: zig's plain ``cortex_m4``
#: has none, and built soft-float calls into objects tagged for the VFP registers (issue 23).
TARGETS = MappingProxyType({t.name: t for t in (
    Target("aarch64-linux-musl", "aarch64-linux-musl", doc="64-bit Arm Linux (Raspberry Pi 4/5, Jetson)"),
    Target("arm-linux-musleabihf", "arm-linux-musleabihf", doc="32-bit Arm Linux, hard float"),
    Target("cortex-m4f", "thumb-freestanding-eabihf", cpu="cortex_m4+vfp4d16sp",
           doc="bare-metal Cortex-M4F, FPv4-SP-D16: single precision in hardware, double in software; no C library"),
    Target("cortex-m7", "thumb-freestanding-eabihf", cpu="cortex_m7+fp_armv8d16",
           doc="bare-metal Cortex-M7, FPv5-D16: single and double precision in hardware; no C library"),
)})


def zig_command() -> list[str] | None:
    """The command that runs ``zig`` (the ``ziglang`` package, else ``zig`` on PATH), or None."""
    if importlib.util.find_spec("ziglang") is not None:
        return [sys.executable, "-m", "ziglang"]
    exe = shutil.which("zig")
    return [exe] if exe else None


@dataclass(frozen=True)
class CrossBuild:
    """One module compiled for one target.

    Attributes
    ----------
    target : the :class:`Target` name.
    text, data, bss : bytes, as ``size`` counts them (text includes read-only data).
    worst_frame : (function, bytes) of the largest stack frame.
    """

    target: str
    text: int
    data: int
    bss: int
    worst_frame: tuple[str, int]
    float_abi: str = ""                  # Arm: "hard" (float arguments in VFP registers) or "soft"
    fp_arch: int | None = None           # Arm: Tag_FP_arch of the objects (None: no FPU instructions)
    soft_float_calls: tuple[str, ...] = ()   # the runtime's soft-float helpers the objects call

    def as_dict(self) -> dict:
        out = {"text": self.text, "data": self.data, "bss": self.bss,
               "worst_frame": {"function": self.worst_frame[0], "bytes": self.worst_frame[1]}}
        if self.float_abi:
            out["float"] = {"abi": self.float_abi, "fp_arch": self.fp_arch,
                            "soft_float_calls": list(self.soft_float_calls)}
        return out


def cross_compile(sources: Sequence[Path | str], target: Target, *, flags: Sequence[str] = MODULE_FLAGS,
                  zig: Sequence[str] | None = None) -> CrossBuild:
    """Compile ``sources`` (C files, each to an object) for ``target`` with the strict flags;
    :class:`CompileError` with the compiler's messages when one is rejected."""
    zig = list(zig) if zig is not None else zig_command()
    if zig is None:
        raise CodegenError("zig not found: install the ziglang package ('pip install .[cross]')")
    totals = {"text": 0, "data": 0, "bss": 0}
    frames: list[tuple[str, int]] = []
    floats: list[ArmFloat] = []
    with tempfile.TemporaryDirectory() as tmp:
        for src in map(Path, sources):
            obj = Path(tmp) / (src.stem + ".o")
            su = Path(tmp) / (src.stem + ".su")
            cmd = [*zig, "cc", *target.flags(), *flags, "-fstack-usage", "-Xclang", "-stack-usage-file",
                   "-Xclang", str(su), "-I", str(src.parent), "-c", str(src), "-o", str(obj)]
            proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
            if proc.returncode != 0:
                raise CompileError(f"{target.name}: {' '.join(cmd)} failed ({proc.returncode}):\n{proc.stderr}")
            for key, value in elf_sizes(obj).items():
                totals[key] += value
            frames += stack_frames(su)
            if target.triple.startswith(("thumb", "arm")):
                floats.append(arm_float(obj))
    extra = {}
    if floats:
        abis = {f.abi for f in floats}
        arch = {f.fp_arch for f in floats if f.fp_arch is not None}
        extra = {"float_abi": "/".join(sorted(abis)), "fp_arch": max(arch) if arch else None,
                 "soft_float_calls": tuple(sorted({c for f in floats for c in f.soft_float_calls}))}
    return CrossBuild(target=target.name, worst_frame=worst_frame(frames), **totals, **extra)


@dataclass(frozen=True)
class ArmFloat:
    """How an Arm object does floating point: its float ABI from the build attributes
    (Tag_ABI_VFP_args: "hard" passes floats in VFP registers), its FPU (Tag_FP_arch, None
    without one), and the soft-float helpers (``__aeabi_f*``, ``__aeabi_d*``) it calls."""

    abi: str
    fp_arch: int | None
    soft_float_calls: tuple[str, ...]


#: The run-time ABI's floating-point helpers (the Arm RTABI's ``__aeabi_d*``, ``__aeabi_f*``,
#: ``__aeabi_cd*``, ``__aeabi_cf*`` and every conversion to a real, ``__aeabi_ul2d`` included) and
#: compiler-rt's generic ones (``__adddf3``, ``__floatundidf``, ``__fixdfdi``, ``__extendsfdf2``...);
#: the integer helpers (``__aeabi_idiv``, ``__aeabi_lmul``, ``__aeabi_memcpy``) are not.
_SOFT_FLOAT = re.compile(r"__aeabi_(?:[dfh]|c[df])\w*|__aeabi_\w+2[dfh]|__(?:float|fix|extend|trunc)\w+|__\w+[sdt]f[23]")


def is_soft_float_helper(name: str) -> bool:
    """Whether the undefined symbol ``name`` is a soft-float helper (:data:`_SOFT_FLOAT`)."""
    return _SOFT_FLOAT.fullmatch(name) is not None


def arm_float(path: Path | str) -> ArmFloat:
    """The :class:`ArmFloat` of an Arm ELF object, read with pyelftools (the ``cross`` extra)."""
    try:
        # pyelftools is optional (the cross extra), as zig is: imported when an Arm object is read
        from elftools.elf.elffile import ELFFile
    except ImportError:
        raise CodegenError("reading Arm build attributes needs pyelftools: pip install 'fjrm-cg[cross]'") from None
    with open(path, "rb") as fh:
        elf = ELFFile(fh)
        tags: dict[str, object] = {}
        attrs = elf.get_section_by_name(".ARM.attributes")
        if attrs is not None:
            for sub in attrs.iter_subsections():
                for subsub in sub.iter_subsubsections():
                    tags.update((a.tag, a.value) for a in subsub.iter_attributes())
        symtab = elf.get_section_by_name(".symtab")
        undefined = [s.name for s in (symtab.iter_symbols() if symtab is not None else ())
                     if s["st_shndx"] == "SHN_UNDEF" and s.name]
    calls = tuple(sorted(n for n in undefined if is_soft_float_helper(n)))
    arch = tags.get("TAG_FP_ARCH")
    return ArmFloat(abi="hard" if tags.get("TAG_ABI_VFP_ARGS") == 1 else "soft",
                    fp_arch=int(arch) if arch else None, soft_float_calls=calls)


@dataclass(frozen=True)
class MemoryMap:
    """Where a bare-metal image lives: flash (code, constants) and RAM [addresses, bytes]."""

    flash_origin: int
    flash_length: int
    ram_origin: int
    ram_length: int


#: An STM32F4-like Cortex-M4F: 1 MiB of flash at 0x08000000, 192 KiB of RAM at 0x20000000.
CORTEX_M_MEMORY = MemoryMap(flash_origin=0x0800_0000, flash_length=1 << 20, ram_origin=0x2000_0000,
                            ram_length=192 << 10)


def link_firmware(sources: Sequence[Path | str], target: Target, out: Path | str, *, exports: Sequence[str],
                  flags: Sequence[str] = MODULE_FLAGS, memory: MemoryMap = CORTEX_M_MEMORY,
                  zig: Sequence[str] | None = None) -> Path:
    """Compile and link ``sources`` for ``target`` into the executable ELF ``out``, at fixed
    addresses and with no start-up code, keeping the functions ``exports`` (the first is the
    entry): for a Cortex-M target the image of ``templates/firmware_cortex_m.ld.in`` in
    ``memory``, with zig's compiler_rt (the soft-float helpers and its libm functions); for a
    Linux target a static executable (its C library's libm).  :class:`CompileError` with the
    compiler's messages when a source or the link fails."""
    zig = list(zig) if zig is not None else zig_command()
    if zig is None:
        raise CodegenError("zig not found: install the ziglang package ('pip install .[cross]')")
    if not exports:
        raise CodegenError("link_firmware: name at least one function to keep (the entry)")
    out = Path(out)
    keep = [f"-Wl,--entry={exports[0]}", *(f"-Wl,-u,{name}" for name in exports)]
    with tempfile.TemporaryDirectory() as tmp:
        if target.triple.startswith("thumb"):
            script = Path(tmp) / "firmware.ld"
            script.write_text(render("firmware_cortex_m.ld.in", entry=exports[0],
                                     flash_origin=f"0x{memory.flash_origin:08X}", flash_length=memory.flash_length,
                                     ram_origin=f"0x{memory.ram_origin:08X}", ram_length=memory.ram_length))
            layout = ["-T", str(script)]
        else:
            layout = ["-static"]
        includes = sorted({str(Path(src).parent) for src in sources})
        cmd = [*zig, "cc", *target.flags(), *flags, *(f"-I{d}" for d in includes), *layout, *keep,
               *map(str, sources), "-o", str(out)]
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise CompileError(f"{target.name}: {' '.join(cmd)} failed ({proc.returncode}):\n{proc.stderr}")
    return out


def worst_frame(frames: Sequence[tuple[str, int]]) -> tuple[str, int]:
    """The largest of (function, bytes) frames (ties by name, so the answer is deterministic)."""
    return max(frames, key=lambda f: (f[1], f[0])) if frames else ("", 0)


def stack_frames(path: Path | str) -> list[tuple[str, int]]:
    """(function, bytes) of each line of a stack-usage file (``file:line:col:function<TAB>bytes<TAB>kind``)."""
    out = []
    for line in Path(path).read_text().splitlines():
        parts = line.split("\t")
        if len(parts) >= 2 and parts[1].isdigit():
            out.append((parts[0].rsplit(":", 1)[-1], int(parts[1])))
    return out


_SHF_ALLOC, _SHF_WRITE, _SHF_EXECINSTR = 0x2, 0x1, 0x4
_SHT_NOBITS = 8


def elf_sizes(path: Path | str) -> dict[str, int]:
    """Section sizes of an ELF object as ``size`` (Berkeley) counts them: ``text`` (allocated,
    not writable: code and read-only data), ``data`` (allocated, writable, with contents) and
    ``bss`` (allocated, no contents) [bytes]."""
    b = Path(path).read_bytes()
    if b[:4] != b"\x7fELF":
        raise CodegenError(f"{path}: not an ELF file")
    is64, end = b[4] == 2, "<" if b[5] == 1 else ">"
    if is64:
        shoff = struct.unpack_from(end + "Q", b, 0x28)[0]
        shentsize, shnum = struct.unpack_from(end + "HH", b, 0x3A)
        fmt = end + "IIQQQQ"
    else:
        shoff = struct.unpack_from(end + "I", b, 0x20)[0]
        shentsize, shnum = struct.unpack_from(end + "HH", b, 0x2E)
        fmt = end + "IIIIII"
    out = {"text": 0, "data": 0, "bss": 0}
    for i in range(shnum):
        _, sh_type, flags, _, _, size = struct.unpack_from(fmt, b, shoff + i * shentsize)
        if not flags & _SHF_ALLOC:
            continue
        key = "bss" if sh_type == _SHT_NOBITS else ("data" if flags & _SHF_WRITE else "text")
        out[key] += size
    return out
