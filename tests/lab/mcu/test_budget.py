"""Timing budget of the real firmware tick (cext: the onboard estimator, then the control
tick) on the MCU profiles: cycles, bit-exactness, symbols, footprint.  Deterministic counts,
so they are asserted."""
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
    """The float32 control tick's worst path <= 5% of the F405's 1 kHz budget (8,400 cycles): room for the rest of a flight controller."""
    require_mcu_tools()
    r = budget("stm32f405")
    assert r["budget_cycles"] == 168_000
    assert r["controller_cycles_per_tick"] <= r["controller_cycles_max_observed"] <= r["controller_cycles_worst"]
    assert r["controller_cycles_worst"] <= r["controller_cycles_worst_composed"]
    print(f"F405 controller typical {r['controller_cycles_per_tick']} cycles "
          f"({100 * r['controller_budget_fraction']:.2f} %), worst {r['controller_cycles_worst']} "
          f"({100 * r['controller_budget_fraction_worst']:.2f} %)")
    assert r["controller_cycles_worst"] <= 8_400, (
        f"worst path {r['controller_cycles_worst']} cycles > 8400; hot spots: "
        + ", ".join(f"{k} {v['cycles']}" for k, v in list(r["per_kernel"].items())[1:6]))


def test_f405_whole_tick_within_25_percent():
    """The whole firmware tick (the EKF's worst tick, then the control tick's worst path, allocation
    included) <= 25 % of the F405's 1 kHz budget (42,000 cycles at 168 MHz)."""
    require_mcu_tools()
    r = budget("stm32f405")
    assert r["estimator_included"] and r["tick_functions"] == ["pfc_est_step", "pfc_tick"]
    assert r["estimator_type"] == 0 and r["estimator_float"] == "hardware"
    assert r["cycles_per_tick_worst"] == r["estimator_cycles_worst"] + r["controller_cycles_worst"]
    assert r["cycles_per_tick"] == r["estimator_cycles_typical"] + r["controller_cycles_per_tick"]
    assert r["cycles_per_tick"] <= r["cycles_per_tick_max_observed"] <= r["cycles_per_tick_worst"]
    assert r["cycles_per_tick_worst"] <= r["cycles_per_tick_worst_composed"]
    assert r["budget_fraction_worst"] == r["cycles_per_tick_worst"] / r["budget_cycles"]
    print(f"F405 tick typical {r['cycles_per_tick']} cycles ({100 * r['budget_fraction']:.2f} %), worst "
          f"{r['cycles_per_tick_worst']} ({100 * r['budget_fraction_worst']:.2f} %) = estimator "
          f"{r['estimator_cycles_worst']} + controller {r['controller_cycles_worst']}")
    assert r["cycles_per_tick_worst"] <= 42_000, (
        f"worst tick {r['cycles_per_tick_worst']} cycles > 42,000: estimator {r['estimator_worst_tick']}, "
        f"controller {r['controller_cycles_worst']}")
    assert r["tick_fits_budget_worst"]


def test_host_and_mcu_bit_identical(fpu_budget):
    r = fpu_budget
    assert r["bit_exact_random"]["vectors"] >= 10_000
    assert r["bit_exact_random"]["mismatches"] == 0
    assert r["bit_exact_trace"]["vectors"] >= 1_000
    assert r["bit_exact_trace"]["mismatches"] == 0
    plant = r["bit_exact_plant_trace"]          # the project's 6-DOF plant in the loop, when importable
    assert plant["mismatches"] == 0
    assert plant["vectors"] >= 1_000 or "skipped" in plant
    _estimator_bit_identical(r)


def _estimator_bit_identical(r):
    """The estimator on recorded sensor traces: the MCU's outputs (and job) bit for bit those of the
    lab's host build (whole state compared too) and of cext._kernels.Estimator.run."""
    est = r["bit_exact_estimator_trace"]
    assert est["vectors"] >= 2_500 and est["mismatches"] == 0, est
    assert est["host_mismatches"] == 0, est
    try:
        import cext._kernels  # noqa: F401  (the build the Python firmware flies)
    except ImportError:
        assert est["cext"].startswith("skipped"), est
    else:
        assert est["cext"] == "compared" and est["cext_mismatches"] == 0, est
    sim = r["bit_exact_estimator_sim_trace"]     # sim_bridge plant + sensor models, when importable
    assert sim["mismatches"] == 0, sim
    assert sim["vectors"] >= 1_000 or "skipped" in sim
    assert r["estimator_bit_exact_mismatches"] == 0
    assert r["estimator_bit_exact_vectors"] == est["vectors"] + sim["vectors"]
    assert r["bit_exact_vectors"] >= r["estimator_bit_exact_vectors"] + r["bit_exact_random"]["vectors"]
    assert r["bit_exact_mismatches"] == 0


def test_estimator_worst_covers_every_job(fpu_budget):
    """The EKF's worst-tick bound is at least every profiled tick of every job kind; every heavy job
    was profiled (the baro job with its fallback fusion, not only its gate), and the bound is the
    worst tick's base plus the most expensive job plus the conditioning's forced worst path."""
    r = fpu_budget
    jobs = r["estimator_jobs"]
    assert {"none", "predict", "gps_vel", "gps_pos", "mag", "baro"} <= set(jobs)
    worst = r["estimator_cycles_worst"]
    assert worst >= r["estimator_cycles_max_observed"] >= max(j["tick_cycles_max"] for j in jobs.values())
    forced = {k: c for k, c in r["estimator_forced_ticks"].items() if "not in this bound" not in k}
    assert {"recovery (NaN in the state)", "switch from EST_TYPE 1 to 0"} <= set(forced)
    assert all(worst >= c for c in forced.values())
    assert r["estimator_cycles_typical"] <= r["estimator_cycles_mean"] <= worst
    for kind in ("predict", "gps_vel", "gps_pos", "mag", "baro"):
        assert jobs[kind]["ticks_profiled"] >= 1 and jobs[kind]["job_cycles_worst"] > 0
    assert jobs["baro"]["job_cycles_worst"] > 1_000            # the scalar update ran (GPS height stale)
    w = r["estimator_worst_tick"]
    assert w["bound"] == worst
    assert w["job_slot"] == max((k for k in jobs if "job_cycles_worst" in jobs[k]),
                                key=lambda k: jobs[k]["job_cycles_worst"])
    assert w["base_cycles"] + w["job_cycles"] + w["condition_cycles"] == worst
    assert w["condition_cycles"] == r["estimator_leaf_worst"]["pfc_est_ekf_condition"]["worst"]
    assert r["estimator_problems"] == []
    assert set(r["estimator_arrivals"]) >= {"imu", "mag", "mag+baro", "mag+baro+gps"}
    print(f"{r['target']} estimator: typical {r['estimator_cycles_typical']}, mean {r['estimator_cycles_mean']}, "
          f"worst {worst}; " + ", ".join(f"{k} {v['tick_cycles_max']}" for k, v in jobs.items()))


def test_estimator_symbols_clean_on_fpu_targets(fpu_budget):
    r = fpu_budget
    assert r["estimator_symbol_problems"] == []
    assert r["estimator_compiler_warnings"] == []
    assert r["estimator_called_outside_kernels"] == []
    assert r["estimator_soft_float_helpers"] == []
    assert r["estimator_unknown_mnemonics"] == {}
    assert "fp_double" not in r["estimator_instruction_classes"]
    assert 1_000 < r["estimator_flash_bytes"] < 64_000 and r["estimator_state_bytes"] > 4_000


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
    """Self cycles of all functions inside the tick sum to the tick's cycles (controller and estimator)."""
    r = fpu_budget
    total = sum(k["self_cycles"] for k in r["per_kernel"].values())
    assert total == r["controller_cycles_per_tick"] == r["per_kernel"]["pfc_tick"]["cycles"]
    est = r["estimator_per_kernel"]
    assert sum(k["self_cycles"] for k in est.values()) == est["pfc_est_step"]["cycles"]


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
    print(f"F103 fixed point: controller typical {r['controller_cycles_per_tick']} cycles "
          f"({100 * r['controller_budget_fraction']:.1f} %), worst {r['controller_cycles_worst']} "
          f"({100 * r['controller_budget_fraction_worst']:.1f} %); with the soft-float CF: typical "
          f"{r['cycles_per_tick']} ({100 * r['budget_fraction']:.1f} %), worst {r['cycles_per_tick_worst']} "
          f"({100 * r['budget_fraction_worst']:.1f} %)")
    assert r["symbol_problems"] == []
    # the tick itself never enters a float routine (qconv's init-time conversion may)
    assert r["called_outside_kernels"] == []
    assert "fp_alu" not in r["instruction_classes"]
    assert r["bit_exact_random"]["vectors"] >= n_vectors and r["bit_exact_trace"]["vectors"] >= trace_ticks // 3
    assert r["bit_exact_mismatches"] == 0
    # the control tick fits at 1 kHz with room for the model's largest unmodelled error on this
    # part (flash wait states, up to +30 %, docs/timing.md): 0.75 x 1.3 < 1
    assert r["controller_cycles_per_tick"] <= r["controller_cycles_worst"]
    assert r["controller_budget_fraction_worst"] <= 0.75
    # the estimator: the float CF (EST_TYPE 1) in software float, reported as it is (docs/kernels.md:
    # the whole worst tick does not fit the F103 at 1 kHz); single-precision helpers only
    assert r["estimator_type"] == 1 and r["estimator_filter"] == "cf" and r["estimator_float"] == "software"
    assert r["estimator_symbol_problems"] == [] and r["estimator_called_outside_kernels"] == []
    assert {"__aeabi_fmul", "__aeabi_fdiv"} <= set(r["estimator_soft_float_helpers"])
    assert not [f for f in r["estimator_soft_float_helpers"] if "df" in f or f.startswith("__aeabi_d")]
    assert r["estimator_cycles_max_observed"] <= r["estimator_cycles_worst"]
    assert max(j["tick_cycles_max"] for j in r["estimator_jobs"].values()) <= r["estimator_cycles_worst"]
    assert r["cycles_per_tick_worst"] == r["estimator_cycles_worst"] + r["controller_cycles_worst"]
    assert r["cycles_per_tick"] <= r["cycles_per_tick_worst"]
    assert r["tick_fits_budget_worst"] == (r["cycles_per_tick_worst"] <= r["budget_cycles"])
    _estimator_bit_identical(r)


def test_cli_json(capsys):
    require_mcu_tools()
    from lab.mcu.cli import main
    assert main(["--target", "stm32h743", "--json", "--vectors", "300", "--estimator-ticks", "3000"]) == 0
    r = json.loads(capsys.readouterr().out)
    for key in ("target", "clock_hz", "tick_hz", "cycles_per_tick", "cycles_per_tick_worst",
                "budget_fraction", "per_kernel", "bit_exact_vectors", "bit_exact_mismatches",
                "flash_bytes", "stack_bytes", "controller_cycles_worst", "estimator_cycles_worst",
                "estimator_cycles_typical", "estimator_cycles_mean", "estimator_jobs", "bit_exact_estimator_trace",
                "pid_cycles_typical", "pid_cycles_worst", "lqr_cycles_typical", "lqr_cycles_worst",
                "bit_exact_pid_trace", "bit_exact_lqr_trace"):
        assert key in r
    assert r["target"] == "stm32h743" and r["tick_hz"] == 1000
    assert r["pid_cycles_typical"] <= r["pid_cycles_worst"] and r["lqr_cycles_typical"] <= r["lqr_cycles_worst"]
