"""The generated modules (double and float) compile with the strict flags for the cross targets
of issue 10, and their sizes are read from the objects (skipped, with the reason, without zig)."""

from __future__ import annotations

import pytest

from codegen.cross import TARGETS, cross_compile, elf_sizes, stack_frames, zig_command
from codegen.pipeline import CodegenError

ZIG = zig_command()
needs_zig = pytest.mark.skipif(ZIG is None, reason="zig cc not installed (pip install 'fjrm-cg[cross]')")


@pytest.fixture(scope="session")
def fresh_modules(dnismco, section4, tmp_path_factory):
    from fjrm_cg.studies.cmodule import generate_controller_module
    root = tmp_path_factory.mktemp("cross")
    return {real: generate_controller_module(dnismco, section4, root / real, real=real) for real in ("double", "float")}


@pytest.mark.slow
@needs_zig
@pytest.mark.parametrize("real", ["double", "float"])
@pytest.mark.parametrize("target", list(TARGETS))
def test_module_cross_compiles_with_strict_flags(fresh_modules, real, target):
    src = fresh_modules[real]
    px = "fjrm_dnismco" + ("_f32" if real == "float" else "")
    build = cross_compile([src / f"{px}.c", src / f"{px}_kernels.c"], TARGETS[target])
    assert build.text > 5_000 and build.bss == 0 and build.data == 0     # all constants are const
    assert build.worst_frame[0].startswith(px) and 0 < build.worst_frame[1] < 4096


#: The FPU each Cortex-M target must report (Tag_FP_arch): 6 VFPv4-D16 (M4F's FPv4-SP-D16), 8
#: the ARMv8 FPU (M7's FPv5-D16).
FP_ARCH = {"cortex-m4f": 6, "cortex-m7": 8}


@pytest.mark.slow
@needs_zig
@pytest.mark.parametrize("target", list(FP_ARCH))
@pytest.mark.parametrize("real", ["double", "float"])
def test_cortex_m_objects_use_the_fpu_their_flags_name(fresh_modules, real, target):
    """issue 23: the "Cortex-M4F" target had no FPU (zig's plain cortex_m4), and its objects,
    tagged for the VFP registers, made 1,132 soft-float calls.  Now the build attributes name
    the FPU and the hard-float ABI, and no single-precision helper remains; a double module
    on the M4F calls the double helpers (its FPU is single precision: docs/deployment.md)."""
    src = fresh_modules[real]
    px = "fjrm_dnismco" + ("_f32" if real == "float" else "")
    build = cross_compile([src / f"{px}.c", src / f"{px}_kernels.c"], TARGETS[target])
    assert build.float_abi == "hard" and build.fp_arch == FP_ARCH[target], build
    single = [c for c in build.soft_float_calls if c.startswith(("__aeabi_f", "__aeabi_i2f", "__aeabi_ui2f"))]
    assert single == [], single
    double = [c for c in build.soft_float_calls if c.startswith(("__aeabi_d", "__aeabi_i2d", "__aeabi_ui2d"))]
    assert bool(double) == (real == "double" and target == "cortex-m4f"), build.soft_float_calls


@needs_zig
@pytest.mark.parametrize("target", ["cortex-m7", "arm-linux-musleabihf"])
def test_a_double_module_calls_no_helper_where_the_fpu_has_double(fresh_modules, target):
    """issue 35 item 6: the prepared block's tag converted a 64-bit integer to double, one
    __aeabi_ul2d call per step on the M7 and armhf, which the manifests' filter missed; the tag
    is converted 32 bits at a time now, and the filter names every float helper."""
    src = fresh_modules["double"]
    build = cross_compile([src / "fjrm_dnismco.c", src / "fjrm_dnismco_kernels.c"], TARGETS[target])
    assert build.soft_float_calls == (), build.soft_float_calls


@pytest.mark.parametrize("name, soft", [
    ("__aeabi_ul2d", True), ("__aeabi_dadd", True), ("__aeabi_f2iz", True), ("__aeabi_cdcmple", True),
    ("__aeabi_i2f", True), ("__floatundidf", True), ("__adddf3", True), ("__eqsf2", True), ("__fixdfdi", True),
    ("__aeabi_idiv", False), ("__aeabi_uldivmod", False), ("__aeabi_lmul", False), ("__aeabi_memcpy", False),
    ("__aeabi_llsl", False), ("memcpy", False), ("sinf", False)])
def test_the_soft_float_filter_names_float_helpers_only(name, soft):
    from codegen.cross import is_soft_float_helper
    assert is_soft_float_helper(name) is soft


@needs_zig
def test_cross_compile_reports_the_compilers_refusal(tmp_path):
    bad = tmp_path / "bad.c"
    bad.write_text("int f(int x) { int unused; return x; }\n")     # -Wunused-variable, an error with -Werror
    with pytest.raises(CodegenError, match="cortex-m4f"):
        cross_compile([bad], TARGETS["cortex-m4f"])


def test_elf_sizes_refuses_a_non_elf_file(tmp_path):
    p = tmp_path / "x.o"
    p.write_bytes(b"not an object")
    with pytest.raises(CodegenError, match="not an ELF"):
        elf_sizes(p)


def test_committed_manifests_record_every_target(committed_module_dir):
    import json
    for variant in ("dnismco", "dnismco_baked", "dnismco_f32", "dnismco_f32_baked"):
        m = json.loads((committed_module_dir.parent / variant / "manifest.json").read_text())
        assert set(m["targets"]) == set(TARGETS), variant
        assert m["libm"] and all(name.endswith("f") for name in m["libm"]) == (m["real"] == "float")


@pytest.mark.slow
@pytest.mark.parametrize("real", ["double", "float"])
@pytest.mark.parametrize("baked", [False, True], ids=["runtime", "baked"])
def test_header_stack_bound_covers_the_frames_gcc_reports(dnismco, section4, tmp_path, real, baked):
    """FJRM_..._STACK_BYTES >= the deepest API call chain, from gcc's -fstack-usage frames."""
    import subprocess
    from codegen.c_header import header_stack_bytes
    from codegen.spec import MODULE_FLAGS
    from fjrm_cg.studies.cmodule import generate_controller_module
    px = "fjrm_dnismco" + ("_f32" if real == "float" else "")
    src = generate_controller_module(dnismco, section4, tmp_path / "m", baked=baked, real=real)
    frames = {}
    for name in (f"{px}.c", f"{px}_kernels.c"):
        subprocess.run(["gcc", *MODULE_FLAGS, "-fstack-usage", "-c", name, "-o", name.replace(".c", ".o")], cwd=src,
                       check=True)
        frames.update(stack_frames(src / name.replace(".c", ".su")))
    kernel = lambda k: frames.get(f"{px}_k_{k}", 0) + max(   # noqa: E731  (the exported kernel calls casadi_fN)
        (v for f, v in frames.items() if f.startswith(f"{px}_kernels_f") or f.startswith("casadi_f")), default=0)
    check = frames.get("params_ok", 0) + kernel("pcheck")
    chains = [frames.get(f"{px}_init", 0) + max(kernel("init"), check)]
    if baked:
        chains.append(frames[f"{px}_step"] + kernel("stepp"))
    else:
        prepare = frames[f"{px}_prepare"] + max(check, kernel("prepare"))
        chains.append(frames[f"{px}_step"] + max(prepare, frames[f"{px}_step_prepared"] + kernel("stepp")))
    header = (src / f"{px}.h").read_text()
    bound = header_stack_bytes(header, px)
    print(f"{px} baked={baked}: bound {bound} B, deepest chain gcc reports {max(chains)} B")
    assert bound >= max(chains), (bound, max(chains), frames)
