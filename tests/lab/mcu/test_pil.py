"""Processor in the loop (lab.mcu.pil): the cross-built images fly the plant in unicorn.

What is held: the trajectory is bit-identical to the host build the image was built from
(float32 for the F405/H743, fixed point for the F103), parameter changes and re-arming
included; every tick's cycles are what lab.mcu.emulator.Counter (the mcu-budget counter)
prices for the same block trace; the observed worst tick stays under mcu-budget's static
worst-path bound; the scenario record carries the cycle metrics and the deadline misses.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from support.mcu import budget, require_mcu_tools

pytestmark = pytest.mark.mcu

TRAJ_FIELDS = ("position", "velocity", "euler", "rotor_cmd", "eso_z3", "est_position", "est_euler", "flags",
               "att_ref", "arm_lengths", "fold_angles")
#: a short flight with everything that changes the kernels' path: a fold, a pruning contact,
#: an ADRC gain and an estimator parameter changed in flight, a disarm and re-arm
BUSY_SCHEDULE = [(0.15, "deform", 0, 0.2, 0.5), (0.25, "param", "ADRC_Z_B03", 900.0),
                 (0.3, "param", "EST_TYPE", 1.0), (0.4, "param", "EST_TYPE", 0.0),
                 (0.45, "disarm"), (0.5, "arm")]
BUSY_CONTACTS = [(0.2, 0.35, (-20.0, 0.0, -20.0), (1.0, 0.0, 0.0))]


@pytest.fixture(scope="module")
def airframe():
    from prunefc.airframe import load_airframe
    return load_airframe("paper")


def _fly(airframe, kernels: str, seconds: float, core=None, **kw):
    from lab import loop
    return loop.run(airframe, seconds, kernels=kernels, schedule=BUSY_SCHEDULE, contacts=BUSY_CONTACTS,
                    initial_position=(0, 0, -3), on_ground=False, core=core, **kw)


def _assert_same(a, b) -> None:
    for f in TRAJ_FIELDS:
        assert np.array_equal(getattr(a, f), getattr(b, f)), f"{f} differs"
    assert [e[3] for e in a.events] == [e[3] for e in b.events]


@pytest.mark.parametrize("target, host", [("stm32f405", "float32"), ("stm32h743", "float32"),
                                          ("stm32f103", "fixed")])
def test_trajectory_bit_identical_to_host_build(airframe, target, host):
    require_mcu_tools()
    import lab.mcu.pil  # noqa: F401
    a = _fly(airframe, host, 0.6)
    b = _fly(airframe, f"mcu:{target}", 0.6)
    _assert_same(a, b)
    assert b.kernels == f"mcu:{target}" and a.kernels == host
    assert b.mcu_cycles.shape == (600,) and np.all(b.mcu_cycles > 0)
    assert a.mcu_cycles is None


@pytest.mark.parametrize("target", ["stm32f405", "stm32f103"])
def test_table_pricing_equals_the_budget_counter(airframe, target, monkeypatch):
    """Every tick priced by the C table walk is priced again by Counter.profile (verify=True)."""
    require_mcu_tools()
    from firmware_py import kernel_backends
    from firmware_py.core import FlightCore
    from lab.mcu import pil
    monkeypatch.setitem(kernel_backends._FACTORIES, "mcu", lambda t: pil.Processor(t, verify=True))
    core = FlightCore(airframe, kernels=f"mcu:{target}")
    traj = _fly(airframe, core.kernels, 0.5 if target == "stm32f405" else 0.3, core=core)
    proc = core.kernel_backend
    assert proc.controller_image.clock.fallbacks == 0 and proc.estimator_image.clock.fallbacks == 0
    assert len(traj.mcu_cycles) == len(traj.time)


def test_observed_worst_within_static_bound_through_deformation_and_contact(airframe):
    require_mcu_tools()
    import lab.mcu.pil  # noqa: F401
    from lab import loop
    static = budget("stm32f405")
    traj = loop.run(airframe, 2.5, kernels="mcu:stm32f405", initial_position=(0, 0, -3), on_ground=False,
                    schedule=[(0.5, "deform", 0, 0.2, np.radians(30.0)), (1.2, "deform", None, 0.15, 0.0)],
                    contacts=[(1.8, 2.3, (-20.0, 0.0, -20.0), (1.0, 0.0, 0.0))])
    assert traj.mcu_budget_cycles == static["budget_cycles"]
    _assert_within_bound(traj, static)
    assert int(np.count_nonzero(traj.mcu_cycles > traj.mcu_budget_cycles)) == 0


def _assert_within_bound(traj, static) -> None:
    est = traj.mcu_estimator_cycles
    assert int(traj.mcu_cycles.max()) <= static["cycles_per_tick_worst"]
    assert int((traj.mcu_cycles - est).max()) <= static["controller_cycles_worst"]
    assert int(est.max()) <= static["estimator_cycles_worst"]


def test_f103_fixed_point_within_its_static_bound(airframe):
    """mcu-budget bounds the F103 with the complementary filter (EST_TYPE 1, software float)."""
    require_mcu_tools()
    import lab.mcu.pil  # noqa: F401
    from lab import loop
    static = budget("stm32f103", 2000, 1000)          # the vector counts test_budget's default run uses
    assert static["estimator_type"] == 1
    traj = loop.run(airframe, 1.0, kernels="mcu:stm32f103", initial_position=(0, 0, -3), on_ground=False,
                    params={"EST_TYPE": 1.0}, schedule=[(0.3, "deform", 0, 0.2, np.radians(30.0))],
                    contacts=[(0.6, 0.9, (-20.0, 0.0, -20.0), (1.0, 0.0, 0.0))])
    _assert_within_bound(traj, static)


def test_scenario_record_same_metrics_plus_cycles():
    require_mcu_tools()
    from lab.runner import run_scenario
    from prunefc.scenario import load_scenario
    # the contact (3.0-3.6 s) and a short recovery: the whole file is 8 s
    scn_short = dataclasses.replace(load_scenario("pruning-force"), duration_s=4.5)
    host = run_scenario(scn_short, kernels="float32", transport="inprocess")
    pil = run_scenario(scn_short, kernels="mcu:stm32f405", transport="inprocess")
    mcu_keys = {"mcu_cycles_per_tick_max", "mcu_cycles_per_tick_p99", "mcu_cycles_per_tick_mean", "mcu_load_max"}
    assert set(pil.metrics) - set(host.metrics) == mcu_keys
    assert {k: pil.metrics[k] for k in host.metrics} == host.metrics
    doc = pil.to_json()
    assert doc["kernels"] == "mcu:stm32f405" and doc["deadline_misses"] == 0
    m = doc["metrics"]
    assert m["mcu_cycles_per_tick_mean"] <= m["mcu_cycles_per_tick_p99"] <= m["mcu_cycles_per_tick_max"]
    assert m["mcu_load_max"] == pytest.approx(m["mcu_cycles_per_tick_max"] / 168_000)


def test_fc_kernels_keeps_its_meaning_and_the_target_its_arithmetic(airframe):
    require_mcu_tools()
    import lab.mcu.pil  # noqa: F401
    from firmware_py.core import FlightCore
    core = FlightCore(airframe, kernels="mcu:stm32f103")
    assert core.get_param("FC_KERNELS") == 1.0 and core.kernels == "mcu:stm32f103"
    assert core.set_param("FC_KERNELS", 0.0) is False          # the F103 image is the fixed build
    assert core.get_param("FC_KERNELS") == 1.0
    assert core.set_param("FC_KERNELS", 1.0) is True           # unchanged: accepted
    assert core.kernel_backend.arithmetic == "fixed"


def test_baseline_controller_counts_the_estimator_alone(airframe):
    require_mcu_tools()
    from lab import loop
    import lab.mcu.pil  # noqa: F401
    a = loop.run(airframe, 0.2, controller="pid", kernels="float32", initial_position=(0, 0, -3), on_ground=False)
    b = loop.run(airframe, 0.2, controller="pid", kernels="mcu:stm32f405", initial_position=(0, 0, -3),
                 on_ground=False)
    assert np.array_equal(a.position, b.position) and np.array_equal(a.est_position, b.est_position)
    assert len(b.mcu_cycles) == 200 and b.mcu_cycles.max() < 30_000   # the estimator alone


def test_kernel_names_checked():
    from lab import runner
    assert "mcu:stm32f405" in runner.kernel_choices() and "mcu:stm32f103" in runner.kernel_choices()
    with pytest.raises(ValueError):
        runner.check_kernels("mcu:stm32nope")


def test_the_firmware_process_flies_the_mcu_through_mavlink_lockstep():
    """`prunefc firmware --kernels mcu:stm32f405` (started by the launcher through the lab's entry point,
    which registers the backend) behind the HIL link: the same trajectory as the in-process twin."""
    require_mcu_tools()
    from lab import runner, runner_mavlink
    from prunefc.airframe import load_airframe
    from prunefc.scenario import load_scenario
    scn = dataclasses.replace(load_scenario("position-step"), duration_s=2.5, quick_duration_s=2.5)
    try:
        mav = runner.run_scenario(scn, kernels="mcu:stm32f405", transport="mavlink", quick=True)
    except runner.TransportUnavailable as exc:
        pytest.skip(f"MAVLink transport unavailable: {exc}")
    twin = runner_mavlink.inprocess_equivalent(scn, load_airframe("paper"), "adrc", "float32", 2.5)
    assert mav.kernels == "mcu:stm32f405" and mav.ticks == 2500
    assert np.array_equal(mav.trajectory.position, twin.position.astype(np.float32))
    assert np.array_equal(mav.trajectory.rotor_cmd, twin.rotor_cmd)
    assert np.abs(twin.position[:, 2]).max() > 0.5, "it climbed"
    # live accounting through the link: the firmware's PRUNEFC_TIMING `mcu` task, each 1 s window's worst tick;
    # the same flight in process counts the same ticks, so the reported worst is at most the whole flight's
    # and at least the first second's (a window the firmware surely reported)
    local = runner_mavlink.inprocess_equivalent(scn, load_airframe("paper"), "adrc", "mcu:stm32f405", 2.5)
    worst = mav.metrics["mcu_cycles_per_tick_max"]
    assert local.mcu_cycles[:1000].max() <= worst <= local.mcu_cycles.max()
    assert mav.metrics["mcu_load_max"] == worst / 168_000


def test_unregistered_backend_prefix_is_an_import_error(airframe):
    from firmware_py.core import FlightCore
    with pytest.raises(ImportError):
        FlightCore(airframe, kernels="nosuch:thing")


def test_tick_stats_and_deadline_misses():
    """The live-accounting arithmetic (no emulator needed): a tick over the period is a miss."""
    from lab.mcu.pil import tick_stats
    from lab.runner import mcu_deadline_misses, mcu_metrics
    c = np.array([100, 200, 1200, 300] + [150] * 96)
    s = tick_stats(c, 1000)
    assert (s["ticks"], s["cycles_max"], s["deadline_misses"]) == (100, 1200, 1)
    assert s["cycles_mean"] == pytest.approx(c.mean()) and s["load_max"] == pytest.approx(1.2)

    class T:
        mcu_cycles, mcu_budget_cycles = c, 1000
    assert mcu_deadline_misses(T) == 1
    m = mcu_metrics(T)
    assert m["mcu_cycles_per_tick_max"] == 1200 and m["mcu_cycles_per_tick_p99"] == pytest.approx(np.percentile(c, 99))
    assert tick_stats(np.array([], dtype=np.int64), 1000)["cycles_max"] is None
