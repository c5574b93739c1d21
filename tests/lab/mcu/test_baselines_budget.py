"""The PID and LQR baselines' float32 ticks (cext/include/pfc_base.h) in ``prunefc mcu-budget``:
bit for bit on the MCU, the host build of their shim and the cext kernels the firmware flies;
a worst-path bound at least every observed tick; reported as not built on the FPU-less F103.
Deterministic counts, so they are asserted (no speed assertions)."""
from __future__ import annotations

import pytest
from support.mcu import budget, require_mcu_tools

pytestmark = pytest.mark.mcu
#: the F405 in the default set; the H743 (the same C, another core's cycle table) under -m slow
FPU_TARGETS = ["stm32f405", pytest.param("stm32h743", marks=pytest.mark.slow)]
KINDS = ("pid", "lqr")


@pytest.fixture(scope="module", params=FPU_TARGETS)
def fpu_budget(request):
    require_mcu_tools()
    return budget(request.param)


def test_baseline_keys_present(fpu_budget):
    r = fpu_budget
    assert r["baselines_included"] and r["baselines_note"] == ""
    for kind in KINDS:
        for key in ("cycles_typical", "cycles_worst", "cycles_max_observed", "budget_fraction_worst",
                    "bit_exact_vectors", "bit_exact_mismatches", "leaf_worst", "tick_function"):
            assert f"{kind}_{key}" in r, f"{kind}_{key}"
        assert r[f"{kind}_tick_function"] == f"pfc_{kind}_tick"


@pytest.mark.parametrize("kind", KINDS)
def test_baseline_host_mcu_and_cext_bit_identical(fpu_budget, kind):
    """Every vector: the MCU's output words and state those of the lab's host build, and its
    output words those of cext._kernels.PidKernel / LqrKernel (what FlightCore flies)."""
    r = fpu_budget
    entries = {name: r[f"bit_exact_{kind}_{name}"] for name in ("random", "trace", "plant_trace", "extremes")}
    assert entries["random"]["vectors"] >= 10_000
    assert entries["trace"]["vectors"] >= 1_000
    assert entries["extremes"]["vectors"] >= 30 * 10
    plant = entries["plant_trace"]
    assert plant["vectors"] >= 1_000 or "skipped" in plant
    for name, e in entries.items():
        assert e["mismatches"] == 0, (name, e)
        if "skipped" not in e:
            assert e["host_mismatches"] == 0 and e["cext_mismatches"] == 0, (name, e)
    assert r[f"{kind}_bit_exact_mismatches"] == 0
    assert r[f"{kind}_bit_exact_vectors"] == sum(e["vectors"] for e in entries.values())
    # counted into the budget's totals
    assert r["bit_exact_mismatches"] == 0
    assert r["bit_exact_vectors"] >= r[f"{kind}_bit_exact_vectors"] + r["bit_exact_random"]["vectors"]


@pytest.mark.parametrize("kind", KINDS)
def test_baseline_worst_bound_covers_every_observed_tick(fpu_budget, kind):
    r = fpu_budget
    typical, worst = r[f"{kind}_cycles_typical"], r[f"{kind}_cycles_worst"]
    assert 0 < typical <= r[f"{kind}_cycles_max_observed"] <= worst
    for key in ("cycles_closed_loop_max", "cycles_extremes_max"):
        assert r[f"{kind}_{key}"] <= worst
    assert r[f"{kind}_budget_fraction_worst"] == worst / r["budget_cycles"]
    leaves = r[f"{kind}_leaf_worst"]
    assert set(leaves) == {"pfc_atan2f", "pfc_asinf", "pfc_sincosf", "pfc_wrap_pi", "pfc_alloc_saturate"}
    assert set(leaves["pfc_alloc_saturate"]["per_branch"]) >= {"none", "thrust_high", "thrust_low",
                                                               "roll_pitch", "yaw"}
    # the bound prices the leaves: never below the worst saturation stage plus the tick's share
    assert worst >= leaves["pfc_alloc_saturate"]["worst"]
    print(f"{r['target']} {kind}: typical {typical} cycles ({100 * r[f'{kind}_budget_fraction']:.2f} %), "
          f"worst {worst} ({100 * r[f'{kind}_budget_fraction_worst']:.2f} %), ADRC worst {r['controller_cycles_worst']}")


@pytest.mark.parametrize("kind", KINDS)
def test_baseline_tick_stays_in_the_kernels_in_hardware_float(fpu_budget, kind):
    """No call outside the kernels (no libc, no libm), no double, no software float, every
    instruction classified, and the sample covers (nearly) every instruction of the tick."""
    r = fpu_budget
    assert r[f"{kind}_symbol_problems"] == []
    assert r[f"{kind}_compiler_warnings"] == []
    assert r[f"{kind}_called_outside_kernels"] == []
    assert not [f for f in r[f"{kind}_functions_called"] if f.startswith("__")]
    assert "fp_double" not in r[f"{kind}_instruction_classes"]
    assert r[f"{kind}_unknown_mnemonics"] == {}
    assert r[f"{kind}_coverage_fraction"] >= 0.95, r[f"{kind}_coverage_uncovered"]
    assert 1_000 < r[f"{kind}_flash_bytes"] < 64_000 and r[f"{kind}_state_bytes"] > 0


def test_baselines_not_built_on_the_fpu_less_target():
    """The F103 flies the fixed build; the baselines exist in float32 only: reported, not measured."""
    require_mcu_tools()
    from lab.mcu.baselines import NOT_BUILT, measure_baselines
    r = measure_baselines("stm32f103")
    assert r["baselines_included"] is False and r["baselines_note"] == NOT_BUILT
    assert r["pid_cycles_worst"] is None and r["lqr_cycles_typical"] is None


def test_cli_text_has_a_line_per_baseline():
    require_mcu_tools()
    from lab.mcu.cli import _table
    r = budget("stm32f405")
    text = _table(r)
    assert "baseline PID (pfc_pid_tick" in text and "baseline LQR (pfc_lqr_tick" in text
    f103 = {**r, "pid_cycles_worst": None, "lqr_cycles_worst": None, "baselines_note": "not built (x)"}
    assert "baseline PID: not built (x)" in _table(f103)
