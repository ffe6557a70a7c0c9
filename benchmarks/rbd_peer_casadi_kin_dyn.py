"""The second peer of benchmarks/bench_rbd.py: pinocchio's algorithms as CasADi SX (casadi_kin_dyn).

Usage (run by bench_rbd.py with the peer environment's interpreter, never imported)::

    PEER_PYTHON benchmarks/rbd_peer_casadi_kin_dyn.py URDF OUT JOINT [JOINT ...]

cmeel-casadi-kin-dyn 1.6.14 pins pin 2.6.20 and ships its own CasADi (3.6), so it lives in an
environment of its own (bench_rbd.py ``--peer-venv``), not beside the project's pin 4.  This
script builds ``CasadiKinDyn`` on the URDF with every joint not named made fixed at 0 (the
fingers of the Panda: the same arm as pinocchio's reduced model at its neutral position),
wraps its ``crba``, ``rnea`` and ``aba`` into the five functions bench_rbd times for our model
(``ckd_mhg`` (q, dq) -> (M, h, G), ``ckd_M``, ``ckd_h``, ``ckd_G``, ``ckd_fd`` (q, dq, tau) ->
ddq), each one SX function with common-subexpression elimination on as ours, and saves them in
``OUT`` (``NAME.casadi``, CasADi's serialization, which the project's CasADi loads), with
``peer.json``: the versions, the joint order and each function's SX instruction count in the
peer's own CasADi.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

# casadi_kin_dyn first: its extension's run path loads the libcasadi the casadi module needs.
import casadi_kin_dyn  # noqa: E402
import casadi as cs  # noqa: E402

JOINT_TAG = re.compile(r"<joint\b[^>]*>")
NAME = re.compile(r'\bname\s*=\s*"([^"]+)"')
TYPE = re.compile(r'(\btype\s*=\s*")([a-z]+)(")')


def fixed_except(urdf: str, keep: set[str]) -> str:
    """The URDF text with every movable joint not in ``keep`` made fixed (at q = 0), whatever the
    order of the joint tag's attributes."""
    def fix(m: re.Match) -> str:
        tag, name = m.group(0), NAME.search(m.group(0))
        if name is None or name.group(1) in keep:
            return tag
        return TYPE.sub(lambda t: t.group(1) + "fixed" + t.group(3), tag, count=1)
    return JOINT_TAG.sub(fix, urdf)


def main(argv: list[str]) -> int:
    urdf, out, joints = Path(argv[0]), Path(argv[1]), argv[2:]
    kd = casadi_kin_dyn.CasadiKinDyn(fixed_except(urdf.read_text(), set(joints)))
    names = [j for j in kd.joint_names() if j != "universe"]
    if names != joints or kd.nq() != len(joints) or kd.nv() != len(joints):
        print(f"casadi_kin_dyn's joints {names} are not {joints}", file=sys.stderr)
        return 2
    n = len(joints)
    q, dq, tau = (cs.SX.sym(s, n) for s in ("q", "dq", "tau"))
    zero = cs.SX.zeros(n)
    # pinocchio's crba fills the upper triangle only: the full symmetric M, as ours gives it
    upper = cs.triu(kd.crba()(q))
    M = cs.densify(upper + cs.triu(upper, False).T)
    h = kd.rnea()(q, dq, zero)          # rnea at zero acceleration: C(q, dq) dq + G(q)
    G = kd.rnea()(q, zero, zero)
    ddq = kd.aba()(q, dq, tau)
    opts = {"cse": True}
    fns = [cs.Function("ckd_mhg", [q, dq], [M, h, G], ["q", "dq"], ["M", "h", "G"], opts),
           cs.Function("ckd_M", [q, dq], [M], ["q", "dq"], ["M"], opts),
           cs.Function("ckd_h", [q, dq], [h], ["q", "dq"], ["h"], opts),
           cs.Function("ckd_G", [q, dq], [G], ["q", "dq"], ["G"], opts),
           cs.Function("ckd_fd", [q, dq, tau], [ddq], ["q", "dq", "tau"], ["ddq"], opts)]
    out.mkdir(parents=True, exist_ok=True)
    for f in fns:
        f.save(str(out / f"{f.name()}.casadi"))
    import importlib.metadata as md      # the versions of the peer's environment, for the record
    (out / "peer.json").write_text(json.dumps({
        "casadi": cs.__version__, "casadi_kin_dyn": md.version("cmeel-casadi-kin-dyn"), "pin": md.version("pin"),
        "joints": names, "sx_instructions": {f.name(): f.n_instructions() for f in fns}}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
