"""The closed-loop demo ``<prefix>_demo.c`` of a generated module: the plant integrated
between samples (in double: it stands for the world around the controller), the controller
stepped once per sample in its own precision, a CSV row per print period from t = 0 to the
horizon, its columns and values the spec's (``DemoSpec.columns``, ``DemoSpec.row``).  The C is
``templates/demo*.c.in`` and ``templates/plant_step.c.in``."""

from __future__ import annotations

from dataclasses import dataclass

from .render import fragment, render
from .spec import ModuleSpec, c_number

__all__ = ["DemoPlant", "demo_text", "plant_step_function", "DEMO_MAX_HORIZON", "DEMO_MAX_STEPS"]

#: The demo's largest horizon T [s] and number of samples (within a 32-bit long: the sample
#: counter); a larger, non-numeric or non-finite argument is one line on stderr, exit 2.
DEMO_MAX_HORIZON = 1e6
DEMO_MAX_STEPS = 2e9


@dataclass(frozen=True)
class DemoPlant:
    """The world a demo program closes the loop through, when it is not the demo's plant
    kernel: the program's name, a phrase for its header comment, the C it includes, its
    ``plant_step(x, u, t, h)`` and the statement that opens it before the first row (the
    MuJoCo loop of :mod:`codegen.c_mujoco`).

    Attributes
    ----------
    program : the program's name, ``{prefix}`` standing for the module's prefix.
    what : what the program is, for the first line of its comment.
    doc : how the plant is integrated between samples (one sentence, no final period).
    includes : C lines after the module's includes, each ending in a newline.
    step : the C of ``static void plant_step(double *x, const double *u, double t, double h)``
        and what it needs; x is the plant state, ``NXP`` entries.
    open : C statements run once before the CSV header (x holds the initial state), each
        ending in a newline; they may ``return`` a non-zero status.
    """

    program: str
    what: str
    doc: str
    includes: str
    step: str
    open: str


def plant_step_function(spec: ModuleSpec, nx: str) -> str:
    """The C function ``plant_step(x, u, t, h)`` that calls the demo's plant kernel once (the
    demo's and the plant FMU's), ``nx`` the C expression of the plant state's size."""
    assert spec.demo is not None
    k = spec.demo.plant_step
    return fragment("plant_step.c.in", px=spec.prefix, nx=nx, iw=max(1, k.sz_iw()), w=max(1, k.sz_w()))


def demo_text(spec: ModuleSpec, plant: DemoPlant | None = None) -> str:
    """The text of ``<prefix>_demo.c``, the closed-loop demo of ``spec.demo``; with ``plant``,
    the same program closing the loop through that plant instead of the demo's plant kernel
    (the kernels for its rows and runtime inputs still the demo's)."""
    assert spec.demo is not None
    d = spec.demo
    P = spec.prefix.upper()
    px = spec.prefix
    R = spec.rt.c_type
    meas = ", ".join(f"y + {off}" for _, off in spec.measurement_offsets())
    ts_block = next(b for b in spec.params if b.name == spec.sample_time_param)
    if spec.baked:
        runtime = {"decl_prep": "", "prepare": "", "default_params": "", "p_init": "",
                   "step_call": f"{px}_step(tk, {meas}, xi, u)", "step_name": "step",
                   "ts_expr": f"(double){P}_SAMPLE_TIME_DEFAULT"}
    else:
        runtime = {"decl_prep": f"  {R} p[{P}_NP];\n  {R} prep[{f'{P}_NPREP' if spec.nprep > 0 else 1}];\n",
                   "prepare": render("demo_prepare.c.in", px=px, PX=P), "default_params": f"  {px}_default_params(p);\n",
                   "p_init": ", p", "step_call": f"{px}_step_prepared(tk, {meas}, xi, prep, u)",
                   "step_name": "step_prepared", "ts_expr": f"(double)p[{P}_P_{ts_block.c_macro}]"}
    runtime["step_failed"] = spec.failed("status")
    row = d.row
    csv_row = fragment("demo_row.c.in", px=px, sz_arg=max(3, row.sz_arg()), sz_res=max(1, row.sz_res()),
                       iw=max(1, row.sz_iw()), w=max(1, row.sz_w()))
    # a measurement beyond the plant state (a runtime reference): the demo computes it at each
    # sample with its own kernel and passes it with the plant state
    if d.inputs is not None:
        f = d.inputs
        inputs = {"inputs_function": "\n" + fragment("demo_inputs.c.in", px=px, R=R, sz_arg=max(1, f.sz_arg()),
                                                     sz_res=max(1, f.sz_res()), iw=max(1, f.sz_iw()),
                                                     w=max(1, f.sz_w()), n_inputs=f.numel_out(0)),
                  "inputs_at0": "  demo_inputs(0.0, y);\n", "inputs_at_t": "    demo_inputs(t, y);\n",
                  "ny": f"NXP + {f.numel_out(0)}"}
    else:
        inputs = {"inputs_function": "", "inputs_at0": "", "inputs_at_t": "", "ny": "NXP"}
    if plant is None:
        world = {"program": f"{px}_demo", "what": "closed-loop demo",
                 "plant_doc": "Integrates the plant by RK4 between controller samples (output held, in double)",
                 "plant_includes": "", "plant_step": plant_step_function(spec, "NXP"), "plant_open": ""}
    else:
        world = {"program": plant.program.format(prefix=px), "what": plant.what, "plant_doc": plant.doc,
                 "plant_includes": plant.includes, "plant_step": plant.step, "plant_open": plant.open}
    return render("demo.c.in", px=px, PX=P, R=R, nxp=len(d.x0), meas=meas, header=",".join(d.columns),
                  nrow=len(d.columns), x0=", ".join(c_number(v) for v in d.x0), horizon=c_number(d.horizon),
                  print_period=c_number(d.print_period), max_substep=c_number(d.max_substep),
                  max_horizon=c_number(DEMO_MAX_HORIZON), max_steps=c_number(DEMO_MAX_STEPS),
                  csv_row=csv_row, **world, **runtime, **inputs)
