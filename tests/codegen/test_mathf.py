"""The float module's own sinf, cosf, expf, expm1f (issue 23 item 2, templates/mathf.c.in): their
error in ulp over every 4099th float of each range stays within the bound the exhaustive run
states (docs/deployment.md "Single-precision math", python benchmarks/bench_mathf.py --record),
the special values are right, and the float kernels call none of libm's versions."""

from __future__ import annotations

import pytest

from codegen.harness import mathf_ulp

#: The stated bounds [ulp]: the exhaustive maxima of benchmarks/results/mathf.jsonl rounded up
#: to the next 0.1 (sinf 1.57, cosf 1.58, expf 1.05, expm1f 1.76).
BOUND = {"sin": 1.6, "cos": 1.6, "exp": 1.1, "expm1": 1.8}
#: The share of results equal to the exact one rounded: measured 95% (cosf) to 99.5% (expm1f).
CORRECTLY_ROUNDED = 0.94
#: Every n-th float (a prime, so that the sample does not follow the binades' structure).
STRIDE = 4099
RANGES = (("sin", 0.0, 16777215.0), ("sin", -0.0, -16777215.0), ("cos", 0.0, 16777215.0),
          ("cos", -0.0, -16777215.0), ("exp", -0.0, -104.0), ("exp", 0.0, 89.0), ("expm1", -0.0, -18.0),
          ("expm1", 0.0, 89.0))


@pytest.mark.parametrize("name,lo,hi", RANGES)
def test_error_within_the_stated_bound(name, lo, hi):
    r = mathf_ulp(name, lo, hi, STRIDE)
    print(r)
    assert r.wrong_class == 0 and r.wrong_zero_sign == 0 and r.count > 10_000
    assert r.max_ulp <= BOUND[name], r
    assert r.correctly_rounded >= CORRECTLY_ROUNDED * r.count, r


@pytest.mark.parametrize("zero", [0.0, -0.0])
@pytest.mark.parametrize("name", ["sin", "cos", "exp", "expm1"])
def test_a_zero_argument_gives_the_c_librarys_result_sign_included(name, zero):
    """sinf(-0) and expm1f(-0) are -0 in C (odd, and e^x - 1 ~ x); the module's gave +0 (the
    polynomials' r + r^3 S(r^2) is -0 + +0), which == could not tell from -0, so the ulp suite
    counted it correctly rounded.  cosf and expf give 1 for either zero."""
    r = mathf_ulp(name, zero, zero)
    assert r.count == 1 and r.wrong_zero_sign == 0 and r.correctly_rounded == 1, r


def test_special_values(tmp_path):
    """NaN and infinities, the overflow and underflow edges, and NaN from |x| = 2^24 on for sinf,
    cosf (the reduction's range): checked in C with the template itself."""
    import subprocess
    from codegen.pipeline import STRICT_FLAGS
    from codegen.render import fragment
    src = tmp_path / "special.c"
    src.write_text("#define CASADI_PREFIX(ID) t_ ## ID\n" + fragment("mathf.c.in") + """
#include <math.h>
#include <stdio.h>
int main(void) {
  int bad = 0;
  float inf = (float)INFINITY, nan = (float)NAN;
  bad |= (!isnan(t_mathf_sin(nan)));
  bad |= (!isnan(t_mathf_sin(inf)));
  bad |= (!isnan(t_mathf_cos(-inf)));
  bad |= (!isnan(t_mathf_sin(16777216.0f)));
  bad |= (!isnan(t_mathf_cos(-3.0e38f)));
  bad |= (!(fabsf(t_mathf_sin(16777215.0f)) <= 1.0f));
  bad |= (t_mathf_exp(-inf) != 0.0f);
  bad |= (t_mathf_exp(inf) != inf);
  bad |= (!isnan(t_mathf_exp(nan)));
  bad |= (t_mathf_exp(88.72283935546875f) != (float)exp(88.72283935546875));
  bad |= (t_mathf_exp(nextafterf(88.72283935546875f, 100.0f)) != inf);
  bad |= (t_mathf_exp(-104.0f) != 0.0f);
  bad |= (!(t_mathf_exp(-103.0f) > 0.0f));
  bad |= (t_mathf_expm1(-inf) != -1.0f);
  bad |= (t_mathf_expm1(inf) != inf);
  bad |= (!isnan(t_mathf_expm1(nan)));
  bad |= (t_mathf_expm1(1e-30f) != 1e-30f);
  bad |= (t_mathf_sin(-1e-30f) != -1e-30f);
  bad |= (t_mathf_cos(0.0f) != 1.0f);
  printf("%d\\n", bad);
  return bad;
}
""")
    subprocess.run(["gcc", *STRICT_FLAGS, "-O2", str(src), "-o", str(tmp_path / "special"), "-lm"], check=True)
    assert subprocess.run([str(tmp_path / "special")], check=False).returncode == 0


def test_float_objects_call_no_libm_sin_cos_exp(committed_module_dir):
    """The float kernels compute sinf, cosf, expf, expm1f themselves; the manifest's libm names
    only what is left (fabsf, fmaxf), the double module still calls libm's."""
    import json
    f32 = json.loads((committed_module_dir.parent / "dnismco_f32" / "manifest.json").read_text())
    f64 = json.loads((committed_module_dir.parent / "dnismco" / "manifest.json").read_text())
    assert not {"sinf", "cosf", "expf", "expm1f"} & set(f32["libm"])
    assert {"sin", "cos", "exp"} <= set(f64["libm"])


def test_sincos_is_sin_and_cos_bit_for_bit(tmp_path):
    """casadi_mathf_sincos (one reduction for both, codegen.precision.fuse_sincos) returns the
    bits of casadi_mathf_sin and writes those of casadi_mathf_cos: every 251st float bit pattern
    (NaNs, infinities, zeros, subnormals and the reduction's range included) and the edges of
    its branches."""
    import subprocess
    from codegen.pipeline import STRICT_FLAGS
    from codegen.render import fragment
    src = tmp_path / "sincos.c"
    src.write_text("#define CASADI_PREFIX(ID) t_ ## ID\n#include <string.h>\n" + fragment("mathf.c.in") + """
#include <stdio.h>
static int same(float a, float b) { uint32_t x, y; memcpy(&x, &a, 4); memcpy(&y, &b, 4); return x == y; }
static int check(float x) { float c, s = t_mathf_sincos(x, &c); return !same(s, t_mathf_sin(x)) || !same(c, t_mathf_cos(x)); }
int main(void) {
  static const float edges[] = {0.0f, -0.0f, 2.44140625e-04f, -2.44140625e-04f, 0.785398f, -0.785398f,
                                0.7853982f, 16777215.0f, 16777216.0f, -16777216.0f, 1.0e-45f, 3.4e38f};
  uint64_t u;
  unsigned k, bad = 0, count = 0;
  for (k = 0; k < sizeof edges / sizeof edges[0]; ++k) bad += (unsigned)check(edges[k]);
  for (u = 0; u <= 0xFFFFFFFFu; u += 251) {
    uint32_t w = (uint32_t)u;
    float x;
    memcpy(&x, &w, 4);
    bad += (unsigned)check(x);
    ++count;
  }
  printf("%u %u\\n", bad, count);
  return bad != 0;
}
""")
    subprocess.run(["gcc", *STRICT_FLAGS, "-O2", str(src), "-o", str(tmp_path / "sincos")], check=True)
    run = subprocess.run([str(tmp_path / "sincos")], capture_output=True, text=True, check=False)
    bad, count = map(int, run.stdout.split())
    assert run.returncode == 0 and bad == 0 and count > 17_000_000, run.stdout


@pytest.mark.parametrize("between, fused", [
    ("a7=(a1*a1)", True),                 # other work: the same value
    ("a2=arg[1][0]", True),               # the argument read again (reread_inputs): the same entry
    ("a2=(a2*a1)", False),                # the argument's local assigned another value
    ("for (i=0; i<2; ++i) a9+=a1", False),  # not straight-line code: forgotten
])
@pytest.mark.parametrize("first", ["sin", "cos"])
def test_sin_and_cos_of_one_value_become_one_call(between, fused, first):
    from codegen.precision import fuse_sincos
    second = "cos" if first == "sin" else "sin"
    text = "".join(f"  {s};\n" for s in ["a2=arg[1][0]", f"a5=casadi_mathf_{first}(a2)", between,
                                         f"a6=casadi_mathf_{second}(a2)", "res[0][0]=(a5+a6)"])
    out = fuse_sincos(text)
    assert (out.count("casadi_mathf_sincos(") == 1) is fused
    if fused:
        call = "a5=casadi_mathf_sincos(a2, &fjrm_sc0)" if first == "sin" else "fjrm_sc0=casadi_mathf_sincos(a2, &a5)"
        assert f"  casadi_real fjrm_sc0;\n  {call};\n" in out and "  a6=fjrm_sc0;\n" in out
    else:
        assert out == text
