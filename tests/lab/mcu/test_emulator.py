"""The timing harness checked on code whose cost is known by hand, independent of cext."""
from __future__ import annotations

import struct
import textwrap

import numpy as np
import pytest
from support.mcu import require_mcu_tools

pytestmark = pytest.mark.mcu


@pytest.fixture(scope="module")
def f405():
    require_mcu_tools()
    from lab.mcu.build import cross_build, kernel_set
    from lab.mcu.emulator import Counter, Machine
    from lab.mcu.targets import load_target
    build = cross_build(load_target("stm32f405"), kernel_set("selftest"))
    return build, Machine(build, counting=True), Counter(build)


@pytest.fixture(scope="module")
def f103():
    require_mcu_tools()
    from lab.mcu.build import cross_build, kernel_set
    from lab.mcu.emulator import Counter, Machine
    from lab.mcu.targets import load_target
    build = cross_build(load_target("stm32f103"), kernel_set("selftest"))
    return build, Machine(build, counting=True), Counter(build)


def _probe(machine, counter, n):
    _, _, trace = machine.traced_call("cnt_probe", (n,))
    return counter.profile(trace, 0, entry="cnt_probe", count="cnt_probe")


@pytest.mark.parametrize("n", [1, 5, 17])
@pytest.mark.parametrize("which", ["f405", "f103"])
def test_loop_probe_matches_hand_count(which, n, request):
    """probe.S: push(1+2) movs(1) n x [adds(1) ldr(2) ldr-pipelined(1) cmp(1) bne] mov(1) pop(1+2+P)."""
    build, machine, counter = request.getfixturevalue(which)
    P = build.target.cycles["refill"]
    expected = 3 + 1 + 5 * n + (n - 1) * (1 + P) + 1 + 1 + (3 + P)
    prof = _probe(machine, counter, n)
    assert prof.instructions == 2 + 5 * n + 2
    assert prof.cycles == expected
    assert prof.classes == {"multiple": 2, "alu": 2 + 2 * n, "load": 2 * n, "branch": n}


def test_fp_probe_matches_m4f_table(f405):
    """One VADD, VMUL (1), VFMA (3), VDIV (14), VSQRT (14), VPUSH/VPOP {2} (1+2), VMOV (1), BX (1+P)."""
    build, machine, counter = f405
    _, _, trace = machine.traced_call("cnt_probe_fp", (), (3.0, 2.0))
    prof = counter.profile(trace, 0, entry="cnt_probe_fp", count="cnt_probe_fp")
    assert prof.cycles == 1 + 1 + 3 + 14 + 14 + 3 + 3 + 1 + 1 + build.target.cycles["refill"]
    s = machine.call_vfp("cnt_probe_fp", (), (3.0, 2.0))
    ref = np.float32(np.sqrt(np.float32((np.float32(5.0) + np.float32(6.0) * np.float32(2.0)) / np.float32(2.0))))
    assert s == pytest.approx(float(ref), rel=1e-7)


@pytest.mark.parametrize("mnemonic,operands,klass,cond,wpc", [
    ("vfma.f32", "s0, s1, s2", "fp_mac", False, False),
    ("vmovgt.f32", "s15, s14", "fp_alu", False, False),
    ("vsqrt.f32", "s0, s0", "fp_sqrt", False, False),
    ("bls.n", "8000100", "branch", True, False),
    ("bl", "8000100 <f>", "branch", False, True),
    ("bics.w", "r0, r1", "alu", False, False),
    ("muls", "r0, r1, r0", "mul", False, False),
    ("smlal", "r0, r1, r2, r3", "mac_long", False, False),
    ("pop", "{r4, pc}", "multiple", False, True),
    ("ldrls.w", "r0, [r3, r0, lsl #2]", "load", False, False),
    ("itte", "ls", "it", False, False),
    ("vmrs", "APSR_nzcv, fpscr", "fp_status", False, False),
    ("bxle", "lr", "branch", True, False),
    ("popne", "{r4, pc}", "multiple", True, True),
    ("movsgt", "r0, #1", "alu", False, False),
    ("vmls.f32", "s0, s1, s2", "fp_mac", False, False),
])
def test_classification(mnemonic, operands, klass, cond, wpc):
    from lab.mcu.isa import classify
    got = classify(mnemonic, operands)
    assert (got[0], got[2], got[3]) == (klass, cond, wpc)


def test_register_lists_counted():
    from lab.mcu.isa import _count_regs
    assert _count_regs("{r4, r5, r6, r7, lr}") == 5
    assert _count_regs("{r4-r7, lr}") == 5
    assert _count_regs("{d8-d9}") == 4
    assert _count_regs("{s16, s17, s18}") == 3


def test_selftest_kernel_host_and_mcu_bit_identical(f405):
    """The harness's own ADRC stand-in: 4000 random ticks, outputs and state bit for bit."""
    from lab.mcu.budget import bit_exact
    from lab.mcu.build import host_build, kernel_set
    from lab.mcu.emulator import Machine
    from lab.mcu.vectors import HostTick
    build = f405[0]
    rng = np.random.Generator(np.random.PCG64(7))
    vecs = [struct.pack("<8f", *rng.uniform(-5, 5, 8).astype(np.float32)) for _ in range(4000)]
    res = bit_exact(Machine(build), HostTick(host_build(kernel_set("selftest"))), vecs, reset_every=50)
    assert res["mismatches"] == 0


def test_symbol_check_catches_powf_double_and_soft_float(tmp_path):
    """A deliberately un-MCU-like kernel must be flagged (the check is not vacuous)."""
    require_mcu_tools()
    from lab.mcu.budget import symbol_check
    from lab.mcu.build import KernelSet, cross_build
    from lab.mcu.targets import load_target
    bad = tmp_path / "bad.c"
    bad.write_text(textwrap.dedent("""
        #include <math.h>
        #include <stdint.h>
        float bad_kernel(float x) { return powf(x, 0.3f) + x * 0.5; }
        uint32_t shim_info(uint32_t w) { return w; }
        void shim_init(void) {}
        void *shim_state(void) { return 0; }
        void shim_tick(const void *in, void *out) { *(float *)out = bad_kernel(*(const float *)in); }
    """))
    kset = KernelSet("bad-test", (bad,), None, (), "bad_kernel", "f")
    for target in ("stm32f405", "stm32h743"):
        report = symbol_check(cross_build(load_target(target), kset))
        text = " ".join(report.forbidden)
        assert "powf" in text
        if target == "stm32f405":
            assert "soft-float helper __aeabi_" in text      # x * 0.5 in double: software on an M4F
        else:
            assert report.double_insns                       # FPv5-D16 does it in hardware: .f64


@pytest.mark.parametrize("target", ["stm32f405", "stm32h743"])
def test_divider_overlap_probe(target):
    """VDIV then three ADDs then a VMOV reading the quotient: on the M4F the ADDs hide
    under the 14-cycle divide (1 + 13 wait + 1); on the blocking (M7) profile they add."""
    require_mcu_tools()
    from lab.mcu.build import cross_build, kernel_set
    from lab.mcu.emulator import Counter, Machine
    from lab.mcu.targets import load_target
    t = load_target(target)
    build = cross_build(t, kernel_set("selftest"))
    machine, counter = Machine(build, counting=True), Counter(build)
    _, r0, trace = machine.traced_call("cnt_probe_overlap", (5,), (6.0, 2.0))
    assert r0 == 8
    prof = counter.profile(trace, 0, entry="cnt_probe_overlap", count="cnt_probe_overlap")
    div, P = t.cycles["fp_div"], t.cycles["refill"]
    if t.cycles.get("fp_divsqrt_overlap"):
        assert prof.cycles == div + 1 + 1 + P
    else:
        assert prof.cycles == div + 3 + 1 + 1 + P


@pytest.mark.parametrize("target", ["stm32f405", "stm32f103"])
def test_load_store_rules_probe(target):
    """adds r1 / ldr [r1] (+1 AGU interlock) / ldr [r2] (dependent: not pipelined) /
    str (1) / ldr (2) / bx (1 + P)."""
    require_mcu_tools()
    from lab.mcu.build import cross_build, kernel_set
    from lab.mcu.emulator import SCRATCH, Counter, Machine
    from lab.mcu.targets import load_target
    t = load_target(target)
    build = cross_build(t, kernel_set("selftest"))
    machine, counter = Machine(build, counting=True), Counter(build)
    cell = SCRATCH + 0x2000
    machine.write(cell, struct.pack("<I", cell))
    _, r0, trace = machine.traced_call("cnt_probe_agu", (cell,))
    assert r0 == cell
    prof = counter.profile(trace, 0, entry="cnt_probe_agu", count="cnt_probe_agu")
    assert prof.cycles == 1 + 3 + 2 + 1 + 2 + 1 + t.cycles["refill"]


def test_fixed_point_standin_route_on_m3():
    """The FPU-less route end to end on the harness's Q16.16 stand-in: integer only (no
    soft-float helper, no FPU instruction), bit-identical host/MCU, and it fits the M3 at
    1 kHz.  (The cext fixed-point tick gets the same checks in test_mcu_budget.py.)"""
    require_mcu_tools()
    from lab.mcu.budget import measure
    r = measure("stm32f103", kernels="selftest_q", n_vectors=2000, trace_ticks=1000)
    assert r["symbol_problems"] == []
    assert not [f for f in r["functions_called"] if f.startswith("__aeabi_f") or f.startswith("__aeabi_d")]
    assert r["bit_exact_mismatches"] == 0 and r["bit_exact_vectors"] == 3000
    assert r["cycles_per_tick"] <= r["cycles_per_tick_worst"]
    assert r["budget_fraction_worst"] < 0.25
    assert "mul_long" in r["instruction_classes"]          # Q16.16 products are SMULL on the M3


def test_profiles_load_and_budgets():
    from lab.mcu.targets import load_target, target_names
    assert {"stm32f405", "stm32h743", "stm32f103"} <= set(target_names())
    f405 = load_target("stm32f405")
    assert (f405.clock_hz, f405.tick_hz, f405.budget_cycles, f405.has_fpu) == (168_000_000, 1000, 168_000, True)
    assert load_target("stm32f103").kernels == "fixed" and not load_target("stm32f103").has_fpu
    assert load_target("stm32h743").budget_cycles == 480_000


def test_malformed_profile_is_refused(tmp_path):
    from lab.mcu.targets import TargetError, load_target
    text = (load_target.__globals__["TARGET_DIR"] / "stm32f405.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("fp_sqrt = 14", ""))
    with pytest.raises(TargetError, match="fp_sqrt"):
        load_target(str(bad))
    with pytest.raises(TargetError, match="unknown target"):
        load_target("no-such-board")


def test_missing_toolchain_says_how_to_install(monkeypatch):
    from lab.mcu.build import ToolchainMissing, tool
    monkeypatch.setenv("PATH", "/nonexistent")
    with pytest.raises(ToolchainMissing, match="apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi"):
        tool("gcc")
