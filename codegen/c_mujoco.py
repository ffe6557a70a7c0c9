"""The module's demo closing the loop through a MuJoCo model instead of the demo's plant
kernel (``<prefix>_mujoco.c``): the same program as :mod:`codegen.c_demo` (arguments, rows,
status), its ``plant_step`` a MuJoCo step with the output on named actuators, the plant state
read from named joints, and a CasADi kernel's generalized forces added at every integrator
stage.  It knows nothing about robots: the names, the state's layout and the forces are the
spec's.  The C is ``templates/mujoco_plant.c.in``."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import casadi as ca

from .c_demo import DemoPlant, demo_text
from .errors import CodegenError
from .pipeline import build, generate
from .render import fragment
from .spec import MODULE_FLAGS, ModuleSpec

__all__ = ["MujocoPlant", "mujoco_program", "mujoco_loop_text", "write_mujoco_loop", "build_mujoco_loop"]

#: The state entry kinds: a joint's position (qpos) or velocity (qvel).
_KINDS = ("qpos", "qvel")


@dataclass(frozen=True)
class MujocoPlant:
    """The MuJoCo side of a loop.

    Attributes
    ----------
    model_file : the MJCF file the program loads (a path, relative to where it runs).
    state : per entry of the demo's plant state x, ``(joint name, "qpos" | "qvel")``: where
        MuJoCo keeps it (hinge or slide joints, one position and one velocity each).
    actuators : per entry of the controller's output, the actuator it drives.
    forces : ``(t, x) -> f``, generalized forces added on ``force_joints`` at every stage of
        the integrator (the time the stage's, x read at the stage); named
        ``<prefix>_mujoco_forces``.
    force_joints : per entry of f, the joint whose degree of freedom it acts on.
    """

    model_file: str
    state: tuple[tuple[str, str], ...]
    actuators: tuple[str, ...]
    forces: ca.Function
    force_joints: tuple[str, ...]


def mujoco_program(spec: ModuleSpec) -> str:
    """The program's name, ``<prefix>_mujoco``."""
    return f"{spec.prefix}_mujoco"


def _c_strings(names: Sequence[str]) -> str:
    for name in names:
        if not name or any(c in name for c in '"\\\n') or not name.isascii() or not name.isprintable():
            raise CodegenError(f"MujocoPlant: name {name!r} cannot be a C string of the loop (printable ASCII "
                               "without quotes or backslashes)")
    return ", ".join(f'"{n}"' for n in names)


def _check(spec: ModuleSpec, plant: MujocoPlant) -> None:
    if spec.demo is None:
        raise CodegenError("MujocoPlant: the module has no demo (its rows and inputs are the loop's)")
    if len(plant.state) != len(spec.demo.x0):
        raise CodegenError(f"MujocoPlant.state: {len(plant.state)} entries, the demo's plant state has "
                           f"{len(spec.demo.x0)}")
    bad = [k for _, k in plant.state if k not in _KINDS]
    if bad:
        raise CodegenError(f"MujocoPlant.state: kind {bad[0]!r}, expected one of {', '.join(_KINDS)}")
    if len(plant.actuators) != spec.output.size:
        raise CodegenError(f"MujocoPlant.actuators: {len(plant.actuators)} names for an output of {spec.output.size}")
    f = plant.forces
    if f.name() != f"{spec.prefix}_mujoco_forces" or f.n_in() != 2 or f.n_out() != 1:
        raise CodegenError(f"MujocoPlant.forces: expected a Function {spec.prefix}_mujoco_forces(t, x) -> f")
    if f.numel_in(1) != len(plant.state) or f.numel_out(0) != len(plant.force_joints):
        raise CodegenError(f"MujocoPlant.forces: takes x of {f.numel_in(1)} and gives {f.numel_out(0)} forces; "
                           f"expected {len(plant.state)} and {len(plant.force_joints)} (force_joints)")


def mujoco_loop_text(spec: ModuleSpec, plant: MujocoPlant) -> str:
    """The text of ``<prefix>_mujoco.c``."""
    _check(spec, plant)
    px, program, f = spec.prefix, mujoco_program(spec), plant.forces
    step = fragment("mujoco_plant.c.in", program=program, model_file=_c_strings([plant.model_file])[1:-1],
                    nforce=len(plant.force_joints), nact=len(plant.actuators),
                    state_joints=_c_strings([j for j, _ in plant.state]),
                    state_is_velocity=", ".join("1" if k == "qvel" else "0" for _, k in plant.state),
                    force_joints=_c_strings(plant.force_joints), actuators=_c_strings(plant.actuators),
                    forces=f.name(), iw=max(1, f.sz_iw()), w=max(1, f.sz_w()))
    world = DemoPlant(program=program, what="closed loop through a MuJoCo model",
                      doc=f"Steps the MuJoCo model {plant.model_file} between controller samples (RK4 as the "
                          "model's option says, output held on its actuators, in double)",
                      includes=f'#include <mujoco/mujoco.h>\n#include "{px}_mujoco_forces.h"\n', step=step,
                      open="  if (!plant_open(x)) return 2;\n")
    return demo_text(spec, world)


def write_mujoco_loop(spec: ModuleSpec, plant: MujocoPlant, folder: Path | str) -> Path:
    """Write ``<prefix>_mujoco.c`` and the forces kernel ``<prefix>_mujoco_forces.c/.h`` into
    ``folder`` (created); returns the loop's C file."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    text = mujoco_loop_text(spec, plant)
    generate([plant.forces], folder, f"{spec.prefix}_mujoco_forces")
    path = folder / f"{mujoco_program(spec)}.c"
    path.write_text(text, encoding="utf-8")
    return path


def build_mujoco_loop(spec: ModuleSpec, module_dir: Path | str, loop_dir: Path | str, out_file: Path | str, *,
                      include_dir: Path | str, library: Path | str, flags: Sequence[str] = MODULE_FLAGS) -> Path:
    """Compile the loop of ``loop_dir`` with the module of ``module_dir`` (API, kernels, the
    demo's row and input kernels) into the program ``out_file``, linked against MuJoCo's shared
    ``library`` with its headers in ``include_dir``."""
    src, loop = Path(module_dir), Path(loop_dir)
    px = spec.prefix
    sources = [loop / f"{mujoco_program(spec)}.c", loop / f"{px}_mujoco_forces.c", src / f"{px}.c",
               src / f"{px}_kernels.c", src / f"{px}_plant.c"]
    return build(sources, out_file, flags=flags, program=True, includes=(src, loop), system_includes=(include_dir,),
                 libraries=(library,))
