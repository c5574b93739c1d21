"""The host-speed ratios ``prunefc bench`` derives from its own figures."""
from __future__ import annotations

import math

from lab.bench import ratios


def test_ratios_follow_their_definitions():
    r = ratios({"inprocess_ticks_per_s": 40_000.0, "plant_steps_per_s": 200_000.0, "kernels_tick_us": 5.0,
                "fw_control_task_p50_us": 12.5, "lockstep_ticks_per_s": 4_900.0, "pingpong_per_s": 7_000.0})
    # 25 us a tick, of which 5 us plant and 5 us kernels
    assert math.isclose(r["inprocess_c_fraction"], 0.4)
    assert math.isclose(r["fw_control_vs_kernels"], 2.5)
    assert math.isclose(r["lockstep_vs_pingpong"], 0.7)


def test_a_ratio_without_its_inputs_is_left_out():
    assert ratios({"lockstep_ticks_per_s": 1.0}) == {}
    assert set(ratios({"fw_control_task_p50_us": 3.0, "kernels_tick_us": 1.5})) == {"fw_control_vs_kernels"}


def test_the_firmware_ratio_uses_the_kernels_timed_beside_it():
    r = ratios({"fw_control_task_p50_us": 9.0, "kernels_tick_us": 2.0, "fw_kernels_tick_us": 3.0})
    assert math.isclose(r["fw_control_vs_kernels"], 3.0)


def test_the_hover_matched_in_process_fraction():
    r = ratios({"inprocess_ticks_per_s": 100_000.0, "plant_steps_per_s": 200_000.0, "kernels_tick_us": 3.0,
                "plant_hover_step_us": 2.0})
    assert math.isclose(r["inprocess_c_fraction_hover"], 0.5)       # 10 us a tick, 2 + 3 of it C
    assert math.isclose(r["inprocess_c_fraction"], 0.8)
