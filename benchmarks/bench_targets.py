"""Benchmark: what the generated controller costs on each cross target (issue 10).

Usage::

    python benchmarks/bench_targets.py [--record]

For the Section 4 DNISMCO module in double and in float, runtime parameters and baked: the
API and kernels compiled by ``zig cc`` with the module's strict flags (-O2) for
aarch64-linux-musl, arm-linux-musleabihf and a bare-metal Cortex-M4F, and, as the peer, by the
host's gcc for x86-64 Linux.  Prints ``size``'s text/data/bss (text includes read-only data)
and the worst stack frame, a table for the README, and one JSON line per build.  The same
figures are in each committed module's manifest (``fjrm-cg codegen --targets all``).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from codegen.cross import TARGETS, cross_compile, elf_sizes, stack_frames, worst_frame, zig_command  # noqa: E402
from codegen.spec import MODULE_FLAGS  # noqa: E402
from fjrm_cg import build_controller  # noqa: E402
from fjrm_cg.studies.cmodule import SHIPPED_REFERENCE, generate_controller_module, module_prefix  # noqa: E402
from symbolic import ScenarioParams  # noqa: E402

from benchmarks.record import Recorder, add_record_option  # noqa: E402


def host_build(sources: list[Path], work: Path) -> dict:
    """The peer: gcc for this x86-64 machine, the same flags, sizes and stack frames."""
    text = data = bss = 0
    frames = []
    for src in sources:
        obj = work / (src.stem + ".o")
        subprocess.run(["gcc", *MODULE_FLAGS, "-fstack-usage", "-c", str(src), "-o", str(obj)], check=True,
                       cwd=work)
        s = elf_sizes(obj)
        text, data, bss = text + s["text"], data + s["data"], bss + s["bss"]
        frames += stack_frames(work / (src.stem + ".su"))
    worst = worst_frame(frames)
    return {"text": text, "data": data, "bss": bss, "worst_frame": {"function": worst[0], "bytes": worst[1]}}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_record_option(parser)
    args = parser.parse_args()
    rec = Recorder("targets", record=args.record)
    if zig_command() is None:
        print("zig cc not installed: pip install 'fjrm-cg[cross]'", file=sys.stderr)
        return 2
    sc = ScenarioParams.section4()
    controller = build_controller("dnismco", sc, reference=SHIPPED_REFERENCE)     # the committed modules' form
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for real in ("double", "float"):
            for baked in (False, True):
                variant = f"{real}{', baked' if baked else ''}"
                px = module_prefix(controller, real)
                src = generate_controller_module(controller, sc, Path(tmp) / f"{real}{baked}", baked=baked, real=real)
                sources = [src / f"{px}.c", src / f"{px}_kernels.c"]
                work = Path(tmp) / f"host{real}{baked}"
                work.mkdir()
                rows.append((variant, "x86_64-linux (gcc, the peer)", host_build(sources, work)))
                for t in TARGETS.values():
                    rows.append((variant, t.name, cross_compile(sources, t).as_dict()))
    print("| module | target | text [B] | data [B] | bss [B] | worst stack frame [B] |")
    print("| --- | --- | ---: | ---: | ---: | --- |")
    for variant, target, r in rows:
        wf = r["worst_frame"]
        print(f"| {variant} | {target} | {r['text']:,} | {r['data']} | {r['bss']} | {wf['bytes']:,} "
              f"(`{wf['function']}`) |")
    for variant, target, r in rows:
        rec.emit({"module": variant, "target": target, **r})
    rec.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
