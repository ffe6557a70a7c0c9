"""Run a compiler (or make) so that it cannot outlive its caller (docs/reliability.md "Faults
tried": a SIGKILL or SIGTERM during a compile left gcc running to completion as an orphan, up
to 50 minutes and 1.9 GB for a 50-joint module).

Run by path, not imported: ``python -I -S compile_guard.py CALLER_PID -- COMMAND ...``
(:func:`codegen.pipeline.run_guarded`).  It asks the kernel for SIGTERM when its caller dies
(``PR_SET_PDEATHSIG``; checked once more after the call, in case the caller died first),
starts the command in a process group of its own (a new session: so that the whole group,
gcc's cc1, as and ld included, can be killed at once) and waits.  On SIGTERM, SIGINT or SIGHUP
(the caller's death, the caller stopping it, a hang-up) it kills the command's group with
SIGKILL and exits 128 + the signal.  Its exit status is otherwise the command's.  The standard
library only: it starts in milliseconds.
"""

import ctypes
import os
import signal
import subprocess
import sys

#: prctl(2) option: the signal a process receives when its parent dies (Linux).
PR_SET_PDEATHSIG = 1
#: The signals that stop the command.
STOPS = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)


def main(argv: list) -> int:
    if len(argv) < 3 or argv[1] != "--":
        print("compile_guard: usage: compile_guard.py CALLER_PID -- COMMAND ...", file=sys.stderr)
        return 2
    caller = int(argv[0])
    command = argv[2:]
    # signals held until the command's group is known, so that none is lost in between
    signal.pthread_sigmask(signal.SIG_BLOCK, STOPS)
    child = []

    def stop(signum, frame):
        for pid in child:
            try:
                os.killpg(pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        os._exit(128 + signum)

    for sig in STOPS:
        signal.signal(sig, stop)
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    except (OSError, AttributeError):
        pass                    # not Linux: the caller's own handlers still stop the group
    if os.getppid() != caller:  # the caller died before prctl took effect
        return 128 + signal.SIGTERM
    try:
        proc = subprocess.Popen(command, start_new_session=True,
                                preexec_fn=lambda: signal.pthread_sigmask(signal.SIG_UNBLOCK, STOPS))
    except OSError as exc:
        print(f"compile_guard: cannot run {command[0]}: {exc.strerror}", file=sys.stderr)
        return 127
    child.append(proc.pid)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOPS)
    code = proc.wait()
    return code if code >= 0 else 128 - code


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
