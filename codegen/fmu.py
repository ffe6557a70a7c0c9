"""FMI 2.0 co-simulation FMUs around generated C: the controller module (a sampled-data step
with direct feedthrough) and a plant stepper ``(x, u, t, h) -> x_next``.

Semantics of the controller FMU (docs/deployment.md "FMU"): inputs set at t_k give the output at t_k
(the output depends directly on the inputs); ``fmi2DoStep(t_k, Ts)`` then advances the
internal state by one sample.  A communication step must end at the next sample (1e-9
relative), or within rounding at the current one (a summing master's last step: held).  Both
FMUs compute their outputs in Initialization Mode from the start values (InitialUnknowns).
A non-zero status of the module's step becomes ``fmi2Error``, with the module's status
string logged.  The plant FMU holds its input over the step and integrates it by the plant
kernel's RK4 sub-steps, exactly as the module's demo does.

The wrapper allocates its instance through the FMI callbacks (the FMI contract); the module
inside it still allocates nothing.  Nothing here knows about robots: names, units and sizes
come from the :class:`~codegen.spec.ModuleSpec`.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import tempfile
import uuid
import zipfile
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Sequence
from xml.sax.saxutils import quoteattr

import numpy as np

from .c_demo import plant_step_function
from .c_source import param_bounds
from .errors import CodegenError
from .pipeline import build
from .render import fragment, render
from .spec import MODULE_FLAGS, Block, ModuleSpec

__all__ = ["FmuVariable", "fmi_headers", "controller_fmu", "plant_fmu", "FMU_PLATFORM"]

#: The FMI platform folder of the binaries this machine builds.
FMU_PLATFORM = "linux64"

#: The most samples of the DefaultExperiment (its stopTime at most this many stepSize): fmpy's
#: ``simulate_fmu`` without an output interval takes the stepSize as its communication step
#: and doubles it until the horizon holds at most 1,000 of them, so with the scenario's
#: T = 10 s at Ts = 1e-4 s it stepped by 128 Ts = 0.0128 s, which the controller FMU refuses
#: (it accepts steps of Ts only).  1,000 samples also end short of the BLF guard with the
#: inputs held at their start values (a run alone trips it near 0.2 s at Section 4).
DEFAULT_EXPERIMENT_SAMPLES = 1000


@dataclass(frozen=True)
class FmuVariable:
    """One real scalar of an FMU, its value reference being its position."""

    name: str
    causality: str          # input, output, parameter
    description: str
    unit: str = ""
    start: float | None = None


def fmi_headers() -> Path:
    """The folder of the FMI 2.0 headers (fmpy ships them); CodegenError without fmpy."""
    try:
        import fmpy     # optional (the fmu extra): only building an FMU needs it
    except ImportError:
        raise CodegenError("building an FMU needs the FMI headers of fmpy: pip install 'fjrm-cg[fmu]'") from None
    path = Path(fmpy.__file__).parent / "c-code"
    if not (path / "fmi2Functions.h").is_file():
        raise CodegenError(f"fmpy at {path.parent} carries no FMI 2.0 headers")
    return path


def _blocks(blocks: Sequence[Block], causality: str, start: Sequence[float] | None = None) -> list[FmuVariable]:
    """One variable per entry of ``blocks``, named by :meth:`~codegen.spec.Block.fmi_names`
    (``q.joint1`` for a named entry, ``q[1]`` for a numbered one, a scalar block by its name),
    each with its block's doc and unit, the start values ``start`` in order (the value
    references are these positions, so naming entries moves none)."""
    out, k = [], 0
    for b in blocks:
        for name in b.fmi_names():
            out.append(FmuVariable(name=name, causality=causality, description=b.doc, unit=b.unit,
                                   start=None if start is None else float(start[k])))
            k += 1
    return out


def _default_stop(stop: float, step: float) -> float:
    """The DefaultExperiment's stopTime: ``stop``, or, if shorter, the longest horizon of at most
    :data:`DEFAULT_EXPERIMENT_SAMPLES` steps of ``step`` as fmpy counts them (its test is
    ``stop / step > 1000`` in floating point, so the product is moved down while it fails).

    Parameters
    ----------
    stop : float
        The horizon asked for (the scenario's T), > 0.
    step : float
        The DefaultExperiment's stepSize (the sample time Ts), > 0.

    Returns
    -------
    float
        The stopTime to write.
    """
    horizon = min(float(stop), DEFAULT_EXPERIMENT_SAMPLES * step)
    while horizon / step > DEFAULT_EXPERIMENT_SAMPLES:
        horizon = float(np.nextafter(horizon, 0.0))
    return horizon


def _model_description(*, identifier: str, description: str, variables: Sequence[FmuVariable], step: float,
                       stop: float, variable_step: bool, sources: Sequence[str], feedthrough: bool) -> str:
    units = sorted({v.unit for v in variables if v.unit})
    inputs = [i + 1 for i, v in enumerate(variables) if v.causality == "input"]
    outputs = [i + 1 for i, v in enumerate(variables) if v.causality == "output"]
    params = [i + 1 for i, v in enumerate(variables) if v.causality == "parameter"]
    deps = " ".join(map(str, inputs)) if feedthrough else ""
    # at initialisation the outputs are computed from the parameters too (initial="exact")
    init_deps = " ".join(map(str, (inputs if feedthrough else []) + params))
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<fmiModelDescription fmiVersion="2.0" modelName={quoteattr(identifier)} guid="@GUID@"',
        f'  description={quoteattr(description)} generationTool="fjrm-cg"',
        '  variableNamingConvention="structured" numberOfEventIndicators="0">',
        f'  <CoSimulation modelIdentifier={quoteattr(identifier)} canHandleVariableCommunicationStepSize='
        f'"{"true" if variable_step else "false"}" canGetAndSetFMUstate="false" canSerializeFMUstate="false"'
        ' canNotUseMemoryManagementFunctions="false">',
        "    <SourceFiles>",
        *[f"      <File name={quoteattr(s)}/>" for s in sources],
        "    </SourceFiles>",
        "  </CoSimulation>",
    ]
    if units:
        lines += ["  <UnitDefinitions>", *[f"    <Unit name={quoteattr(u)}/>" for u in units], "  </UnitDefinitions>"]
    # after UnitDefinitions, before ModelVariables (the FMI 2.0 schema's order); both FMUs get
    # the same experiment, so a master taking either's defaults runs both the same
    lines += [f'  <DefaultExperiment startTime="0" stopTime="{_default_stop(stop, step)!r}" stepSize="{step!r}"/>',
              "  <ModelVariables>"]
    for vr, v in enumerate(variables):
        attrs = f'name={quoteattr(v.name)} valueReference="{vr}" description={quoteattr(v.description)}'
        unit = f" unit={quoteattr(v.unit)}" if v.unit else ""
        if v.causality == "input":
            lines.append(f'    <ScalarVariable {attrs} causality="input" variability="continuous">'
                         f'<Real{unit} start="{v.start!r}"/></ScalarVariable>')
        elif v.causality == "output":
            lines.append(f'    <ScalarVariable {attrs} causality="output" variability="continuous" initial="calculated">'
                         f"<Real{unit}/></ScalarVariable>")
        else:
            lines.append(f'    <ScalarVariable {attrs} causality="parameter" variability="fixed" initial="exact">'
                         f'<Real{unit} start="{v.start!r}"/></ScalarVariable>')
    lines += ["  </ModelVariables>", "  <ModelStructure>", "    <Outputs>"]
    lines += [f'      <Unknown index="{i}" dependencies="{deps}"/>' for i in outputs]
    lines += ["    </Outputs>", "    <InitialUnknowns>"]
    lines += [f'      <Unknown index="{i}" dependencies="{init_deps}"/>' for i in outputs]
    lines += ["    </InitialUnknowns>", "  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def _wrapper(variables: Sequence[FmuVariable], state: str, model: str, includes: str) -> str:
    """The wrapper C file: the FMI functions every FMU here implements the same way
    (``templates/fmu_wrapper.c.in``: instance, logging, get/set, the unsupported optional ones)
    around the three model hooks of ``model`` (``model_init``, ``model_output``, ``model_step``)."""
    caus = {"input": 0, "output": 1, "parameter": 2}
    return render("fmu_wrapper.c.in", includes=includes, nv=len(variables), state=state,
                  causality=", ".join(str(caus[v.causality]) for v in variables),
                  start=", ".join(repr(v.start if v.start is not None else 0.0) for v in variables),
                  reset=fragment("fmu_reset.c.in"), model=model)


def _controller_model(spec: ModuleSpec, n_in: int, n_out: int) -> tuple[str, str]:
    """(the instance's model state, the model hooks) of the controller FMU
    (``templates/fmu_controller.c.in``)."""
    px = spec.prefix
    P = px.upper()
    meas = []
    off = 0
    for b in spec.measurements:
        meas.append(f"m->v + {off}")
        off += b.size
    ts_macro = next(b for b in spec.params if b.name == spec.sample_time_param).c_macro
    state = (f"double xi[{P}_NX]; double xi_next[{P}_NX]; double prep[{spec.prep_size}]; "
             f"double u[{P}_NU]; int next_valid;")
    module_bounds = param_bounds(spec)
    fmu_bounds = [_fmi_bound(spec, text) for text in module_bounds]
    failed = spec.failed("status")      # a limited output is a success, not an error of the FMU
    return state, fragment("fmu_controller.c.in", px=px, PX=P, p0=n_in + n_out, n_in=n_in, ts_macro=ts_macro,
                           meas_args=", ".join(meas), nbounds=max(len(module_bounds), 1), failed=failed,
                           module_bounds=", ".join(map(json.dumps, module_bounds)) or '""',
                           fmu_bounds=", ".join(map(json.dumps, fmu_bounds)) or '""')


_ENTRY = re.compile(r"\b([A-Za-z_][A-Za-z0-9_]*)\[(\d+)\]")


def _fmi_bound(spec: ModuleSpec, text: str) -> str:
    """A bound of the module's parameter check (``lengths[0] > 0``, entries from 0 as in C) by
    the FMU's variable names (``lengths[1] > 0``, or ``q0.joint1`` for a named entry)."""
    blocks = {b.name: b for b in spec.params}

    def fmi_name(m: re.Match) -> str:
        b, k = blocks.get(m.group(1)), int(m.group(2))
        return b.fmi_names()[k] if b is not None and k < b.size else m.group(0)
    return _ENTRY.sub(fmi_name, text)


def _zip(out: Path, files: dict[str, bytes]) -> Path:
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        for name in sorted(files):        # fixed order and time stamps: the same inputs, the same bytes
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            z.writestr(info, files[name])
    os.replace(tmp, out)
    return out


def _assemble(*, out: Path, identifier: str, description: str, variables: Sequence[FmuVariable], step: float,
              stop: float, variable_step: bool, feedthrough: bool, wrapper: str, sources: dict[str, bytes],
              flags: Sequence[str]) -> Path:
    names = [f"{identifier}_fmu.c", *sorted(n for n in sources if n.endswith(".c"))]
    md = _model_description(identifier=identifier, description=description, variables=variables, step=step,
                            stop=stop, variable_step=variable_step, sources=names, feedthrough=feedthrough)
    digest = hashlib.sha256(md.encode() + wrapper.encode() + b"".join(sources[k] for k in sorted(sources)))
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, "fjrm-cg:" + digest.hexdigest())) + "}"
    md, wrapper = md.replace("@GUID@", guid), wrapper.replace("@GUID@", guid)
    files = {f"sources/{k}": v for k, v in sources.items()}
    files[f"sources/{identifier}_fmu.c"] = wrapper.encode()
    files["modelDescription.xml"] = md.encode()
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        for name, data in files.items():
            (t / name).parent.mkdir(parents=True, exist_ok=True)
            (t / name).write_bytes(data)
        c_files = [t / "sources" / n for n in names]
        lib = build(c_files, t / f"{identifier}.so", flags=[*flags, f"-I{fmi_headers()}", f"-I{t / 'sources'}"])
        files[f"binaries/{FMU_PLATFORM}/{identifier}.so"] = lib.read_bytes()
    out.parent.mkdir(parents=True, exist_ok=True)
    return _zip(out, files)


def controller_fmu(spec: ModuleSpec, module_dir: Path | str, out: Path | str, *, stop: float) -> Path:
    """The FMI 2.0 co-simulation FMU ``out`` (``<prefix>.fmu``) of a generated runtime-parameter
    double module in ``module_dir``: inputs the measurement blocks, outputs the output block,
    every runtime parameter entry a fixed parameter by name (its default the start value),
    the sample time the default and only communication step; units from the blocks' ``unit``.
    The DefaultExperiment steps by Ts to ``stop``, or to :data:`DEFAULT_EXPERIMENT_SAMPLES`
    samples if that is shorter (so fmpy's ``simulate_fmu`` runs it with its defaults)."""
    if spec.baked or spec.real != "double":
        raise CodegenError("controller_fmu: needs a runtime-parameter double module (FMI 2.0 reals are double)")
    d = Path(module_dir)
    y0 = spec.demo.x0 if spec.demo is not None else (0.0,) * spec.ny
    if spec.demo is not None and spec.demo.inputs is not None:      # a runtime reference: its value at t = 0
        y0 = tuple(y0) + tuple(float(v) for v in np.asarray(spec.demo.inputs(0.0)).ravel())
    variables = (_blocks(spec.measurements, "input", start=y0) + _blocks([spec.output], "output")
                 + _blocks(spec.params, "parameter", start=spec.param_defaults))
    state, model = _controller_model(spec, spec.ny, spec.output.size)
    px = spec.prefix
    wrapper = _wrapper(variables, state, model, f'#include "{px}.h"')
    sources = {name: (d / name).read_bytes() for name in (f"{px}.c", f"{px}.h", f"{px}_kernels.c", f"{px}_kernels.h")}
    ts = spec.param_defaults[spec.param_offset(spec.sample_time_param)]
    return _assemble(out=Path(out), identifier=px, description=spec.title, variables=variables, step=ts, stop=stop,
                     variable_step=False, feedthrough=True, wrapper=wrapper, sources=sources, flags=MODULE_FLAGS)


def plant_fmu(spec: ModuleSpec, module_dir: Path | str, out: Path | str, *, stop: float) -> Path:
    """The FMI 2.0 co-simulation FMU ``out`` of the module's demo plant (``<prefix>_plant``):
    input the module's output block (held over each step), outputs the plant state (the
    module's measurement blocks), the initial state as parameters; each communication step is
    integrated by ceil(h / max_substep) RK4 sub-steps of the plant kernel, as in the demo.
    Any step h > 0 is accepted; the DefaultExperiment is the controller FMU's (steps of the
    module's Ts to ``stop``, at most :data:`DEFAULT_EXPERIMENT_SAMPLES` of them)."""
    if spec.demo is None:
        raise CodegenError("plant_fmu: the module has no demo plant")
    d = Path(module_dir)
    px = spec.prefix
    ident = f"{px}_plant"
    nx = len(spec.demo.x0)
    # the plant's outputs are the measurement blocks of its state (those after it, a runtime
    # reference's, come from elsewhere)
    state_blocks, size = [], 0
    for b in spec.measurements:
        if size < nx:
            state_blocks.append(b)
            size += b.size
    variables = (_blocks([spec.output], "input", start=(0.0,) * spec.output.size)
                 + _blocks(state_blocks, "output"))
    x0_blocks = [replace(b, name=f"{b.name}_0", doc=f"initial {b.doc}") for b in state_blocks]
    variables += _blocks(x0_blocks, "parameter", start=spec.demo.x0)
    model = fragment("fmu_plant.c.in", nx=nx, nu=spec.output.size, p_x0=spec.output.size + nx,
                     max_substep=repr(spec.demo.max_substep), plant_step=plant_step_function(spec, str(nx)))
    wrapper = _wrapper(variables, f"double x[{nx}];", model, f'#include <math.h>\n\n#include "{px}_plant.h"')
    sources = {name: (d / name).read_bytes() for name in (f"{px}_plant.c", f"{px}_plant.h")}
    return _assemble(out=Path(out), identifier=ident, description=f"the plant of {spec.title} (RK4, input held)",
                     variables=variables, step=spec.param_defaults[spec.param_offset(spec.sample_time_param)],
                     stop=stop, variable_step=True, feedthrough=False, wrapper=wrapper, sources=sources,
                     flags=MODULE_FLAGS)
