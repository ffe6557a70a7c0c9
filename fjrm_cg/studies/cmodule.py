"""The generated C controller module of a scenario's controller: spec, generation, check,
build and load (the robot-specific side of :mod:`codegen.module`)."""

from __future__ import annotations

import tempfile
import textwrap
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from codegen import CodegenError
from codegen.ctypes_api import CtypesModule, load_ctypes
from codegen.module import (MODULE_FLAGS, Block, DemoSpec, ModuleSpec, build_module, compare_dirs, generate_module,
                            kernel_names, module_files, prepared_kernel_names, read_manifest)
from codegen.cross import Target
from codegen.precision import real_type
from codegen.replay import write_replay
from codegen.spec import c_comment_text
from symbolic import (Controller, RecordKind, ScenarioParams, build_disturbance, build_plant, build_plant_rk4,
                      build_reference, controller_entry, declarations, rewrap)

from ..run.loop import RECORD_PERIOD
from ..io.outputs import trajectory_columns, trajectory_values
from ..run.sampled import PLANT_MAX_SUBSTEP

__all__ = ["SHIPPED_REFERENCE", "generated_root", "module_prefix", "controller_module_spec", "generate_controller_module",
           "check_controller_module", "BuiltModule", "build_controller_module"]

#: The reference form ``fjrm-cg codegen`` generates by default, and the committed modules have:
#: q_d, dq_d, ddq_d inputs of every step, as a real controller receives its reference (issue 22);
#: ``--reference compiled`` compiles the scenario's q_d(t) in instead.
SHIPPED_REFERENCE = "runtime"


def generated_root() -> Path:
    """Where the committed generated modules live: ``codegen/generated`` of the checkout this
    package runs from (an editable install), else of the working directory (an installed
    package carries no committed C)."""
    here = Path(__file__).resolve().parents[1] / "codegen" / "generated"
    return here if here.is_dir() else Path("codegen") / "generated"



def module_prefix(controller: Controller, real: str = "double") -> str:
    """The C prefix of a controller's module, ``fjrm_<name>`` (``fjrm_<name>_f32`` in float)."""
    return f"fjrm_{controller.name}{real_type(real).prefix_suffix}"


def controller_module_spec(controller: Controller, scenario: ScenarioParams, *,
                           baked: bool = False, real: str = "double") -> ModuleSpec:
    """The :class:`~codegen.module.ModuleSpec` of ``controller`` with ``scenario``'s plant and
    reference in the demo; ``real`` is the module's floating-point type (``double``, ``float``)."""
    try:
        par = controller.require_parametric()
    except ValueError as exc:
        raise CodegenError(f"{exc}: there is no C module to generate") from None
    n = controller.n
    px = module_prefix(controller, real)
    plant_step = rewrap(build_plant_rk4(build_plant(scenario.actual), build_disturbance(scenario.disturbance),
                                        limit=scenario.torque_limit), f"{px}_plant_step")
    k_init, k_step, k_pcheck = kernel_names(px)
    # Baked or not, the kernels take p: a baked module holds the defaults as constants.
    kernels = (rewrap(par.init_sampled, k_init), rewrap(controller.step_function(), k_step),
               rewrap(par.param_guard, k_pcheck))
    # the demo prints simulate's trajectory.csv columns, at its rows' times
    runtime_ref = controller.reference_inputs > 0
    demo = DemoSpec(plant_step=plant_step, x0=scenario.initial.vector, horizon=scenario.T,
                    max_substep=PLANT_MAX_SUBSTEP, print_period=RECORD_PERIOD, columns=tuple(trajectory_columns(n)),
                    row=_row_kernel(scenario, px), inputs=_reference_kernel(scenario, px) if runtime_ref else None)
    units = _declared_units(scenario)
    # the header's FJRM_..._JOINT_<NAME> indices and the FMUs' q.<name> variables, by the
    # nominal model's joint names (the URDF's, or joint1..jointn of a planar chain)
    by_joint = {"entries": tuple(scenario.nominal.links().joint_names), "entry_macro": "JOINT"}
    return ModuleSpec(
        prefix=px,
        title=f"{controller.name.upper()} controller, {n} joints, generated from CasADi",
        measurements=(Block("q", n, "link angles [rad]", unit="rad", **by_joint),
                      Block("dq", n, "link velocities [rad/s]", unit="rad/s", **by_joint),
                      Block("qm", n, "motor angles [rad]", unit="rad", **by_joint),
                      Block("dqm", n, "motor velocities [rad/s]", unit="rad/s", **by_joint))
                     + (_reference_blocks(n, by_joint) if runtime_ref else ()),
        state=Block("xi", controller.sampled_state_size,
                    "blocks " + ", ".join(f"{k}[{s}]" for k, s in controller.layout.blocks + par.history.blocks)),
        output=Block("tau", n, "motor torques [N m]", unit="N m", **by_joint),
        guard=Block("guard", n, "ka_i^2 - e_i^2, e = q - q_d(t)"),
        guard_doc=controller_entry(controller.name.removesuffix("_mutant")).guard_doc,
        params=tuple(Block(name, size, doc, macro, unit=_param_unit(units, name)) for (name, size), doc, macro
                     in zip(par.params.blocks, par.param_docs, par.c_names or ("",) * len(par.params.blocks))),
        param_defaults=par.defaults, param_bounds=par.bounds, sample_time_param="Ts",
        init=kernels[0], step=kernels[1], param_check=kernels[2], baked=baked, demo=demo, real=real,
        description=_description(controller, scenario, baked), param_check_labels=par.guard_labels,
        limited=controller.limited, output_bound="torque_limit" if controller.limited else None)


def _reference_blocks(n: int, by_joint: dict) -> tuple[Block, ...]:
    """The measurement blocks of a runtime reference (:data:`~symbolic.signals.REFERENCE_SIGNALS`
    order: the laws read y[4n:7n] as q_d, dq_d, ddq_d)."""
    return (Block("q_d", n, "desired link angles q_d(t) [rad]", unit="rad", **by_joint),
            Block("dq_d", n, "desired link velocities dq_d(t) [rad/s]", unit="rad/s", **by_joint),
            Block("ddq_d", n, "desired link accelerations ddq_d(t) [rad/s^2]", unit="rad/s2", **by_joint))


def _reference_kernel(scenario: ScenarioParams, px: str) -> ca.Function:
    """``(t) -> [q_d; dq_d; ddq_d]``: what the demo feeds a runtime-reference module each sample
    (the scenario's reference; a user's program feeds its own)."""
    t = (ca.MX if scenario.reference.sampled else ca.SX).sym("t")      # a spline reference is MX
    qd, dqd, ddqd = build_reference(scenario.reference)(t)
    return ca.Function(f"{px}_demo_inputs", [t], [ca.vertcat(qd, dqd, ddqd)], ["t"], ["r"])


def _declared_units(scenario: ScenarioParams) -> dict[str, str]:
    """The unit of every runtime parameter ``scenario`` declares (its records as they are, a
    user's gains record with a new field included, walked into their sections), by name: a
    runtime block of any controller is one of them."""
    units: dict[str, str] = {}

    def walk(record: object) -> None:
        for name, p in declarations(record):
            if isinstance(p.kind, RecordKind):
                walk(getattr(record, name))
            elif p.runtime and units.setdefault(name, p.unit) != p.unit:
                raise CodegenError(f"runtime parameter {name!r} is declared with the units {units[name]!r} "
                                   f"and {p.unit!r}: a C block of that name would have no one unit")
    walk(scenario)
    return units


def _param_unit(units: dict[str, str], name: str) -> str:
    """The declared unit of the runtime parameter block ``name`` ("" for a dimensionless one)."""
    try:
        return units[name]
    except KeyError:
        raise CodegenError(f"runtime parameter block {name!r} has no declaration in the scenario's records, "
                           "so its unit is unknown") from None


def _description(controller: Controller, scenario: ScenarioParams, baked: bool) -> str:
    """What the module was made for and what is compiled into it (the header's comment and
    the manifest; docs/c-module.md "What is compiled in")."""
    runtime = ("The gains, the sample time and the nominal plant are compiled in too (baked)." if baked else
               "The gains, the sample time Ts and the nominal plant are runtime parameters p.")
    # the scenario's name is the user's text: made safe for a C comment (no "*/", ASCII only)
    if controller.reference_inputs:
        reference = ("Compiled in: the number of joints and the RBF nodes and centres. The reference q_d, dq_d, "
                     "ddq_d is an input of every step, after the measurements (the demo feeds the scenario's "
                     "[reference])")
        again = "Another robot structure"
    else:
        reference = ("Compiled in: the number of joints, the RBF nodes and centres, and the reference trajectory "
                     "q_d(t) of the scenario's [reference] section (the step takes t and the measurements, not "
                     "q_d; made by fjrm-cg codegen --reference compiled)")
        again = "Another trajectory or robot structure"
    text = (f"Made for scenario \"{c_comment_text(scenario.name)}\" ({scenario.n} links). {reference}. {runtime} "
            f"{again} needs a regenerated module (fjrm-cg codegen --scenario).")
    return textwrap.fill(text, width=88)


def _row_kernel(scenario: ScenarioParams, px: str) -> ca.Function:
    """``(t, x, tau) -> row``: the demo's CSV row at t (:func:`~fjrm_cg.io.outputs.trajectory_values`)
    from the plant state x = [q; dq; qm; dqm], the torque and the scenario's reference."""
    n = scenario.n
    sym = ca.MX if scenario.reference.sampled else ca.SX      # a spline reference is MX
    t, x, tau = sym.sym("t"), sym.sym("x", 4 * n), sym.sym("tau", n)
    qd, dqd = build_reference(scenario.reference)(t)[:2]
    row = ca.vertcat(*trajectory_values(t, x, qd, dqd, tau, n))
    return ca.Function(f"{px}_row", [t, x, tau], [row], ["t", "x", "tau"], ["row"])


def generate_controller_module(controller: Controller, scenario: ScenarioParams, out_dir: Path | str, *,
                               baked: bool = False, real: str = "double", targets: tuple[Target, ...] = ()) -> Path:
    """Generate the C module into ``out_dir`` and return it (cross-compiled for ``targets``,
    their sizes in the manifest: :func:`codegen.writer.generate_module`; the ``codegen``
    command's study, :mod:`fjrm_cg.studies.codegen_study`, adds the emulated cost per step)."""
    return generate_module(controller_module_spec(controller, scenario, baked=baked, real=real), out_dir,
                           targets=targets)


def check_controller_module(controller: Controller, scenario: ScenarioParams, committed: Path | str, *,
                            baked: bool = False, real: str = "double") -> list[str]:
    """Regenerate into a temporary folder, without cross targets, and return the names of
    files that differ from ``committed`` (its manifest compared without the cross targets'
    entries, measurements of the sources rather than generated text; the ``codegen``
    command's check, :func:`fjrm_cg.studies.codegen_study.check_module`, compares those too)."""
    spec = controller_module_spec(controller, scenario, baked=baked, real=real)
    with tempfile.TemporaryDirectory() as tmp:
        generate_module(spec, tmp)
        return compare_dirs(committed, tmp, module_files(spec), target_sizes=False)


@dataclass(frozen=True)
class BuiltModule:
    """A generated module compiled into a shared library, with both loaders."""

    source_dir: Path
    library: Path
    prefix: str

    def ctypes(self) -> CtypesModule:
        return load_ctypes(self.library, self.source_dir / "manifest.json")

    def external(self, kernel: str = "step") -> ca.Function:
        """The CasADi kernel ``<prefix>_k_<kernel>`` through ``casadi.external``; ``step`` of a
        runtime-parameter module is its prepare and prepared-step kernels chained, so that it
        takes (t, y, xs, p) in both modes."""
        lib = str(self.library.resolve())
        try:
            return ca.external(f"{self.prefix}_k_{kernel}", lib)
        except RuntimeError:
            if kernel != "step":
                raise
        prepare, stepp = (ca.external(name, lib) for name in prepared_kernel_names(self.prefix))
        ins = [ca.MX.sym(stepp.name_in(i), stepp.sparsity_in(i)) for i in range(3)]
        p = ca.MX.sym("p", prepare.sparsity_in(0))
        outs = stepp(*ins, prepare(p))
        return ca.Function(f"{self.prefix}_k_step", [*ins, p], list(outs), ["t", "y", "xs", "p"],
                           [stepp.name_out(i) for i in range(stepp.n_out())])


def build_controller_module(source_dir: Path | str, build_dir: Path | str, *, prefix: str,
                            flags: tuple[str, ...] = MODULE_FLAGS, replay: bool = False) -> BuiltModule:
    """Compile a generated module (API + kernels) into ``build_dir/lib<prefix>.so``; with
    ``replay``, the replay helper of :mod:`codegen.replay` too (written into ``build_dir``)."""
    src = Path(source_dir)
    extra = [str(write_replay(read_manifest(src) or {}, build_dir).resolve())] if replay else []
    lib = build_module(src, Path(build_dir) / f"lib{prefix}.so", prefix=prefix, flags=flags, extra_sources=extra)
    return BuiltModule(source_dir=src, library=lib, prefix=prefix)
