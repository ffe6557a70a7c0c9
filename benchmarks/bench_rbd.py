"""Benchmark: the generated C of the Panda's rigid-body model against pinocchio's own C++ and
against the C of pinocchio's algorithms as CasADi SX (casadi_kin_dyn).

Usage::

    python benchmarks/bench_rbd.py [--samples 1000] [--iterations 20000] [--batches 15]
                                   [--peer-venv DIR | --no-casadi-kin-dyn] [--record]

Ours: the URDF model (symbolic/rigid_body.py) of the Franka Panda's 7 arm joints (fingers
locked), read from example-robot-data's ``panda.urdf``; CasADi generates C for M, h and G
together (one Function, CasADi's common-subexpression elimination on), for each of them
alone, and for the forward dynamics by the unrolled L^T D L (``rbd_fd``), through the
project's generator (codegen.pipeline.generate); gcc compiles it with the strict C99 flags
and -O3 (never -ffast-math).  The peer, in the same run
and the same process: pinocchio's ``crba``, ``nonLinearEffects``, ``computeGeneralizedGravity``
and ``aba`` as compiled in the libpinocchio wheel, called from a C++ program
(``benchmarks/bench_rbd.cpp``, built here with g++ -O3 against the wheel's headers, which
need Eigen's from cmeel-eigen: ``pip install '.[bench]'``) on pinocchio's model of the same
file, reduced to the same joints and saved for the program.  Both sides run on the same
``--samples`` random states within the joint limits (seed ``SEED``), the kernels in turn in
every batch; each figure is the median over batches.  The program first checks that the two
sides agree (normwise relative difference per output).

The second peer, in the same run and the same program: casadi_kin_dyn's ``crba``, ``rnea`` and
``aba`` (pinocchio's algorithms evaluated on CasADi SX) of the same file with the fingers fixed,
wrapped into the same five functions (``benchmarks/rbd_peer_casadi_kin_dyn.py``), saved by its
own CasADi, loaded here, and turned into C by the same generator, gcc and flags as ours: the
comparison is of the two expression graphs (SX instruction counts, common-subexpression
elimination on for both) and of their C.  cmeel-casadi-kin-dyn 1.6.14 pins pin 2.6.20 (the
project's extras need pin 4), so it lives in a virtual environment of its own, ``--peer-venv``
(default :data:`PEER_VENV`), which the benchmark makes with ``pip`` when it is missing; when it
cannot (no network), the peer's rows say "not run" and why.

Goals (issue 21): M alone no slower than crba, h alone no slower than nle, M, h and G together
no slower than crba + nle + computeGeneralizedGravity (the calls that give pinocchio's user
the same three), forward dynamics no slower than aba; the agreement within 1e-12.  Issue 35
item 7: each of our five functions at most casadi_kin_dyn's SX instruction count (reported,
with the C times, where it is larger: docs/performance.md explains).  Prints a JSON line; exit
status 1 when a goal is missed.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import casadi as ca  # noqa: E402
import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

from codegen import OPT_FLAGS, STRICT_FLAGS  # noqa: E402
from codegen.pipeline import generate  # noqa: E402
from fjrm_cg.io.urdf import urdf_model  # noqa: E402
from benchmarks.record import Recorder, add_record_option  # noqa: E402

#: The draws of the states, as in tests/symbolic/test_rigid_body.py.
SEED = 20240521
#: The two sides are one arm computed twice: they agree to rounding (the tests' tolerance).
AGREEMENT_TOL = 1e-12
#: pinocchio's compile definitions (its CMake targets' INTERFACE_COMPILE_DEFINITIONS): boost's
#: variant of 25 joint types needs the larger MPL lists, and the algorithms for double are
#: the library's own instantiations (what the wheel ships), not recompiled here.
PINOCCHIO_DEFINES = ("-DBOOST_MPL_LIMIT_LIST_SIZE=30", "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30",
                     "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "-DPINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION")
CPP_SOURCE = Path(__file__).resolve().parent / "bench_rbd.cpp"
PANDA_ARM = tuple(f"panda_joint{k}" for k in range(1, 8))
#: The second peer's distribution, pinned like the cross compiler: its SX graphs are the record.
PEER_REQUIREMENT = "cmeel-casadi-kin-dyn==1.6.14"
#: Where the peer's environment is made when ``--peer-venv`` is not given: a user cache of its
#: own, never inside the repository nor the compile cache (fjrm_cg's ``~/.cache/fjrm-cg``).
PEER_VENV = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "fjrm-cg-bench" / "casadi-kin-dyn-1.6.14"
PEER_SCRIPT = Path(__file__).resolve().parent / "rbd_peer_casadi_kin_dyn.py"
KERNELS = ("mhg", "M", "h", "G", "fd")


def _prefix(dist: str, sub: str) -> Path:
    """A folder of a cmeel wheel's prefix (``cmeel.prefix/...`` in site-packages)."""
    try:
        path = Path(importlib.metadata.distribution(dist).locate_file(f"cmeel.prefix/{sub}"))
    except importlib.metadata.PackageNotFoundError:
        raise SystemExit(f"bench_rbd: the {dist} wheel is not installed (pip install '.[bench]')") from None
    if not path.exists():
        raise SystemExit(f"bench_rbd: {path} does not exist (pip install '.[bench]')")
    return path


def panda_urdf() -> Path:
    return _prefix("example-robot-data", "share/example-robot-data/robots/panda_description/urdf/panda.urdf")


def functions(model) -> list[ca.Function]:
    """rbd_mhg(q, dq) -> (M, h, G), rbd_M, rbd_h, rbd_G, rbd_fd(q, dq, tau) -> ddq."""
    n = model.n
    q, dq, tau = (ca.SX.sym(s, n) for s in ("q", "dq", "tau"))
    M, h, G = ca.densify(model.mass_matrix(q)), model.bias(q, dq), model.gravity_torque(q)
    opts = {"cse": True}
    return [ca.Function("rbd_mhg", [q, dq], [M, h, G], ["q", "dq"], ["M", "h", "G"], opts),
            ca.Function("rbd_M", [q, dq], [M], ["q", "dq"], ["M"], opts),
            ca.Function("rbd_h", [q, dq], [h], ["q", "dq"], ["h"], opts),
            ca.Function("rbd_G", [q, dq], [G], ["q", "dq"], ["G"], opts),
            ca.Function("rbd_fd", [q, dq, tau], [model.forward_dynamics(q, dq, tau)], ["q", "dq", "tau"],
                        ["ddq"], opts)]


def peer_python(venv: Path) -> tuple[Path | None, str]:
    """The interpreter of the peer's environment, made (``python -m venv``, ``pip install``
    :data:`PEER_REQUIREMENT`) when missing; or (None, why not)."""
    python = venv / "bin" / "python"
    probe = [str(python), "-c", "import casadi_kin_dyn"]
    if python.exists() and subprocess.run(probe, capture_output=True).returncode == 0:
        return python, ""
    made = subprocess.run([sys.executable, "-m", "venv", str(venv)], capture_output=True, text=True)
    if made.returncode == 0:
        made = subprocess.run([str(python), "-m", "pip", "install", "-q", PEER_REQUIREMENT], capture_output=True,
                              text=True)
    if made.returncode != 0 or subprocess.run(probe, capture_output=True).returncode != 0:
        last = (made.stderr.strip().splitlines() or ["import casadi_kin_dyn failed"])[-1]
        return None, f"{PEER_REQUIREMENT} not installed in {venv}: {last}"
    return python, ""


def peer_functions(python: Path, urdf: Path, work: Path) -> tuple[list[ca.Function], dict]:
    """casadi_kin_dyn's five functions (ckd_mhg, ckd_M, ckd_h, ckd_G, ckd_fd), made and saved
    by the peer's environment, loaded by our CasADi; and its peer.json.  When the peer script
    fails: no functions, and ``{"not_run": why}``."""
    out = work / "ckd"
    proc = subprocess.run([str(python), str(PEER_SCRIPT), str(urdf), str(out), *PANDA_ARM], capture_output=True,
                          text=True)
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or [f"exit status {proc.returncode}"])[-1]
        return [], {"not_run": f"{PEER_SCRIPT.name}: {last}"}
    return ([ca.Function.load(str(out / f"ckd_{k}.casadi")) for k in KERNELS],
            json.loads((out / "peer.json").read_text()))


def build(work: Path, fns: list[ca.Function], peer: list[ca.Function]) -> tuple[Path, float, float]:
    """The timing program (with the peer's functions when ``peer`` is not empty); the seconds
    of gcc on our generated C and of g++ on the program."""
    generate(fns, work, "rbd_gen")
    t0 = time.perf_counter()
    subprocess.run(["gcc", *STRICT_FLAGS, *OPT_FLAGS, "-c", str(work / "rbd_gen.c"), "-o", str(work / "rbd_gen.o")],
                   check=True)
    gcc_s = time.perf_counter() - t0
    objects, defines = [str(work / "rbd_gen.o")], []
    if peer:
        generate(peer, work, "ckd_gen")
        subprocess.run(["gcc", *STRICT_FLAGS, *OPT_FLAGS, "-c", str(work / "ckd_gen.c"), "-o",
                        str(work / "ckd_gen.o")], check=True)
        objects.append(str(work / "ckd_gen.o"))
        defines.append("-DFJRM_WITH_CKD")
    include, lib = _prefix("libpinocchio", "include"), _prefix("libpinocchio", "lib")
    eigen = _prefix("cmeel-eigen", "include/eigen3")
    exe = work / "bench_rbd"
    t0 = time.perf_counter()
    # -Wno-deprecated-declarations: pinocchio 4's own headers use their deprecated constraint types
    subprocess.run(["g++", "-std=c++17", *OPT_FLAGS, "-Wno-deprecated-declarations", *PINOCCHIO_DEFINES, *defines,
                    "-I", str(work), "-I", str(include),
                    "-I", str(eigen), str(CPP_SOURCE), *objects, "-L", str(lib),
                    "-lpinocchio_default", "-lboost_serialization", f"-Wl,-rpath,{lib}", "-o", str(exe)], check=True)
    return exe, gcc_s, time.perf_counter() - t0


def states(model, count: int) -> np.ndarray:
    """(count, 3n) rows q, dq, tau uniform within the position, velocity and effort limits."""
    lim = model.limits
    rng = np.random.default_rng(SEED)
    vel, eff = np.array(lim.velocity), np.array(lim.effort)
    return np.hstack([rng.uniform(lim.lower, lim.upper, (count, model.n)), rng.uniform(-vel, vel, (count, model.n)),
                      rng.uniform(-eff, eff, (count, model.n))])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--iterations", type=int, default=20_000)
    parser.add_argument("--batches", type=int, default=15)
    peer_opts = parser.add_mutually_exclusive_group()
    peer_opts.add_argument("--peer-venv", type=Path, default=PEER_VENV,
                           help=f"the environment with {PEER_REQUIREMENT} (made when missing; default {PEER_VENV})")
    peer_opts.add_argument("--no-casadi-kin-dyn", action="store_true", help="leave the second peer out (not run)")
    add_record_option(parser)
    args = parser.parse_args()
    rec = Recorder("rbd", record=args.record)

    urdf = panda_urdf()
    model = urdf_model(urdf, PANDA_ARM)
    fns = functions(model)
    pmodel = pin.buildModelFromUrdf(str(urdf))
    lock = [pmodel.getJointId(j) for j in pmodel.names[1:] if j not in PANDA_ARM]
    pmodel = pin.buildReducedModel(pmodel, lock, pin.neutral(pmodel))
    assert tuple(pmodel.names[1:]) == model.joint_names      # the program feeds both sides one vector
    python, why_not = (None, "--no-casadi-kin-dyn") if args.no_casadi_kin_dyn else peer_python(args.peer_venv)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        peer, peer_meta = peer_functions(python, urdf, work) if python else ([], {})
        why_not = peer_meta.pop("not_run", why_not)
        exe, gcc_s, gxx_s = build(work, fns, peer)
        pmodel.saveToBinary(str(work / "panda.bin"))
        np.savetxt(work / "inputs.txt", states(model, args.samples), fmt="%.17g")
        out = subprocess.run([str(exe), str(work / "panda.bin"), str(work / "inputs.txt"), str(args.iterations),
                              str(args.batches)], check=True, capture_output=True, text=True).stdout
    values = {k: float(v) for k, v in (line.split("=") for line in out.split())}
    ns = {k[len("median_ns_"):]: v for k, v in values.items() if k.startswith("median_ns_")}
    agree = {k[len("agreement_"):]: v for k, v in values.items() if k.startswith("agreement_")}
    ops = {f.name(): f.n_instructions() for f in fns + peer}
    pin_three = ns["pin_crba"] + ns["pin_nle"] + ns["pin_gravity"]
    goals = {"M <= crba": ns["ours_M"] <= ns["pin_crba"], "h <= nle": ns["ours_h"] <= ns["pin_nle"],
             "M, h, G <= crba + nle + gravity": ns["ours_mhg"] <= pin_three, "fd <= aba": ns["ours_fd"] <= ns["pin_aba"],
             # ours against pinocchio (the peer's agreement is printed and recorded, not our goal)
             f"agreement <= {AGREEMENT_TOL:g}": max(v for k, v in agree.items() if not k.startswith("ckd_"))
             <= AGREEMENT_TOL}
    # issue 35 item 7: reported where ours is larger (docs/performance.md), so not in the exit status
    sx_goals = {f"SX {k} <= casadi_kin_dyn": ops[f"rbd_{k}"] <= ops[f"ckd_{k}"] for k in KERNELS} if peer else {}
    ok = all(goals.values())
    print(f"Franka Panda, 7 arm joints; generated C (gcc {' '.join(OPT_FLAGS)}, {gcc_s:.1f} s) vs pinocchio "
          f"{pin.__version__} C++ (the wheel's library; program built in {gxx_s:.0f} s), median ns per call:")
    print(f"  M, h, G together {ns['ours_mhg']:8.1f}   crba + nle + gravity {pin_three:8.1f}   "
          f"(crba alone {ns['pin_crba']:.1f})")
    print(f"  M                {ns['ours_M']:8.1f}   crba                 {ns['pin_crba']:8.1f}")
    print(f"  h = C dq + G     {ns['ours_h']:8.1f}   nonLinearEffects     {ns['pin_nle']:8.1f}")
    print(f"  G                {ns['ours_G']:8.1f}   computeGeneralizedGravity {ns['pin_gravity']:3.1f}")
    print(f"  forward dynamics {ns['ours_fd']:8.1f}   aba                  {ns['pin_aba']:8.1f}")
    print("  agreement (max normwise relative difference): "
          + ", ".join(f"{k} {v:.1e}" for k, v in agree.items()))
    if peer:
        print(f"casadi_kin_dyn {peer_meta['casadi_kin_dyn']} (pinocchio {peer_meta['pin']}, CasADi "
              f"{peer_meta['casadi']}) through the same generator: SX instructions ours / theirs, median ns per call")
        for k in KERNELS:
            print(f"  {k:4s} {ops[f'rbd_{k}']:6,d} / {ops[f'ckd_{k}']:6,d}   {ns[f'ours_{k}']:8.1f} / {ns[f'ckd_{k}']:8.1f}")
    else:
        print(f"casadi_kin_dyn: not run ({why_not})")
    rec.emit({"robot": "panda", "n": model.n, "samples": args.samples, "iterations": args.iterations,
              "batches": args.batches, "ns": ns, "agreement": agree, "sx_instructions": ops,
              "gcc_s": gcc_s, "gxx_s": gxx_s, "pinocchio": pin.__version__, "goals": goals, "goal_met": ok,
              "casadi_kin_dyn": {**peer_meta, "not_run": why_not, "sx_goals": sx_goals}})
    rec.close()
    for label, met in {**goals, **sx_goals}.items():
        print(f"goal {label}: {'met' if met else 'MISSED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
