"""The generated module on the target, in the unicorn emulator (issue 23 item 3): the Cortex-M4F
float image matches the host float build bit for bit over 1,000 seeded steps and meets the
step-time goal under the stated cycle model, the aarch64 double image matches the host double
build within the bound its different libm allows, and the stack's high-water mark stays under
the header's bound (skipped, with the reason, without zig, unicorn or pyelftools)."""

from __future__ import annotations

from pathlib import Path

import pytest

from codegen.c_header import header_stack_bytes
from codegen.cross import TARGETS, zig_command
from codegen.emulate import CORTEX_M4_CYCLES, thumb_costs

needs_emulator = pytest.mark.skipif(
    zig_command() is None or any(__import__("importlib").util.find_spec(m) is None for m in ("unicorn", "elftools")),
    reason="zig cc, unicorn or pyelftools not installed (pip install 'fjrm-cg[cross]')")

#: Steps compared per image: issue 23's 1,000.
STEPS = 1000
#: The goal of issue 23: the 2-link float step at most 40 us at 168 MHz under the cycle model.
GOAL_US, MHZ = 40.0, 168.0
#: Issue 35's goal for the committed runtime float module's step on the M4F, zero wait states [us].
STEP_GOAL_US = 25.0
#: The aarch64 double image links musl's libm, the host glibc's: sin, cos, exp, expm1 differ in
#: the last bit at some arguments (prepare differs by 1 ulp, the first step at the 501st), and
#: the 1e-4 s differentiators amplify that; measured 2.0e-12 normwise over 1,000 steps (6.2e-12 in
#: the compiled-reference form).
LIBM_REL = 1e-10
#: The seeded runs start inside the operating region and move the positions at the measured
#: velocities for 50 samples; a few steps leave it (the guard, 10 of 1,000): most must compute.
NONZERO_SHARE = 0.05
#: The baked runs: the module's own constants (the points' parameters are not used), 10 steps
#: from each of 20 points; with Ts = 1e-4 s and the default gains, 17 of the 200 steps leave
#: the operating region (measured; the guard's status on both).
BAKED_STEPS, BAKED_NONZERO_SHARE = 200, 0.15
#: Instructions skipped in an IT block: counted by the block count (they take their cycle on
#: the M4), not by unicorn's per-instruction hook; measured 1.1% of a step.
IT_SKIPPED = 0.02


def _halfwords(*hws: int) -> bytes:
    return b"".join(h.to_bytes(2, "little") for h in hws)


def test_thumb_cycle_model_classifies_instructions():
    """Hand-encoded Thumb-2 instructions (ARMv7-M ARM encodings) and their cycles in the model."""
    c = CORTEX_M4_CYCLES
    cases = [
        (_halfwords(0xB5F0), 1 + 5),                         # push {r4-r7, lr}
        (_halfwords(0x6808), c["load_store"]),               # ldr r0, [r1]
        (_halfwords(0x1840), c["default"]),                  # adds r0, r0, r1
        (_halfwords(0xEE20, 0x0A01), c["default"]),          # vmul.f32 s0, s0, s2
        (_halfwords(0xEE00, 0x0A01), c["fp_mac"]),           # vmla.f32 s0, s0, s2
        (_halfwords(0xEE80, 0x0A01), c["fp_divide_sqrt"]),   # vdiv.f32 s0, s0, s2
        (_halfwords(0xEEB1, 0x0AC0), c["fp_divide_sqrt"]),   # vsqrt.f32 s0, s0
        (_halfwords(0xED91, 0x0A00), c["load_store"]),       # vldr s0, [r1]
        (_halfwords(0xED2D, 0x8B04), 1 + 4),                 # vpush {d8, d9}
        (_halfwords(0xFBB0, 0xF0F1), c["divide"]),           # udiv r0, r0, r1
        (_halfwords(0xE8BD, 0x80F0), 1 + 5),                 # pop.w {r4-r7, pc}
    ]
    for code, cycles in cases:
        assert thumb_costs(code) == (1, cycles), (code.hex(), thumb_costs(code))


@pytest.fixture(scope="module")
def m4f_float(shipped_dnismco, section4, tmp_path_factory):
    """The committed modules' form (the reference at run time) on the Cortex-M4F."""
    from fjrm_cg.studies.target_emulation import emulated_run
    return emulated_run(shipped_dnismco, section4, TARGETS["cortex-m4f"], "float", tmp_path_factory.mktemp("m4f"),
                        steps=STEPS, by_function=True)


@pytest.mark.slow
@needs_emulator
def test_m4f_float_matches_the_host_float_build_bit_for_bit(m4f_float):
    r = m4f_float
    print(r)
    assert r.steps == STEPS and r.statuses_equal and r.nonzero_steps <= NONZERO_SHARE * STEPS
    assert r.max_ulp == 0 and r.max_ulp_setup == 0 and r.first_difference == -1


@pytest.mark.slow
@needs_emulator
def test_the_step_by_function_sums_to_the_step(m4f_float):
    """The profile by the image's functions (bench_profile's): every instruction of a computed
    step is some function's, and every cycle but the return's branch."""
    r = m4f_float
    names = [name for name, _, _ in r.by_function]
    assert any("_kernels" in name for name in names) and any(name.endswith("_step_prepared") for name in names)
    assert "?" not in names          # every block lies in a function of the image
    assert sum(i for _, i, _ in r.by_function) == pytest.approx(r.instructions[0], rel=1e-12)
    assert sum(c for _, _, c in r.by_function) == pytest.approx(r.cycles[0] - CORTEX_M4_CYCLES["taken_branch"],
                                                                rel=1e-12)


@pytest.mark.slow
@needs_emulator
def test_m4f_float_step_meets_the_goal_and_its_stack_bound(m4f_float):
    r = m4f_float
    assert r.instructions[0] > 0 and r.cycles[0] >= r.instructions[0]
    assert r.microseconds(MHZ) <= GOAL_US, r
    assert 0 < r.stack <= r.stack_bound, r


@pytest.mark.slow
@needs_emulator
@pytest.mark.parametrize("target, real", [("cortex-m4f", "float"), ("aarch64-linux-musl", "double")])
def test_baked_module_runs_on_the_target_as_on_the_host(shipped_dnismco, section4, tmp_path, target, real):
    """A baked module (init and step, no parameters) in the emulator: the same statuses, the
    float image bit for bit, the double image within its libm bound."""
    from fjrm_cg.studies.target_emulation import emulated_run
    r = emulated_run(shipped_dnismco, section4, TARGETS[target], real, tmp_path, steps=BAKED_STEPS, baked=True,
                     count=False)
    assert r.steps == BAKED_STEPS and r.statuses_equal and r.nonzero_steps <= BAKED_NONZERO_SHARE * BAKED_STEPS, r
    assert (r.max_ulp == 0 and r.max_ulp_setup == 0) if real == "float" else r.max_rel <= LIBM_REL, r
    assert r.prepare_instructions == 0 and 0 < r.stack <= r.stack_bound, r


@pytest.mark.parametrize("folder", ["dnismco", "dnismco_baked", "dnismco_f32", "dnismco_f32_baked"])
def test_committed_manifests_record_the_emulated_step(folder):
    """Each committed module's manifest has the emulated cost per step on the targets the
    emulator runs (``codegen --check`` in CI regenerates and compares it): the Cortex-M4F for
    the float modules, with model cycles under the issue's 40 us at 168 MHz, and aarch64."""
    from codegen.writer import read_manifest
    from fjrm_cg.studies.cmodule import generated_root
    m = read_manifest(generated_root() / folder)
    px = m["prefix"]
    header = (generated_root() / folder / f"{px}.h").read_text()
    expected = {"aarch64-linux-musl"} | ({"cortex-m4f"} if m["real"] == "float" else set())
    emulated = {name for name, t in m["targets"].items() if "emulated" in t}
    assert emulated == expected, emulated
    for name in emulated:
        e = m["targets"][name]["emulated"]
        assert e["steps"] > 0 and 0 < e["instructions_per_step"]["mean"] <= e["instructions_per_step"]["max"]
        assert ("prepare_instructions" in e) != m["baked"]
        bound = header_stack_bytes(header, px)
        assert 0 < e["stack_high_water"] <= bound, (e, bound)
        # what a step calls out to: on the M4F nothing (own math, VSQRT, no helper)
        assert isinstance(e["library_calls_per_step"], dict)
        if name == "cortex-m4f":
            assert e["cycles_per_step"]["mean"] / MHZ <= GOAL_US, e
            assert e["library_calls_per_step"] == {}, e
            if not m["baked"]:
                assert e["cycles_per_step"]["mean"] / MHZ <= STEP_GOAL_US, e


@pytest.mark.slow
@needs_emulator
@pytest.mark.parametrize("controller, roots", [("fsf", True), ("dnismco", False)])
def test_panda_float_step_has_no_sqrtf_call_on_the_m4f_and_matches_the_host(controller, roots, tmp_path):
    """The Panda's float step calls no library function on the M4F and matches the host bit for
    bit: the state feedback's kernels take square roots (its resonances sqrt(K (1/Jm + 1/M_ii))),
    VSQRT.F32 there, no sqrtf call, equal to the host's glibc sqrtf (issue 35 item 2); DNISMCO's
    take none since (45) solves by the unrolled L^T D L (issue 35 item 3)."""
    from fjrm_cg import build_controller
    from fjrm_cg.io.scenario_file import read_scenario
    from fjrm_cg.studies.cmodule import SHIPPED_REFERENCE
    from fjrm_cg.studies.target_emulation import emulated_run
    sc = read_scenario(Path(__file__).resolve().parents[2] / "examples" / "panda.toml")
    r = emulated_run(build_controller(controller, sc, reference=SHIPPED_REFERENCE), sc, TARGETS["cortex-m4f"], "float",
                     tmp_path, points=2, steps=10)
    assert r.statuses_equal and r.max_ulp == 0 and r.max_ulp_setup == 0, r
    assert r.nonzero_steps < r.steps and dict(r.calls_per_step) == {}, r
    (kernels,) = (tmp_path / "cortex-m4f-float-own").glob("*_kernels.c")
    assert ("sqrtf(" in kernels.read_text()) is roots


@pytest.mark.slow
@needs_emulator
def test_aarch64_double_matches_the_host_double_build_within_the_libm_bound(shipped_dnismco, section4, tmp_path):
    from fjrm_cg.studies.target_emulation import emulated_run
    r = emulated_run(shipped_dnismco, section4, TARGETS["aarch64-linux-musl"], "double", tmp_path, steps=STEPS, count=False)
    print(r)
    assert r.steps == STEPS and r.statuses_equal and r.nonzero_steps <= NONZERO_SHARE * STEPS
    assert r.max_ulp_setup <= 1 and r.max_rel <= LIBM_REL, r
    assert 0 < r.stack <= r.stack_bound, r


@pytest.mark.slow
@needs_emulator
def test_block_count_is_the_instruction_count_with_it_skips(dnismco, section4, tmp_path):
    """The per-block count (fast) against unicorn's per-instruction hook on one step."""
    import numpy as np
    import unicorn
    from codegen.emulate import EmulatedModule, Emulator
    from codegen.writer import read_manifest
    from fjrm_cg.studies.target_emulation import firmware
    src, elf = firmware(dnismco, section4, TARGETS["cortex-m4f"], "float", tmp_path)
    em = Emulator(elf, "cortex-m4f", count=True)
    hooked = [0]
    em.uc.hook_add(unicorn.UC_HOOK_CODE, lambda uc, address, size, user: hooked.__setitem__(0, hooked[0] + 1))
    from fjrm_cg.studies.crosscheck import random_points
    mod = EmulatedModule(em, read_manifest(src))
    t0, y, xs, p = random_points(dnismco, section4, 1, seed=1)[0]
    p, y = p.astype(np.float32), y.astype(np.float32)
    prep = np.zeros(mod.nprep, np.float32)
    assert mod.prepare_raw(p, prep)[0] == 0
    hooked[0] = 0
    status, cost = mod.step_prepared_raw(t0, y, xs.astype(np.float32), prep, np.zeros(mod.nu, np.float32))
    assert status == 0
    assert hooked[0] <= cost.instructions <= hooked[0] * (1 + IT_SKIPPED), (hooked[0], cost)


@pytest.mark.parametrize("mhz, fits", [(168.0, True), (20.0, False)])
def test_codegen_states_the_step_time_against_the_sample_time(mhz, fits):
    """codegen's console line from a manifest's emulated cycles: the time at the clock, and
    whether it fits in Ts (the committed float module: 3,791 model cycles, 22.6 us at 168 MHz,
    so 190 us at 20 MHz does not fit Ts = 100 us)."""
    from codegen.writer import read_manifest
    from fjrm_cg.cli.codegen import _step_budget
    from fjrm_cg.studies.cmodule import generated_root
    m = read_manifest(generated_root() / "dnismco_f32")
    line = next(text for text in _step_budget(m, mhz, 1e-4) if "cortex-m4f" in text)
    us = m["targets"]["cortex-m4f"]["emulated"]["cycles_per_step"]["mean"] / mhz
    assert f"{us:.1f} us at {mhz:g} MHz" in line and (("fits Ts = 100 us" in line) is fits), line


def test_codegen_says_plainly_which_targets_have_no_step_time():
    """Issue 35: the Cortex-M7 (built, not emulated) and the Linux targets get a line that says
    why there is no time, never silence."""
    from codegen.writer import read_manifest
    from fjrm_cg.cli.codegen import _step_budget
    from fjrm_cg.studies.cmodule import generated_root
    m = read_manifest(generated_root() / "dnismco_f32")
    lines = {line.split(":")[0].strip(): line for line in _step_budget(m, 168.0, 1e-4)}
    assert set(lines) == set(m["targets"])
    assert "no timing model: its dual issue" in lines["cortex-m7"]
    assert "no step time: no cycle model" in lines["aarch64-linux-musl"] and "instructions per step" in lines["aarch64-linux-musl"]
    assert "us at 168 MHz" in lines["cortex-m4f"]


def test_the_flash_models_stall_only_on_branches_to_lines_not_at_hand():
    """codegen.emulate's flash models (issue 35): a line reached in sequence is prefetched; a
    branch to a line not in the flash's buffer stalls with ART off, one not in ART's cache with
    it on; ART's cache holds ART_CACHE_LINES lines."""
    from collections import OrderedDict
    from types import SimpleNamespace
    from codegen.emulate import ART_CACHE_LINES, FLASH_LINE_BYTES, FLASH_WAIT_STATES, Emulator
    emu = SimpleNamespace(_flash=[0, 0, -1], _art=OrderedDict())
    fetch = lambda addr, size, branched: Emulator._fetch_lines(emu, addr, size, branched)   # noqa: E731
    L, W = FLASH_LINE_BYTES, FLASH_WAIT_STATES
    fetch(0, 4 * L, True)                      # a cold start: its first line stalls, the next three are prefetched
    assert emu._flash[:2] == [W, W]
    fetch(4 * L, 2 * L, False)                 # straight on: free
    assert emu._flash[:2] == [W, W]
    fetch(L + 4, 8, True)                      # a branch back into a cached line: ART on free, off a stall
    assert emu._flash[:2] == [2 * W, W]
    fetch(L + 12, 2, True)                     # a branch within the line in the buffer: free for both
    assert emu._flash[:2] == [2 * W, W]
    for k in range(ART_CACHE_LINES + 1):       # evict line 0 from the cache
        fetch((100 + k) * L, 2, True)
    before = list(emu._flash[:2])
    fetch(0, 2, True)
    assert emu._flash[0] - before[0] == W and emu._flash[1] - before[1] == W


@pytest.mark.parametrize("folder", ["dnismco_f32", "dnismco_f32_baked"])
def test_the_committed_float_modules_state_their_flash_variants(folder):
    from codegen.writer import read_manifest
    from fjrm_cg.studies.cmodule import generated_root
    e = read_manifest(generated_root() / folder)["targets"]["cortex-m4f"]["emulated"]
    zero, flash = e["cycles_per_step"]["mean"], e["cycles_per_step_flash"]
    assert zero <= flash["art_on"] <= flash["art_off"] and "data reads from flash not modelled" in flash["model"]
