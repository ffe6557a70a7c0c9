"""Benchmark: the peak memory of the long-horizon commands (issue 32 item 3, docs/reliability.md
"Memory on long horizons").

Usage::

    python benchmarks/bench_memory.py [--T 1000] [--commands crosscheck fmu ...] [--record]

Runs each command on Section 4 (its scenario file with T set) as a whole process, at the peer
horizon T = 10 s (the scenario's own) and at ``--T``, and reads the peak resident set size
from the kernel (``os.wait4``'s ``ru_maxrss``: the largest of the process and the
descendants it waited for: pool workers, the compiler, the demo programs).  The goal: at most
1 GB at T = 1000 s (crosscheck reached 21.7 GB at 122 s and fmu 1.6 GB at 120 s, both still
growing, before they streamed).  deploy-study runs one Ts without the sensor study, sweep two
plants, tune two evaluations on the scenario's plant alone: each keeps what it reports of a
run, not the run.  Prints a JSON line per command; exit status 1 when a goal is missed.  fmu
at T = 1000 s steps two FMUs 1e7 times through fmpy: about 20 minutes.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.record import Recorder, add_record_option  # noqa: E402

#: The peak resident set size a command may reach at the long horizon [MB].
GOAL_MB = 1024.0
#: The horizon of the peer run [s]: the scenario's own.
PEER_T = 10.0
_ENTRY = "import sys; from fjrm_cg.cli import main; sys.exit(main())"
#: Each command's own options (its smallest run that still does the whole job once).
COMMANDS = {"crosscheck": [], "fmu": [], "deploy-study": ["--Ts", "1e-4", "--no-sensors"],
            "sweep": ["--n", "2", "--seed", "0"], "tune": ["--evaluations", "2", "--plants", "0", "--no-figures"]}


def _scenario(T: float, folder: Path) -> Path:
    """Section 4's scenario file with horizon ``T``."""
    import dataclasses

    from fjrm_cg.io.scenario_file import builtin_scenario, scenario_text
    path = folder / f"section4-T{T:g}.toml"
    path.write_text(scenario_text(dataclasses.replace(builtin_scenario("section4"), T=T)))
    return path


def _run(command: str, scenario: Path, out: Path) -> tuple[float, float, int]:
    """(peak RSS [MB], wall [s], exit status) of ``fjrm-cg command --scenario scenario``."""
    argv = [sys.executable, "-c", _ENTRY, command, "--scenario", str(scenario), *COMMANDS[command], "--quiet",
            "--out", str(out)]
    t0 = time.perf_counter()
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    return usage.ru_maxrss / 1024.0, time.perf_counter() - t0, proc.returncode


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--T", type=float, default=1000.0, help="the long horizon [s] (default 1000)")
    parser.add_argument("--commands", nargs="+", choices=list(COMMANDS), default=list(COMMANDS))
    add_record_option(parser)
    args = parser.parse_args()
    rec = Recorder("memory", record=args.record)
    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        peer, long = _scenario(PEER_T, Path(tmp)), _scenario(args.T, Path(tmp))
        for command in args.commands:
            peer_mb, peer_s, peer_rc = _run(command, peer, Path(tmp) / f"{command}-peer")
            mb, wall, rc = _run(command, long, Path(tmp) / f"{command}-long")
            met = mb <= GOAL_MB
            ok = ok and met
            print(f"{command}: T = {PEER_T:g} s peak {peer_mb:.0f} MB ({peer_s:.1f} s, exit {peer_rc}); T = {args.T:g} s "
                  f"peak {mb:.0f} MB ({wall:.1f} s, exit {rc}); goal <= {GOAL_MB:.0f} MB: {'met' if met else 'MISSED'}")
            rec.emit({"command": command, "options": COMMANDS[command], "T": args.T, "peak_mb": mb, "wall_s": wall, "exit": rc,
                      "peer_T": PEER_T, "peer_peak_mb": peer_mb, "peer_wall_s": peer_s, "peer_exit": peer_rc,
                      "goal_mb": GOAL_MB, "goal_met": met})
    rec.close()
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
