"""The generated C controller module of a scenario's controller: spec, generation, check,
build and load (the robot-specific side of :mod:`codegen.module`)."""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from codegen import CodegenError
from codegen.ctypes_api import CtypesModule, load_ctypes
from codegen.module import (MODULE_FLAGS, Block, DemoSpec, ModuleSpec, build_module, compare_dirs, generate_module,
                            kernel_names, module_files)
from symbolic import (Controller, ScenarioParams, build_disturbance, build_plant, build_plant_rk4,
                      controller_entry, rewrap)

from .sampled import PLANT_MAX_SUBSTEP

__all__ = ["generated_root", "module_prefix", "controller_module_spec", "generate_controller_module",
           "check_controller_module", "BuiltModule", "build_controller_module"]

def generated_root() -> Path:
    """Where the committed generated modules live: ``codegen/generated`` of the checkout this
    package runs from (an editable install), else of the working directory (an installed
    package carries no committed C)."""
    here = Path(__file__).resolve().parents[1] / "codegen" / "generated"
    return here if here.is_dir() else Path("codegen") / "generated"



def module_prefix(controller: Controller) -> str:
    """The C prefix of a controller's module, ``fjrm_<name>``."""
    return f"fjrm_{controller.name}"


def _parametric(controller: Controller):
    if controller.parametric is None:
        raise CodegenError(f"controller {controller.name!r} has no parametric form to generate C for")
    return controller.parametric


def controller_module_spec(controller: Controller, scenario: ScenarioParams, *,
                           baked: bool = False) -> ModuleSpec:
    """The :class:`~codegen.module.ModuleSpec` of ``controller`` with ``scenario``'s plant in the demo."""
    par = _parametric(controller)
    n = controller.n
    px = module_prefix(controller)
    plant_step = rewrap(build_plant_rk4(build_plant(scenario.actual), build_disturbance(scenario.disturbance)),
                        f"{px}_plant_step")
    k_init, k_step, k_pcheck = kernel_names(px)
    if baked:      # parameters substituted, a 0-size p kept: the C wrapper is the same in both modes
        p0 = ca.DM(par.defaults)
        kernels = (rewrap(par.init_sampled, k_init, p0=p0, keep_p=True),
                   rewrap(controller.step_function(), k_step, p0=p0, keep_p=True),
                   ca.Function(k_pcheck, [ca.SX.sym("p", 0)], [ca.DM.ones(1)], ["p"], ["pg"]))
    else:
        kernels = (rewrap(par.init_sampled, k_init), rewrap(controller.step_function(), k_step),
                   rewrap(par.param_guard, k_pcheck))
    demo = DemoSpec(plant_step=plant_step, x0=scenario.initial.vector, horizon=scenario.T,
                    max_substep=PLANT_MAX_SUBSTEP, print_period=1e-3,
                    columns=tuple(f"{s}{i + 1}" for s in ("q", "dq", "qm", "dqm") for i in range(n)))
    return ModuleSpec(
        prefix=px,
        title=f"{controller.name.upper()} controller, {n} joints, generated from CasADi",
        measurements=(Block("q", n, "link angles [rad]"), Block("dq", n, "link velocities [rad/s]"),
                      Block("qm", n, "motor angles [rad]"), Block("dqm", n, "motor velocities [rad/s]")),
        state=Block("xi", controller.sampled_state_size,
                    "blocks " + ", ".join(f"{k}[{s}]" for k, s in controller.layout.blocks + par.history.blocks)),
        output=Block("tau", n, "motor torques [N m]"),
        guard=Block("guard", n, "ka_i^2 - e_i^2, e = q - q_d(t)"),
        guard_doc=controller_entry(controller.name.removesuffix("_mutant")).guard_doc,
        params=tuple(Block(name, size, doc) for (name, size), doc in zip(par.params.blocks, par.param_docs)),
        param_defaults=par.defaults, param_bounds=par.bounds, sample_time_param="Ts",
        init=kernels[0], step=kernels[1], param_check=kernels[2], baked=baked, demo=demo)


def generate_controller_module(controller: Controller, scenario: ScenarioParams, out_dir: Path | str, *,
                               baked: bool = False) -> Path:
    """Generate the C module into ``out_dir`` and return it."""
    return generate_module(controller_module_spec(controller, scenario, baked=baked), out_dir)


def check_controller_module(controller: Controller, scenario: ScenarioParams, committed: Path | str, *,
                            baked: bool = False) -> list[str]:
    """Regenerate into a temporary folder; return the names of files that differ from ``committed``."""
    spec = controller_module_spec(controller, scenario, baked=baked)
    with tempfile.TemporaryDirectory() as tmp:
        generate_module(spec, tmp)
        return compare_dirs(committed, tmp, module_files(spec))


@dataclass(frozen=True)
class BuiltModule:
    """A generated module compiled into a shared library, with both loaders."""

    source_dir: Path
    library: Path
    prefix: str

    def ctypes(self) -> CtypesModule:
        return load_ctypes(self.library, self.source_dir / "manifest.json")

    def external(self, kernel: str = "step") -> ca.Function:
        """The CasADi kernel ``<prefix>_k_<kernel>`` through ``casadi.external``."""
        return ca.external(f"{self.prefix}_k_{kernel}", str(self.library.resolve()))


def build_controller_module(source_dir: Path | str, build_dir: Path | str, *, prefix: str,
                            flags: tuple[str, ...] = MODULE_FLAGS) -> BuiltModule:
    """Compile a generated module (API + kernels) into ``build_dir/lib<prefix>.so``."""
    src = Path(source_dir)
    lib = build_module(src, Path(build_dir) / f"lib{prefix}.so", prefix=prefix, flags=flags)
    return BuiltModule(source_dir=src, library=lib, prefix=prefix)
