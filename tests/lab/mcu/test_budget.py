"""Timing budget of the real control tick (cext) on the MCU profiles: cycles, bit-exactness,
symbols, footprint.  Deterministic counts, so they are asserted."""
from __future__ import annotations

import json

import pytest
from support.mcu import budget, require_mcu_tools

pytestmark = pytest.mark.mcu
FPU_TARGETS = ["stm32f405", "stm32h743"]


@pytest.fixture(scope="module", params=FPU_TARGETS)
def fpu_budget(request):
    require_mcu_tools()
    return budget(request.param)


def test_f405_worst_path_within_5_percent():
    """The float32 tick's worst path <= 5% of the F405's 1 kHz budget (8,400 cycles): room for the rest of a flight controller."""
    require_mcu_tools()
    r = budget("stm32f405")
    assert r["budget_cycles"] == 168_000
    assert r["cycles_per_tick"] <= r["cycles_per_tick_max_observed"] <= r["cycles_per_tick_worst"]
    assert r["cycles_per_tick_worst"] <= r["cycles_per_tick_worst_composed"]
    print(f"F405 typical {r['cycles_per_tick']} cycles ({100 * r['budget_fraction']:.2f} %), "
          f"worst {r['cycles_per_tick_worst']} ({100 * r['budget_fraction_worst']:.2f} %)")
    assert r["cycles_per_tick_worst"] <= 8_400, (
        f"worst path {r['cycles_per_tick_worst']} cycles > 8400; hot spots: "
        + ", ".join(f"{k} {v['cycles']}" for k, v in list(r["per_kernel"].items())[1:6]))


def test_host_and_mcu_bit_identical(fpu_budget):
    r = fpu_budget
    assert r["bit_exact_random"]["vectors"] >= 10_000
    assert r["bit_exact_random"]["mismatches"] == 0
    assert r["bit_exact_trace"]["vectors"] >= 1_000
    assert r["bit_exact_trace"]["mismatches"] == 0
    plant = r["bit_exact_plant_trace"]          # the project's 6-DOF plant in the loop, when importable
    assert plant["mismatches"] == 0
    assert plant["vectors"] >= 1_000 or "skipped" in plant


def test_worst_path_sample_covers_the_tick(fpu_budget):
    """The sample behind the worst bound executes (nearly) every instruction of the tick's
    functions; what stays uncovered is listed (early exits: singular map, atan2(0, 0), clamps)."""
    assert fpu_budget["coverage_fraction"] >= 0.95, fpu_budget["coverage_uncovered"]


def test_no_powf_double_or_soft_float_on_fpu_targets(fpu_budget):
    r = fpu_budget
    assert r["symbol_problems"] == []
    assert r["compiler_warnings"] == []          # -Wdouble-promotion -Wfloat-conversion
    assert not [f for f in r["functions_called"] if f.startswith("__") or "pow" in f]
    assert r["called_outside_kernels"] == []
    assert "fp_double" not in r["instruction_classes"]
    assert r["instruction_classes"].get("fp_sqrt", 0) > 0      # sqrtf became VSQRT, not a call


def test_every_instruction_classified(fpu_budget):
    assert fpu_budget["unknown_mnemonics"] == {}


def test_per_kernel_accounting_adds_up(fpu_budget):
    """Self cycles of all functions inside the tick sum to the tick's cycles."""
    r = fpu_budget
    total = sum(k["self_cycles"] for k in r["per_kernel"].values())
    assert total == r["cycles_per_tick"] == r["per_kernel"]["pfc_tick"]["cycles"]


def test_worst_path_forces_every_fhan_and_saturation_branch(fpu_budget):
    leaves = fpu_budget["leaf_worst"]
    assert set(leaves["pfc_fhan"]["per_branch"]) == {"00", "01", "10", "11"}
    assert set(leaves["pfc_alloc_saturate"]["per_branch"]) >= {"none", "thrust_high", "thrust_low",
                                                               "roll_pitch", "yaw"}
    for name in ("pfc_fal_half", "pfc_fal_quarter"):
        assert set(leaves[name]["per_branch"]) == {"inside", "outside"}


def test_measured_stack_within_static_frames(fpu_budget):
    """Painted-stack depth >= the tick's own frame and <= the sum of all frames (-fstack-usage)."""
    r = fpu_budget
    su = r["stack_usage_static"]
    called = [f for f in r["functions_called"] if f != "shim_tick"]
    assert su["pfc_tick"] <= r["stack_bytes"] <= sum(su.get(f, 0) for f in called)


def test_footprint_reported(fpu_budget):
    r = fpu_budget
    assert 1_000 < r["flash_bytes"] < 64_000
    assert r["state_bytes"] > 0


def test_fixed_point_tick_fits_fpu_less_profile():
    """The Q-format tick on the Cortex-M3 profile at 1 kHz, with its budget fraction asserted.

    Bit-exactness here on 2,000 random vectors and a 1,000-tick trace (the emulated F103
    is the slowest target); the full 10,000 + 3,000 run is the slow test below."""
    _fixed_point_tick_fits_fpu_less_profile(n_vectors=2000, trace_ticks=1000)


@pytest.mark.slow
def test_fixed_point_tick_fits_fpu_less_profile_full_vector_set():
    _fixed_point_tick_fits_fpu_less_profile(n_vectors=10_000, trace_ticks=3000)


def _fixed_point_tick_fits_fpu_less_profile(n_vectors: int, trace_ticks: int) -> None:
    require_mcu_tools()
    from lab.mcu.build import kernel_set
    from lab.mcu.workloads import workload
    if not kernel_set("fixed").sources:
        pytest.skip("fixed-point kernels (cext/src/*_q.c, pfcq_tick) are not in the tree yet")
    try:
        workload("fixed")
    except KeyError:
        pytest.skip("cext fixed-point kernels exist but lab.mcu.workloads has no input layout for them yet")
    r = budget("stm32f103", n_vectors, trace_ticks)
    print(f"F103 fixed point: typical {r['cycles_per_tick']} cycles ({100 * r['budget_fraction']:.1f} %), "
          f"worst {r['cycles_per_tick_worst']} ({100 * r['budget_fraction_worst']:.1f} %)")
    assert r["symbol_problems"] == []
    # the tick itself never enters a float routine (qconv's init-time conversion may)
    assert r["called_outside_kernels"] == []
    assert "fp_alu" not in r["instruction_classes"]
    assert r["bit_exact_random"]["vectors"] >= n_vectors and r["bit_exact_trace"]["vectors"] >= trace_ticks // 3
    assert r["bit_exact_mismatches"] == 0
    # fits at 1 kHz with room for the model's largest unmodelled error on this part
    # (flash wait states, up to +30 %, docs/timing.md): 0.75 x 1.3 < 1
    assert r["cycles_per_tick"] <= r["cycles_per_tick_worst"]
    assert r["budget_fraction_worst"] <= 0.75


def test_cli_json(capsys):
    require_mcu_tools()
    from lab.mcu.cli import main
    assert main(["--target", "stm32h743", "--json", "--vectors", "300"]) == 0
    r = json.loads(capsys.readouterr().out)
    for key in ("target", "clock_hz", "tick_hz", "cycles_per_tick", "cycles_per_tick_worst",
                "budget_fraction", "per_kernel", "bit_exact_vectors", "bit_exact_mismatches",
                "flash_bytes", "stack_bytes"):
        assert key in r
    assert r["target"] == "stm32h743" and r["tick_hz"] == 1000
