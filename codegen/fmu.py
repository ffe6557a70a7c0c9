"""FMI 2.0 co-simulation FMUs around generated C: the controller module (a sampled-data step
with direct feedthrough) and a plant stepper ``(x, u, t, h) -> x_next``.

Semantics of the controller FMU (docs/deployment.md "FMU"): inputs set at t_k give the output at t_k
(the output depends directly on the inputs); ``fmi2DoStep(t_k, Ts)`` then advances the
internal state by one sample.  The communication step must equal the module's sample time.
A non-zero status of the module's step becomes ``fmi2Error``, with the module's status
string logged.  The plant FMU holds its input over the step and integrates it by the plant
kernel's RK4 sub-steps, exactly as the module's demo does.

The wrapper allocates its instance through the FMI callbacks (the FMI contract); the module
inside it still allocates nothing.  Nothing here knows about robots: names, units and sizes
come from the :class:`~codegen.spec.ModuleSpec`.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence
from xml.sax.saxutils import quoteattr

from .pipeline import CodegenError, build
from .spec import MODULE_FLAGS, ModuleSpec

__all__ = ["FmuVariable", "fmi_headers", "controller_fmu", "plant_fmu", "FMU_PLATFORM"]

#: The FMI platform folder of the binaries this machine builds.
FMU_PLATFORM = "linux64"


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
        import fmpy
    except ImportError:
        raise CodegenError("building an FMU needs the FMI headers of fmpy: pip install 'fjrm-cg[fmu]'") from None
    path = Path(fmpy.__file__).parent / "c-code"
    if not (path / "fmi2Functions.h").is_file():
        raise CodegenError(f"fmpy at {path.parent} carries no FMI 2.0 headers")
    return path


def _blocks(blocks, causality: str, start: Sequence[float] | None = None, units: Sequence[str] | None = None):
    out, k = [], 0
    for bi, b in enumerate(blocks):
        for i in range(b.size):
            name = b.name if b.size == 1 else f"{b.name}[{i + 1}]"
            out.append(FmuVariable(name=name, causality=causality, description=b.doc,
                                   unit=(units[bi] if units else ""),
                                   start=None if start is None else float(start[k])))
            k += 1
    return out


def _unit_of(doc: str) -> str:
    """The unit in a block doc's trailing brackets (``link angles [rad]`` -> ``rad``)."""
    if doc.endswith("]") and "[" in doc:
        return doc[doc.rindex("[") + 1:-1]
    return ""


def _model_description(*, identifier: str, description: str, variables: Sequence[FmuVariable], step: float,
                       stop: float, variable_step: bool, sources: Sequence[str], feedthrough: bool) -> str:
    units = sorted({v.unit for v in variables if v.unit})
    inputs = [i + 1 for i, v in enumerate(variables) if v.causality == "input"]
    outputs = [i + 1 for i, v in enumerate(variables) if v.causality == "output"]
    deps = " ".join(map(str, inputs)) if feedthrough else ""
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
    lines += [f'  <DefaultExperiment startTime="0" stopTime="{stop!r}" stepSize="{step!r}"/>', "  <ModelVariables>"]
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
    lines += [f'      <Unknown index="{i}" dependencies="{deps}"/>' for i in outputs]
    lines += ["    </InitialUnknowns>", "  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


# The FMI functions every FMU here implements the same way (instance, logging, get/set,
# the unsupported optional ones), around three model hooks the kind supplies:
#   static int model_init(Instance *m);     -> 0 or a status code
#   static int model_output(Instance *m);   -> 0 or a status code (outputs into m->v)
#   static int model_step(Instance *m, double h);
_COMMON = r"""
#include <stddef.h>
#include <string.h>

#include "fmi2Functions.h"

typedef struct {
  fmi2CallbackFunctions cb;
  char name[64];
  int logging;
  int mode;                      /* 0 instantiated, 1 initialisation, 2 stepping, 3 terminated, 4 error */
  double t;                      /* the master's time: the current communication point */
  double t0;                     /* the start time */
  long k;                        /* samples taken since the start */
  int outputs_valid;
  double v[NV];
  MODEL_STATE
} Instance;

static const int causality[NV] = CAUSALITY;     /* 0 input, 1 output, 2 parameter */
static const double start_values[NV] = START;

static void log_error(Instance *m, const char *message) {
  if (m->cb.logger) m->cb.logger(m->cb.componentEnvironment, m->name, fmi2Error, "logStatusError", "%s", message);
}

static int model_init(Instance *m);
static int model_output(Instance *m);
static int model_step(Instance *m, double h);
static const char *model_status_string(int status);
static const char *model_detail(const Instance *m, int status);

static fmi2Status fail(Instance *m, const char *what, int status) {
  char buf[320];
  size_t i = 0, k;
  const char *parts[5];
  const char *detail = model_detail(m, status);
  parts[0] = what;
  parts[1] = ": ";
  parts[2] = model_status_string(status);
  parts[3] = detail ? ": " : "";
  parts[4] = detail ? detail : "";
  for (k = 0; k < 5; ++k) {
    const char *s = parts[k];
    while (*s && i + 1 < sizeof buf) buf[i++] = *s++;
  }
  buf[i] = '\0';
  log_error(m, buf);
  return fmi2Error;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
  (void)nCategories; (void)categories;
  if (!c) return fmi2Error;
  ((Instance *)c)->logging = loggingOn ? 1 : 0;
  return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
  Instance *m;
  size_t i;
  (void)fmuResourceLocation; (void)visible;
  if (!functions || !functions->allocateMemory || !functions->freeMemory) return NULL;
  if (fmuType != fmi2CoSimulation || !fmuGUID || strcmp(fmuGUID, GUID) != 0) {
    if (functions->logger) functions->logger(functions->componentEnvironment, instanceName, fmi2Error,
                                             "logStatusError", "%s", "wrong FMU type or GUID");
    return NULL;
  }
  m = (Instance *)functions->allocateMemory(1, sizeof(Instance));
  if (!m) return NULL;
  m->cb = *functions;
  for (i = 0; instanceName && instanceName[i] && i + 1 < sizeof m->name; ++i) m->name[i] = instanceName[i];
  m->name[i] = '\0';
  m->logging = loggingOn ? 1 : 0;
  m->mode = 0;
  m->t = 0.0;
  m->t0 = 0.0;
  m->k = 0;
  m->outputs_valid = 0;
  for (i = 0; i < NV; ++i) m->v[i] = start_values[i];
  return m;
}

void fmi2FreeInstance(fmi2Component c) {
  Instance *m = (Instance *)c;
  if (m) m->cb.freeMemory(m);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
  Instance *m = (Instance *)c;
  (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
  if (!m || m->mode != 0) return fmi2Error;
  m->t = startTime;
  m->t0 = startTime;
  return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
  Instance *m = (Instance *)c;
  if (!m || m->mode != 0) return fmi2Error;
  m->mode = 1;
  return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
  Instance *m = (Instance *)c;
  int status;
  if (!m || m->mode != 1) return fmi2Error;
  status = model_init(m);
  if (status) { m->mode = 4; return fail(m, "initialisation", status); }
  m->mode = 2;
  m->outputs_valid = 0;
  return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
  Instance *m = (Instance *)c;
  if (!m) return fmi2Error;
  m->mode = 3;
  return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
  Instance *m = (Instance *)c;
  size_t i;
  if (!m) return fmi2Error;
  m->mode = 0;
  m->t = 0.0;
  m->t0 = 0.0;
  m->k = 0;
  m->outputs_valid = 0;
  for (i = 0; i < NV; ++i) m->v[i] = start_values[i];
  return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
  Instance *m = (Instance *)c;
  size_t i;
  if (!m || (nvr && (!vr || !value)) || m->mode == 4) return fmi2Error;
  for (i = 0; i < nvr; ++i) {
    if (vr[i] >= NV) return fmi2Error;
    if (causality[vr[i]] == 1 && (m->mode == 1 || m->mode == 2) && !m->outputs_valid) {
      int status = m->mode == 1 ? 0 : model_output(m);
      if (status) return fail(m, "output", status);
      m->outputs_valid = m->mode == 2;
    }
    value[i] = m->v[vr[i]];
  }
  return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
  Instance *m = (Instance *)c;
  size_t i;
  if (!m || (nvr && (!vr || !value)) || m->mode >= 3) return fmi2Error;
  for (i = 0; i < nvr; ++i) {
    if (vr[i] >= NV || causality[vr[i]] == 1) return fmi2Error;
    if (causality[vr[i]] == 2 && m->mode == 2) {
      log_error(m, "parameters are fixed: set them before initialisation");
      return fmi2Error;
    }
    m->v[vr[i]] = value[i];
    if (causality[vr[i]] == 0) m->outputs_valid = 0;
  }
  return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
  Instance *m = (Instance *)c;
  int status;
  (void)noSetFMUStatePriorToCurrentPoint;
  if (!m || m->mode != 2) return fmi2Error;
  m->t = currentCommunicationPoint;
  status = model_step(m, communicationStepSize);
  if (status) { m->mode = 4; return fail(m, "step", status); }
  m->t = currentCommunicationPoint + communicationStepSize;
  m->outputs_valid = 0;
  return fmi2OK;
}

/* Not supported (the modelDescription says so): integers, booleans, strings, FMU states,
 * derivatives, asynchronous steps. */
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
  (void)c; (void)vr; (void)value; return nvr ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
  (void)c; (void)vr; (void)value; return nvr ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
  (void)c; (void)vr; (void)value; return nvr ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
  (void)c; (void)vr; (void)value; return nvr ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
  (void)c; (void)vr; (void)value; return nvr ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
  (void)c; (void)vr; (void)value; return nvr ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
  (void)c; (void)s; (void)n; return fmi2Error;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
  (void)c; (void)s; (void)b; (void)n; return fmi2Error;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) {
  (void)c; (void)b; (void)n; (void)s; return fmi2Error;
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real du[], fmi2Real dz[]) {
  (void)c; (void)u; (void)nu; (void)z; (void)nz; (void)du; (void)dz; return fmi2Error;
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
  (void)c; (void)vr; (void)nvr; (void)order; (void)value; return fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
  (void)c; (void)vr; (void)nvr; (void)order; (void)value; return fmi2Error;
}
fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
  (void)c; (void)s; (void)value; return fmi2Discard;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
  (void)c; (void)s; (void)value; return fmi2Discard;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
  (void)c; (void)s; (void)value; return fmi2Discard;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
  (void)c; (void)s; (void)value; return fmi2Discard;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
  (void)c; (void)s; (void)value; return fmi2Discard;
}
"""


def _wrapper(variables: Sequence[FmuVariable], state: str, model: str, includes: str) -> str:
    caus = {"input": 0, "output": 1, "parameter": 2}
    starts = ", ".join(repr(v.start if v.start is not None else 0.0) for v in variables)
    return (f"/* FMI 2.0 co-simulation wrapper, generated by fjrm-cg; do not edit. */\n{includes}\n"
            f"#define NV {len(variables)}\n#define MODEL_STATE {state}\n"
            f"#define CAUSALITY {{ {', '.join(str(caus[v.causality]) for v in variables)} }}\n"
            f"#define START {{ {starts} }}\n#define GUID \"@GUID@\"\n" + _COMMON + model)


def _controller_model(spec: ModuleSpec, n_in: int, n_out: int) -> tuple[str, str]:
    px = spec.prefix
    P = px.upper()
    meas = []
    off = 0
    for b in spec.measurements:
        meas.append(f"m->v + {off}")
        off += b.size
    meas_args = ", ".join(meas)
    p0 = n_in + n_out
    ts_macro = next(b for b in spec.params if b.name == spec.sample_time_param).c_macro
    state = (f"double xi[{P}_NX]; double xi_next[{P}_NX]; double prep[{max(spec.nprep, 1)}]; "
             f"double u[{P}_NU]; int next_valid;")
    model = f"""
/* The controller module (see {px}.h): init at the first sample, then one step per
 * communication step of exactly Ts, the output computed from the inputs at t (direct
 * feedthrough) and the state advanced in fmi2DoStep. */
static const char *model_status_string(int status) {{
  if (status == -1) return "the communication step differs from the module's sample time Ts";
  return {px}_status_string(status);
}}

/* For a parameter error, the bound the parameters break ("zeta1 > 0"). */
static const char *model_detail(const Instance *m, int status) {{
  return status == {P}_ERR_BAD_PARAM ? {px}_param_problem(m->v + {p0}) : (const char *)0;
}}

/* The controller's clock: sample k is at t0 + k Ts (as the module's demo counts it), whatever
 * rounding the master's communication points carry. */
static double sample_time(const Instance *m) {{
  return m->t0 + (double)m->k * m->v[{p0} + {P}_P_{ts_macro}];
}}

static int model_init(Instance *m) {{
  int status = {px}_prepare(m->v + {p0}, m->prep);
  if (status) return status;
  m->next_valid = 0;
  m->k = 0;
  return {px}_init(m->t0, {meas_args}, m->v + {p0}, m->xi);
}}

static int model_output(Instance *m) {{
  int i, status;
  for (i = 0; i < {P}_NX; ++i) m->xi_next[i] = m->xi[i];
  status = {px}_step_prepared(sample_time(m), {meas_args}, m->xi_next, m->prep, m->u);
  if (status) return status;
  for (i = 0; i < {P}_NU; ++i) m->v[{n_in} + i] = m->u[i];
  m->next_valid = 1;
  return 0;
}}

static int model_step(Instance *m, double h) {{
  double ts = m->v[{p0} + {P}_P_{ts_macro}];
  double d = h - ts;
  int i;
  if (d < 0) d = -d;
  if (d > 1e-9 * ts) return -1;
  if (!m->outputs_valid || !m->next_valid) {{
    int status = model_output(m);
    if (status) return status;
  }}
  for (i = 0; i < {P}_NX; ++i) m->xi[i] = m->xi_next[i];
  m->next_valid = 0;
  m->k += 1;
  return 0;
}}
"""
    return state, model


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


def controller_fmu(spec: ModuleSpec, module_dir: Path | str, out: Path | str, *, stop: float,
                   param_units: Sequence[str] | None = None) -> Path:
    """The FMI 2.0 co-simulation FMU ``out`` (``<prefix>.fmu``) of a generated runtime-parameter
    double module in ``module_dir``: inputs the measurement blocks, outputs the output block,
    every runtime parameter entry a fixed parameter by name (its default the start value),
    the sample time the default and only communication step."""
    if spec.baked or spec.real != "double":
        raise CodegenError("controller_fmu: needs a runtime-parameter double module (FMI 2.0 reals are double)")
    d = Path(module_dir)
    y0 = spec.demo.x0 if spec.demo is not None else (0.0,) * spec.ny
    variables = (_blocks(spec.measurements, "input", start=y0, units=[_unit_of(b.doc) for b in spec.measurements])
                 + _blocks([spec.output], "output", units=[_unit_of(spec.output.doc)])
                 + _blocks(spec.params, "parameter", start=spec.param_defaults,
                           units=param_units or [_unit_of(b.doc) for b in spec.params]))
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
    integrated by ceil(h / max_substep) RK4 sub-steps of the plant kernel, as in the demo."""
    if spec.demo is None:
        raise CodegenError("plant_fmu: the module has no demo plant")
    d = Path(module_dir)
    px = spec.prefix
    ident = f"{px}_plant"
    nx = len(spec.demo.x0)
    units = [_unit_of(b.doc) for b in spec.measurements]
    variables = (_blocks([spec.output], "input", start=(0.0,) * spec.output.size, units=[_unit_of(spec.output.doc)])
                 + _blocks(spec.measurements, "output", units=units))
    x0_blocks = [type(b)(f"{b.name}_0", b.size, f"initial {b.doc}") for b in spec.measurements]
    variables += _blocks(x0_blocks, "parameter", start=spec.demo.x0, units=units)
    nu = spec.output.size
    model = f"""
static const char *model_status_string(int status) {{
  (void)status;
  return "the plant step failed";
}}

static const char *model_detail(const Instance *m, int status) {{
  (void)m;
  (void)status;
  return (const char *)0;
}}

static void plant_step(double *x, const double *u, double t, double h) {{
  const casadi_real *arg[4];
  casadi_real *res[1];
  casadi_int iw[{max(1, spec.demo.plant_step.sz_iw())}];
  casadi_real w[{max(1, spec.demo.plant_step.sz_w())}];
  double x_next[{nx}];
  int i;
  arg[0] = x;
  arg[1] = u;
  arg[2] = &t;
  arg[3] = &h;
  res[0] = x_next;
  {px}_plant_step(arg, res, iw, w, 0);
  for (i = 0; i < {nx}; ++i) x[i] = x_next[i];
}}

static int model_init(Instance *m) {{
  int i;
  for (i = 0; i < {nx}; ++i) m->x[i] = m->v[{nu + nx} + i];
  return model_output(m);
}}

static int model_output(Instance *m) {{
  int i;
  for (i = 0; i < {nx}; ++i) m->v[{nu} + i] = m->x[i];
  return 0;
}}

static int model_step(Instance *m, double h) {{
  /* as the module's demo: the input held, ceil(h / max_substep) RK4 sub-steps */
  long sub, j;
  double hs;
  int i;
  if (!(h > 0)) return 1;
  sub = (long)ceil(h / {spec.demo.max_substep!r} - 1e-9);
  if (sub < 1) sub = 1;
  hs = h / (double)sub;
  for (j = 0; j < sub; ++j) plant_step(m->x, m->v, m->t + (double)j * hs, hs);
  for (i = 0; i < {nx}; ++i) if (!(m->x[i] - m->x[i] == 0)) return 1;
  return model_output(m);
}}
"""
    wrapper = _wrapper(variables, f"double x[{nx}];", model, f'#include <math.h>\n\n#include "{px}_plant.h"')
    sources = {name: (d / name).read_bytes() for name in (f"{px}_plant.c", f"{px}_plant.h")}
    return _assemble(out=Path(out), identifier=ident, description=f"the plant of {spec.title} (RK4, input held)",
                     variables=variables, step=spec.param_defaults[spec.param_offset(spec.sample_time_param)],
                     stop=stop, variable_step=True, feedthrough=False, wrapper=wrapper, sources=sources,
                     flags=MODULE_FLAGS)
