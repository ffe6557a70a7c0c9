"""The single-precision module (issue 10): compiled with no promotion to double, and its drift
against the double module within the stated bounds (fjrm_cg.studies.float_study)."""

from __future__ import annotations

import re

import pytest

from fjrm_cg.studies.float_study import FLOAT_LOOP_TAIL, FLOAT_STATE_BOUND, FLOAT_TAU_BOUND, float_closed_loop, float_pointwise


def test_float_module_is_float_throughout(committed_module_dir):
    folder = committed_module_dir.parent / "dnismco_f32"
    kernels = (folder / "fjrm_dnismco_f32_kernels.c").read_text()
    api = (folder / "fjrm_dnismco_f32.c").read_text() + (folder / "fjrm_dnismco_f32.h").read_text()
    assert "#define casadi_real float" in kernels and "double" not in api
    # sin, cos, exp, expm1 are the module's own single-precision functions (templates/mathf.c.in),
    # no libm call of them left (issue 23: compiler_rt computed them in soft double on the M4F)
    assert re.search(r"\bexp\(", kernels) is None and "casadi_mathf_exp(" in kernels
    assert not re.findall(r"\b(?:sinf|cosf|expf|expm1f)\(", kernels)
    # every real literal carries the f suffix
    assert not re.findall(r"(?<![\w.])\d+\.\d*(?:e[+-]\d+)?(?![\w.f])", kernels)
    assert "-Wdouble-promotion" in (folder / "Makefile").read_text()


@pytest.mark.slow
def test_float_and_double_modules_link_into_one_program(dnismco, section4, tmp_path):
    import subprocess
    from codegen.spec import MODULE_FLAGS
    from fjrm_cg.studies.cmodule import generate_controller_module
    d = generate_controller_module(dnismco, section4, tmp_path / "d")
    f = generate_controller_module(dnismco, section4, tmp_path / "f", real="float")
    main = tmp_path / "main.c"
    main.write_text('#include "fjrm_dnismco.h"\n#include "fjrm_dnismco_f32.h"\n'
                    "int main(void) {\n  double p[FJRM_DNISMCO_NP]; float pf[FJRM_DNISMCO_F32_NP];\n"
                    "  fjrm_dnismco_default_params(p); fjrm_dnismco_f32_default_params(pf);\n"
                    "  return (FJRM_DNISMCO_NPREP == FJRM_DNISMCO_F32_NPREP && (float)p[3] == pf[3]) ? 0 : 1;\n}\n")
    exe = tmp_path / "both"
    srcs = [d / "fjrm_dnismco.c", d / "fjrm_dnismco_kernels.c", f / "fjrm_dnismco_f32.c", f / "fjrm_dnismco_f32_kernels.c"]
    subprocess.run(["gcc", *MODULE_FLAGS, "-I", str(d), "-I", str(f), str(main), *map(str, srcs), "-o", str(exe),
                    "-lm"], check=True)
    assert subprocess.run([str(exe)]).returncode == 0


@pytest.mark.slow
def test_float_pointwise_drift_within_stated_bounds(dnismco, section4, tmp_path):
    r = float_pointwise(dnismco, section4, tmp_path, count=10_000)
    assert r.statuses_differ == 0
    assert r.tau_max <= FLOAT_TAU_BOUND and r.state_max <= FLOAT_STATE_BOUND, r
    assert r.tau_max > 0          # float is not double: the comparison can see a difference


@pytest.mark.slow
def test_float_closed_loop_tracks_like_double(section4, tmp_path):
    loop = float_closed_loop("dnismco", section4, 1e-4, tmp_path)
    assert loop.float_status == 0 and loop.passed, loop
    for f, d in zip(loop.tail_max_e_float, loop.tail_max_e_double):
        assert abs(f - d) <= FLOAT_LOOP_TAIL * d
    # the torque is where float shows (docs/deployment.md "float32"): it differs, by far more than rounding
    assert loop.tail_tau_difference > 1e-3 * loop.tail_tau_double
