"""The scenario runner: schedule translation, metrics on hand-made trajectories, the acceptance floors, the CLI.

Oracles: closed forms on synthetic trajectories (the metric wiring, independent of
any controller), the plant's ground truth (position, attitude, true disturbance) for
the floors, and the JSON contract (docs/results.md).
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from firmware_py._adrc import kernels_available
from lab import loop, runner
from prunefc.airframe import load_airframe
from prunefc.scenario import list_scenarios, load_scenario

AF = load_airframe("paper")
HAVE_CEXT = True
try:
    import cext._kernels  # noqa: F401
except ImportError:                                   # pragma: no cover
    HAVE_CEXT = False
needs_cext = pytest.mark.skipif(not HAVE_CEXT, reason="cext not built (make setup)")




# ------------------------------------------------------------------ schedule translation
def test_attitude_events_with_zero_thrust_get_the_tilt_compensated_hover_thrust():
    scn = load_scenario("attitude-step")
    sched = runner.loop_schedule(scn, AF)
    att = [a for t, k, a in sched if k == "attitude"]
    roll, pitch, _, thrust = att[0]
    assert (math.degrees(roll), math.degrees(pitch)) == pytest.approx((5.0, -5.0))
    # vertical component of the thrust equals the weight
    assert thrust * math.cos(roll) * math.cos(pitch) == pytest.approx(AF.total_mass * AF.g, rel=1e-12)


def test_deform_events_fill_unchanged_values_and_send_all_four_arms_at_once(tmp_path):
    path = tmp_path / "d.toml"
    path.write_text("duration_s = 5.0\n[[events]]\nt = 0.0\ntype = \"position\"\nposition_ned = [0, 0, -2]\n"
                    "[[events]]\nt = 1.0\ntype = \"deform\"\narms = [2]\nlength = 0.25\n"
                    "[[events]]\nt = 2.0\ntype = \"deform\"\narms = [2, 3]\nfold_deg = 20.0\n"
                    "[[events]]\nt = 3.0\ntype = \"deform\"\narms = [1, 2, 3, 4]\nfold_deg = 10.0\nlength = 0.2\n")
    sched = [e for e in runner.loop_schedule(load_scenario(path), AF) if e[1] == "deform"]
    nominal = AF.arm_length_nominal
    assert sched[0] == (1.0, "deform", (1, 0.25, 0.0))
    # arm 2 keeps its new length when only the fold changes; arm 3 keeps the nominal one
    assert sched[1] == (2.0, "deform", (1, 0.25, pytest.approx(math.radians(20))))
    assert sched[2] == (2.0, "deform", (2, nominal, pytest.approx(math.radians(20))))
    assert sched[3] == (3.0, "deform", (None, 0.2, pytest.approx(math.radians(10))))


# ------------------------------------------------------------------ metrics on hand-made trajectories
def _synthetic(n: int, pos, euler=None, setpoint=None, mode=0, z3=None, dist=None, att_ref=None,
               controller="adrc") -> loop.Trajectory:
    z = lambda k: np.zeros((n, k))  # noqa: E731
    t = np.arange(n) * 0.001
    return loop.Trajectory(
        time=t, position=np.asarray(pos, float), velocity=z(3), euler=z(3) if euler is None else euler,
        rotor_speed=z(4), rotor_cmd=z(4), arm_lengths=z(4), fold_angles=z(4), arm_length_cmd=z(4),
        fold_cmd=z(4), eso_z3=z(6) if z3 is None else z3, dist_force=z(3) if dist is None else dist,
        dist_moment=z(3), setpoint=setpoint, att_ref=z(3) if att_ref is None else att_ref,
        mode=np.full(n, mode, dtype=np.int8), flags=np.zeros(n, dtype=np.int32), controller=controller)


def test_position_step_metrics_of_a_second_order_response_match_the_closed_form():
    scn = load_scenario("position-step")
    n = 20000
    t = np.arange(n) * 0.001
    zeta, wn = 0.6, 1.5
    wd = wn * math.sqrt(1 - zeta**2)
    y = 1 - np.exp(-zeta * wn * t) * np.sin(wd * t + math.acos(zeta)) / math.sqrt(1 - zeta**2)
    target = np.array(scn.target)
    pos = np.outer(y, target)
    sp = np.tile([*target, 0.0], (n, 1))
    m = runner.compute_metrics(scn, _synthetic(n, pos, setpoint=sp), AF)
    assert m["overshoot_pct"] == pytest.approx(100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2)), rel=1e-3)
    assert m["pos_err_final_m"] == pytest.approx(abs(1 - y[-1]) * np.linalg.norm(target), rel=1e-6)
    # 2 % settling: last time the envelope-bounded error leaves the band, checked against a direct scan
    outside = np.abs(1 - y) > 0.02
    assert m["settling_time_s"] == pytest.approx(t[np.nonzero(outside)[0][-1] + 1], abs=1e-9)
    assert m["pos_dev_max_m"] is None            # the setpoint is the step itself, not a hold
    assert m["eso_corr"] is None                 # no disturbance at all


def test_hold_metrics_deviation_attitude_and_eso_correlation():
    scn = load_scenario("eso-disturbance")       # event_t = 2 s, hold at [0, 0, -3]
    n = 6000
    t = np.arange(n) * 0.001
    target = np.array(scn.target)
    pos = np.tile(target, (n, 1))
    bump = np.where(t >= 2.0, 0.03 * np.sin(2 * np.pi * 0.5 * (t - 2.0)), 0.0)
    pos[:, 2] += bump                            # 3 cm altitude excursion after the event
    euler = np.zeros((n, 3))
    euler[:, 0] = np.where(t >= 2.5, math.radians(1.5), 0.0)
    true_acc = np.sin(2 * np.pi * 1.3 * t)
    z3 = np.zeros((n, 6))
    z3[:, 2] = 0.8 * true_acc + 0.2              # scaled and offset: correlation stays 1
    dist = np.zeros((n, 3))
    dist[:, 2] = true_acc * AF.total_mass
    sp = np.tile([*target, 0.0], (n, 1))
    m = runner.compute_metrics(scn, _synthetic(n, pos, euler=euler, setpoint=sp, z3=z3, dist=dist), AF)
    assert m["pos_dev_max_m"] == pytest.approx(0.03, rel=1e-4)
    assert m["att_dev_max_deg"] == pytest.approx(1.5, rel=1e-9)
    assert m["eso_corr"] == pytest.approx(1.0, abs=1e-12)
    assert m["z_rmse_m"] == pytest.approx(0.03 / math.sqrt(2), rel=2e-3)   # RMS of a whole-period sine
    # the baselines have no ESO: no correlation is claimed for them
    m_pid = runner.compute_metrics(scn, _synthetic(n, pos, euler=euler, setpoint=sp, z3=z3, dist=dist,
                                                   controller="pid"), AF)
    assert m_pid["eso_corr"] is None


def test_pitch_recovery_time_is_measured_against_the_pitch_reference_after_the_contact():
    scn = load_scenario("pruning-force")         # recover_from_t = 3.6 s
    n = 8000
    t = np.arange(n) * 0.001
    ref = np.zeros((n, 3))
    ref[:, 1] = math.radians(2.0)                # reference pitch 2 deg
    euler = ref.copy()
    tau = 0.3
    late = t >= 3.6
    euler[late, 1] += math.radians(3.0) * np.exp(-(t[late] - 3.6) / tau)
    sp = np.tile([*scn.target, 0.0], (n, 1))
    m = runner.compute_metrics(scn, _synthetic(n, np.tile(scn.target, (n, 1)), euler=euler, setpoint=sp,
                                               att_ref=ref), AF)
    # 3 deg e^(-t/tau) = 0.5 deg at t = tau ln 6
    assert m["pitch_recovery_s"] == pytest.approx(tau * math.log(6.0), abs=2e-3)


def test_json_record_has_the_documented_keys_and_no_non_finite_numbers():
    r = runner.RunResult("x", "adrc", "float32", "inprocess", 1.0, 0.1, 1000, 0,
                         {"pos_err_final_m": 0.01, "settling_time_s": float("inf"), "eso_corr": float("nan"),
                          "overshoot_pct": None})
    doc = json.loads(json.dumps(r.to_json(), allow_nan=False))
    assert set(doc) == {"scenario", "controller", "kernels", "transport", "state_source", "sim_time_s",
                        "wall_time_s", "ticks", "deadline_misses", "metrics"}
    assert doc["state_source"] == "estimated"
    assert doc["metrics"]["settling_time_s"] is None and doc["metrics"]["eso_corr"] is None


# ------------------------------------------------------------------ acceptance floors, ADRC, in process
FLOOR_SCENARIOS = ["position-step", "deform-single-extend", "deform-single-fold", "deform-double-extend",
                   "deform-double-fold", "deform-quad-fold", "wind-4", "eso-disturbance", "pruning-force"]


#: floors on the estimated state that the default preset does not meet yet: (scenario, metric) -> the
#: measured reason. Every other floor of the run must hold, and the listed one must still miss: a run
#: that starts meeting it fails, so the entry goes when the gap closes.
#: (None at present: the one there was, deform-single-fold's est_att_rmse_deg at 1.5 deg from a
#: magnetometer hard-iron bias, closed when the RTK preset became a dual-antenna pair whose heading
#: replaces the magnetometer's, docs/estimator.md)
KNOWN_MISSES_ESTIMATED: dict[tuple[str, str], str] = {}


#: (state source, scenario) of every in-process floor run, for each kernel build
FLOOR_RUNS = [pytest.param(source, name, id=f"{source}-{name}") for source in ("truth", "estimated")
              for name in FLOOR_SCENARIOS]


def _assert_floors(r) -> None:
    assert not r.notes, r.notes                  # no command was refused
    checks = runner.floor_checks(r)
    assert checks, "every floor scenario has floors"
    known = {m for (n, m) in KNOWN_MISSES_ESTIMATED if n == r.scenario} if r.state_source == "estimated" else set()
    missed = [(m, op, b, v) for m, b, op, v, ok in checks if not ok and m not in known]
    assert not missed, missed
    closed = [m for m, b, op, v, ok in checks if ok and m in known]
    assert not closed, f"{closed} now met: remove it from KNOWN_MISSES_ESTIMATED"


@needs_cext
@pytest.mark.parametrize("source,name", FLOOR_RUNS)
def test_adrc_float32_meets_the_floors_in_process(source, name):
    """On the plant's truth the truth floors (runner.FLOORS), on the estimate the sensors' (FLOORS_ESTIMATED)."""
    _assert_floors(runner.run_scenario(name, controller="adrc", kernels="float32", quick=True, state_source=source))


@needs_cext
@pytest.mark.parametrize("controller", ["adrc", "pid", "lqr"])
def test_every_controller_stays_bounded_with_three_times_the_sensor_noise(controller):
    """Worse sensors (every noise x3: RTK position ~5 cm, a noisier IMU): the single fold stays within 20 cm
    for each controller (its estimate alone is ~5 cm off), and the estimate's error grows with the noise."""
    r = runner.run_scenario("deform-single-fold", controller=controller, quick=True, sensor_noise_scale=3.0)
    assert not r.notes, r.notes
    assert r.metrics["pos_dev_max_m"] <= 0.2, r.metrics
    assert 0.03 < r.metrics["est_pos_rmse_m"] < 0.09, r.metrics    # 3 x the nominal ~1.7 cm, give or take


@needs_cext
def test_a_deform_run_really_deformed_and_the_metric_is_the_plants_truth():
    r = runner.run_scenario("deform-double-fold", quick=True)
    tr = r.trajectory
    from sim_bridge.sensor_models import EncoderSpec
    half_lsb = EncoderSpec().fold_lsb_rad / 2           # the firmware reads the fold through its encoder
    assert np.allclose(tr.fold_angles[-1, :2], math.radians(30.0), atol=half_lsb + 1e-6)
    assert np.allclose(tr.fold_angles[-1, 2:], 0.0)
    after = tr.time >= 10.0
    # scored as the MAVLink link carries the plant's position: float32
    carried = tr.position.astype(np.float32).astype(float)
    direct = np.max(np.linalg.norm(carried[after] - np.array([2.0, 4.0, -6.0]), axis=1))
    assert r.metrics["pos_dev_max_m"] == pytest.approx(direct, rel=1e-12)
    assert r.ticks == len(tr.time) == round(14.0 / 0.001)


@needs_cext
@pytest.mark.skipif(not kernels_available("fixed"), reason="fixed-point kernels (cext._kernels_fixed) not built")
@pytest.mark.parametrize("source,name", FLOOR_RUNS)
def test_adrc_fixed_point_meets_the_floors_in_process(source, name):
    _assert_floors(runner.run_scenario(name, controller="adrc", kernels="fixed", quick=True, state_source=source))


@needs_cext
@pytest.mark.parametrize("controller", ["pid", "lqr"])
def test_baselines_fly_the_pruning_scenario_and_report_finite_metrics(controller):
    r = runner.run_scenario("pruning-force", controller=controller, quick=True)
    assert r.controller == controller
    for k in ("pos_err_final_m", "pos_dev_max_m", "att_dev_max_deg"):
        assert math.isfinite(r.metrics[k]), k
    assert r.metrics["eso_corr"] is None
    # it did not crash: still within a metre of the hover point at the end
    assert r.metrics["pos_err_final_m"] < 1.0


@needs_cext
def test_runs_are_deterministic():
    a = runner.run_scenario("pruning-force", quick=True)
    b = runner.run_scenario("pruning-force", quick=True)
    assert a.metrics == b.metrics
    assert np.array_equal(a.trajectory.position, b.trajectory.position)


@pytest.mark.slow
@needs_cext
@pytest.mark.parametrize("controller", ["pid", "lqr"])
def test_baselines_run_every_scenario_full_length(controller):
    from prunefc.scenario import list_scenarios
    for name in list_scenarios(include_missions=False):       # a mission runs only through MAVLink
        r = runner.run_scenario(name, controller=controller)
        assert r.ticks == round(load_scenario(name).duration_s / 0.001)
        assert math.isfinite(r.metrics["att_dev_max_deg"]), name


# ------------------------------------------------------------------ CLI
@needs_cext
def test_cli_writes_the_json_record_and_a_plot(tmp_path, capsys):
    from lab import scenario_cli
    out, png = tmp_path / "r.json", tmp_path / "r.png"
    assert scenario_cli.main(["pruning-force", "--inprocess", "--quick", "--json", str(out), "--plot", str(png)]) == 0
    doc = json.loads(out.read_text())
    assert doc["scenario"] == "pruning-force" and doc["controller"] == "adrc" and doc["kernels"] == "float32"
    assert doc["transport"] == "inprocess" and doc["ticks"] == 8000 and doc["sim_time_s"] == pytest.approx(8.0)
    assert doc["deadline_misses"] == 0
    for k in ("pos_err_final_m", "pos_dev_max_m", "z_rmse_m", "att_dev_max_deg", "overshoot_pct",
              "settling_time_s", "eso_corr"):
        assert k in doc["metrics"]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "floor pitch_recovery_s" in capsys.readouterr().out


def test_cli_names_an_unknown_scenario(capsys):
    from lab import scenario_cli
    assert scenario_cli.main(["no-such-scenario", "--inprocess"]) == 2
    assert "unknown scenario" in capsys.readouterr().err


# ------------------------------------------------------------------ MAVLink lockstep (real processes)
def _mavlink_ready() -> bool:
    try:
        import firmware_py.app  # noqa: F401
        import gcs.client  # noqa: F401
        import gcs.sim  # noqa: F401
        import sim_bridge.hil  # noqa: F401
        return HAVE_CEXT
    except ImportError:
        return False


needs_mavlink = pytest.mark.skipif(not _mavlink_ready(), reason="sim / firmware / gcs not importable")


def _climb_then_attitude_steps(dest):
    """position-step's start (at rest on the ground, climbing to [2, 4, 6]) with attitude-step's two attitude
    targets, the step and the return to level, at 2 s and 3 s: 4 s, one process start."""
    from support.scenarios import joined
    return joined("climb-then-attitude-steps", dest, "position-step", "attitude-step", ("attitude",),
                  {1.0: 2.0, 5.0: 3.0}, 4.0)


#: what each bit-identity run flies: the whole bundled scenario (None), or a file made from bundled ones
#: (tests/support/scenarios.py). Equality is exact, tick for tick, so a few seconds of the part that
#: matters show it as well as the paper's timeline does.
BIT_IDENTITY_RUNS = {
    # arming on the ground (no force flag), the climb, attitude targets through the wire as float32
    # quaternion and thrust (FS_SP_TIMEOUT off), back to level
    "climb-then-attitude-steps": _climb_then_attitude_steps,
    # whole: arming in the air (force flag), the contact; the default set's full-length MAVLink floor run
    # (pitch recovery, measured on this trajectory)
    "pruning-force": None,
}


@needs_mavlink
@pytest.mark.parametrize("name", list(BIT_IDENTITY_RUNS))
def test_mavlink_lockstep_run_is_bit_identical_to_the_in_process_loop(name, tmp_path):
    """Oracle: lab.loop flying exactly the MAVLink run's schedule (disarmed tick 0, commands at 1 ms,
    values through float32 as on the wire). Same numbers in, same numbers out: equal, not close."""
    from lab import runner_mavlink
    make = BIT_IDENTITY_RUNS[name]
    scn = load_scenario(name if make is None else make(tmp_path))
    r = runner.run_scenario(scn, transport="mavlink", quick=True)
    ref = runner_mavlink.inprocess_equivalent(scn, AF, "adrc", "float32", scn.quick_duration_s)
    tr = r.trajectory
    assert r.transport == "mavlink" and r.ticks == len(ref.time) == round(scn.quick_duration_s / 0.001)
    assert np.array_equal(tr.position, ref.position.astype(np.float32))      # PRUNEFC_HIL_STATE is float32
    assert np.array_equal(tr.rotor_cmd, ref.rotor_cmd)
    k = np.nonzero(tr.eso_valid)[0]
    assert len(k) >= 0.09 * r.ticks                                           # 100 Hz ESO telemetry
    assert np.array_equal(tr.eso_z3[k], ref.eso_z3[k].astype(np.float32))
    assert np.abs(tr.position).max() > 1.0, "it flew"
    if make is None:
        # a bundled scenario: its floors hold on the MAVLink trajectory
        checks = runner.floor_checks(r)
        assert checks and all(ok for *_, ok in checks), checks
    else:
        # the core took the attitude targets (the in-process twin's mode is the core's own)
        assert ref.mode[-1] == 1 and (ref.mode[:2000] == 0).all(), "position mode, then attitude mode"
    assert not [n for n in r.notes if "refused" in n], r.notes
    # and `prunefc scenario --inprocess` is that twin: its metrics are the MAVLink run's, to the bit
    assert runner.run_scenario(scn, transport="inprocess", quick=True).metrics == r.metrics


#: every bundled scenario but pruning-force (the bit-identity test above checks its metrics in the default
#: set) and the mission (it has no in-process twin), under -m slow: about 15 s each through MAVLink
TWIN_METRICS = [pytest.param(n, marks=pytest.mark.slow) for n in list_scenarios(include_missions=False)
                if n != "pruning-force"]


@needs_mavlink
@pytest.mark.parametrize("name", TWIN_METRICS)
def test_in_process_metrics_equal_the_mavlink_runs(name):
    """Oracle: the MAVLink lockstep run of the same scenario. The in-process run is its twin and is scored on
    what the link carries (float32 state, 10 ms telemetry samples), so every metric is equal, not close."""
    mav = runner.run_scenario(name, transport="mavlink", quick=True)
    local = runner.run_scenario(name, transport="inprocess", quick=True)
    assert local.metrics == mav.metrics
    assert any(v is not None for v in local.metrics.values())


# Through MAVLink in the default set: pruning-force whole in the bit-identity test above (which checks its
# floor on the MAVLink trajectory), deform-quad-fold's fold and its floors through the CLI test below (the
# hover before the fold cut short), every scenario's floors in process. The position-step floors through
# MAVLink are slow: in the default set the climb from the ground through MAVLink is bit-identical to the
# in-process loop (above) and the in-process run meets the floors. The other MAVLink floor runs are slow.
MAVLINK_FLOORS = [pytest.param("position-step", marks=pytest.mark.slow)]


@needs_mavlink
@pytest.mark.parametrize("name", MAVLINK_FLOORS)
def test_adrc_float32_meets_the_floors_through_mavlink_lockstep(name):
    r = runner.run_scenario(name, transport="mavlink", quick=True)
    checks = runner.floor_checks(r)
    missed = [(m, op, b, v) for m, b, op, v, ok in checks if not ok]
    assert checks and not missed, missed
    assert not [n for n in r.notes if "refused" in n], r.notes


@pytest.mark.slow
@needs_mavlink
@pytest.mark.parametrize("name", ["deform-single-fold", "eso-disturbance", "deform-single-extend",
                                  "deform-double-extend", "deform-double-fold", "deform-quad-fold", "wind-4"])
def test_remaining_floors_through_mavlink_lockstep(name):
    _assert_floors(runner.run_scenario(name, transport="mavlink"))


@needs_mavlink
def test_cli_defaults_to_mavlink_lockstep(tmp_path):
    """The quad fold with the hover before it cut from 10 s to 3 s (the fold and the 4 s after it as in
    the scenario's quick run): the CLI flies it through MAVLink and it meets the scenario's floors."""
    from support.scenarios import HOVER_BEFORE_EVENT_S as T, retimed

    from lab import scenario_cli
    out = tmp_path / "r.json"
    path = retimed("deform-quad-fold", tmp_path, {10.0: T}, T + 5.0, quick_duration_s=T + 4.0)
    assert scenario_cli.main([str(path), "--quick", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["scenario"] == "deform-quad-fold"
    assert doc["transport"] == "mavlink" and doc["ticks"] == round((T + 4.0) * 1000)              # --quick's length
    floors = {m: b for n, m, b, op in runner.floors_for(doc["state_source"]) if n == "deform-quad-fold"}
    assert doc["state_source"] == "estimated"                                                    # the default
    assert doc["metrics"]["pos_dev_max_m"] < floors["pos_dev_max_m"]                             # the scenario's floors
    assert doc["metrics"]["att_dev_max_deg"] < floors["att_dev_max_deg"]
    assert isinstance(doc["deadline_misses"], int)


@pytest.mark.slow
@needs_mavlink
@pytest.mark.skipif(not kernels_available("fixed"), reason="fixed-point kernels (cext._kernels_fixed) not built")
@pytest.mark.parametrize("name", ["position-step", "wind-4", "eso-disturbance", "pruning-force"])
def test_fixed_point_floors_through_mavlink_lockstep(name):
    r = runner.run_scenario(name, kernels="fixed", transport="mavlink")
    checks = runner.floor_checks(r)
    assert checks and all(ok for *_, ok in checks), checks
