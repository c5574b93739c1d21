"""FlightCore: parameter table, presets, validation of commands, arming, and the per-tick contract."""
from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest

from firmware_py import params as P
from prunefc.airframe import load_airframe
from prunefc.conventions import FLAG_DISARMED, SETPOINT_ATTITUDE, SETPOINT_POSITION
from prunefc.geometry import MIN_SINGULAR_VALUE, min_singular_value, wrench_map_for

kernels = pytest.importorskip("cext._kernels", reason="cext not built (make setup)")
from firmware_py.core import FlightCore  # noqa: E402

AF = load_airframe("paper")
F32 = np.float32


def hover_meas(z: float = -3.0, folds=(0.0, 0.0, 0.0, 0.0)):
    return (np.array([0.0, 0.0, z], F32), np.zeros(3, F32), np.array([1, 0, 0, 0], F32), np.zeros(3, F32),
            np.full(4, AF.arm_length_nominal, F32), np.asarray(folds, F32))


# ------------------------------------------------------------------ parameter table
def test_names_fit_mavlink_and_defaults_in_range():
    assert len(P.PARAMS) == len({p.name for p in P.PARAMS.values()})
    for p in P.PARAMS.values():
        assert 1 <= len(p.name) <= 16, p.name
        assert p.name == p.name.upper() and p.name.isascii()
        assert p.min <= p.default <= p.max, p.name
        assert p.valid(p.default)
        assert p.unit and p.description and p.field


def test_paper_preset_is_table3_as_printed():
    v = P.preset("paper")
    printed = {  # Table 3 columns x/y, z, phi/theta, psi, row by row
        "TDR": (0.98, 21, 5.81, 0.42), "TDH": (0.001, 0.001, 0.001, 5.1), "DEL": (0.002, 0.004, 0.004, 0.002),
        "B01": (100, 1000, 1000, 100), "B02": (120, 17380, 17380, 350), "B03": (400, 133820, 133820, 710),
        "B0": (1.4, 0.98, 1.84, 0.98),
    }
    for field, (xy, z, att, yaw) in printed.items():
        for ch, val in (("X", xy), ("Y", xy), ("Z", z), ("ROLL", att), ("PTCH", att), ("YAW", yaw)):
            assert v[f"ADRC_{ch}_{field}"] == val, (ch, field)
    for ch, (h, c, r) in {"X": (1, 1.128, 2.11), "ROLL": (1, 7, 4), "YAW": (1, 7, 4)}.items():
        assert (v[f"ADRC_{ch}_NLH"], v[f"ADRC_{ch}_NLC"], v[f"ADRC_{ch}_NLR"]) == (h, c, r)
    assert (v["ADRC_Z_K1"], v["ADRC_Z_K2"]) == (45.9, 25)
    # every paper value is itself a legal parameter value (the table's ranges admit it)
    for name, value in v.items():
        assert P.validate(name, value)[0], name


def test_paper_preset_matches_the_kernels_own_table3():
    """Two independent transcriptions of Table 3 (ours, cext's pfc_params_paper) agree."""
    from firmware_py._adrc import param_vector
    mine = param_vector(kernels, P.preset("paper"), AF, 37.06, (16.38, 16.38, 30.65), 0.2)
    theirs = kernels.paper_params()
    for name, i in kernels.PARAM_INDEX.items():
        ch, _, field = name.partition(".")
        if field in ("k1", "k2") and ch != "z":
            continue                          # unused outside z
        if ch == "z" and field in ("nl_h", "nl_c", "nl_r"):
            continue                          # blank in Table 3 (z uses eq. 35)
        if name in ("tilt_max", "min_up_acc", "guard_min"):
            continue
        assert mine[i] == pytest.approx(theirs[i], rel=1e-6), name


@pytest.mark.parametrize("ch", P.CHANNELS)
def test_tuned_eso_is_bandwidth_parameterised_and_euler_stable(ch):
    """Inside |e| <= delta the effective ESO gains are (3w, 3w^2, w^3): all poles at -w, w h << 1."""
    v = P.preset("tuned")
    d = v[f"ADRC_{ch}_DEL"]
    b1, b2, b3 = v[f"ADRC_{ch}_B01"], v[f"ADRC_{ch}_B02"] / math.sqrt(d), v[f"ADRC_{ch}_B03"] / d**0.75
    w = b1 / 3.0
    assert b2 == pytest.approx(3 * w * w, rel=1e-9)
    assert b3 == pytest.approx(w**3, rel=1e-9)
    h = 0.001
    # forward-Euler ESO matrix on the error dynamics: spectral radius < 1
    a = np.eye(3) + h * np.array([[-b1, 1, 0], [-b2, 0, 1], [-b3, 0, 0]])
    assert max(abs(np.linalg.eigvals(a))) < 1.0
    assert w * h < 0.1


def test_paper_z_eso_effective_gain_is_far_beyond_its_printed_value():
    """Why the tuned preset exists: with delta = 0.004 fal multiplies beta03 by delta^-0.75 ~ 63."""
    v = P.preset("paper")
    d = v["ADRC_Z_DEL"]
    assert v["ADRC_Z_B03"] / d**0.75 > 60 * v["ADRC_Z_B03"]


def test_unknown_preset_is_refused():
    with pytest.raises(ValueError):
        P.preset("nope")


# ------------------------------------------------------------------ set_param / get_param
def test_set_param_validates_and_reaches_the_kernel():
    core = FlightCore(AF)
    assert set(core.param_names()) == set(P.PARAMS)
    assert core.set_param("ADRC_ROLL_B01", 150.0)
    assert core.get_param("ADRC_ROLL_B01") == 150.0
    assert core._adrc.get_param("roll.beta01") == pytest.approx(150.0)
    for bad in (float("nan"), float("inf"), -1.0, 1e12):
        assert not core.set_param("ADRC_ROLL_B01", bad)
        assert core.get_param("ADRC_ROLL_B01") == 150.0
    assert not core.set_param("NO_SUCH_PARAM", 1.0)
    assert not core.set_param("FC_CONTROLLER", 1.5)        # integer parameter
    with pytest.raises(KeyError):
        core.get_param("NO_SUCH_PARAM")


def test_params_argument_accepts_a_preset_name_or_overrides():
    assert FlightCore(AF, params="paper").get_param("ADRC_Z_TDR") == 21.0
    core = FlightCore(AF, params={"ADRC_Z_TDR": 3.0})
    assert core.get_param("ADRC_Z_TDR") == 3.0
    assert core.get_param("ADRC_X_TDR") == P.PARAMS["ADRC_X_TDR"].default
    with pytest.raises(ValueError):
        FlightCore(AF, params={"ADRC_Z_TDR": -3.0})


def test_model_scales_reach_the_kernel_mass_and_inertia():
    core = FlightCore(AF)
    assert core.set_param("FC_MASS_SCALE", 1.2)
    assert core._adrc.get_param("mass") == pytest.approx(AF.total_mass * 1.2, rel=1e-6)
    assert core.set_param("FC_INERT_SCALE", 0.8)
    assert core._adrc.get_param("izz") == pytest.approx(AF.nominal_inertia[2] * 0.8, rel=1e-6)


def test_controller_switch_by_parameter():
    core = FlightCore(AF)
    assert core.controller == "adrc"
    assert core.set_param("FC_CONTROLLER", 1)
    assert core.controller == "pid"
    core.arm()
    out = core.tick(0, *hover_meas())
    assert np.all(np.isfinite(out.rotor_speed_cmd)) and out.rotor_speed_cmd.min() > 0


def test_switching_to_an_unbuilt_kernel_is_refused_and_keeps_flying():
    from firmware_py._adrc import controller_class
    try:
        controller_class("fixed")
        pytest.skip("the fixed-point build exists here")
    except ImportError:
        pass
    core = FlightCore(AF)
    core.arm()
    assert not core.set_param("FC_KERNELS", 1)
    assert core.get_param("FC_KERNELS") == 0 and core.kernels == "float32"
    out = core.tick(0, *hover_meas())
    assert np.all(out.rotor_speed_cmd > 0)


@pytest.mark.parametrize("bad", [dict(controller="mpc"), dict(kernels="double")])
def test_constructor_rejects_unknown_names(bad):
    with pytest.raises(ValueError):
        FlightCore(AF, **bad)


# ------------------------------------------------------------------ arming and ticking
@pytest.mark.parametrize("controller", ["adrc", "pid", "lqr"])
def test_disarmed_commands_zero_and_armed_hover_command_is_near_hover_speed(controller):
    core = FlightCore(AF, controller=controller)
    core.set_position_target(0.0, 0.0, -3.0, 0.0)
    out = core.tick(0, *hover_meas())
    assert not core.armed and out.flags & FLAG_DISARMED
    assert np.all(out.rotor_speed_cmd == 0.0)
    core.arm()
    for k in range(50):
        out = core.tick(k * 1000, *hover_meas())
    assert not out.flags & FLAG_DISARMED
    # hovering in place with the model = plant at rest: each rotor near the equal-share speed
    assert np.allclose(out.rotor_speed_cmd, AF.hover_speed, rtol=0.02)
    core.disarm()
    out = core.tick(51_000, *hover_meas())
    assert np.all(out.rotor_speed_cmd == 0.0)


def test_arm_reseeds_the_observers_from_the_measurement():
    core = FlightCore(AF)
    core.set_position_target(1.0, 2.0, -4.0, 0.0)
    core.arm()
    core.tick(0, *hover_meas(z=-4.0))
    z1, z2, z3, u = core.eso_state()
    assert z1[2] == pytest.approx(-4.0, abs=1e-3)
    assert np.all(np.abs(z3) < 1e-2)


def test_tick_reuses_its_output_buffers_and_does_not_grow_memory():
    core = FlightCore(AF)
    core.set_position_target(0.0, 0.0, -3.0, 0.0)
    core.arm()
    meas = hover_meas()
    out = core.tick(0, *meas)
    ids = (id(out), id(out.rotor_speed_cmd), id(out.arm_length_cmd), id(out.fold_cmd))
    for k in range(200):
        core.tick(k * 1000, *meas)
    tracemalloc.start()
    before = tracemalloc.take_snapshot()
    for k in range(5000):
        out = core.tick(k * 1000, *meas)
    after = tracemalloc.take_snapshot()
    tracemalloc.stop()
    grown = sum(s.size_diff for s in after.compare_to(before, "filename") if s.size_diff > 0)
    assert (id(out), id(out.rotor_speed_cmd), id(out.arm_length_cmd), id(out.fold_cmd)) == ids
    assert grown < 4096, f"tick allocated {grown} bytes that stayed alive over 5000 ticks"
    assert out.rotor_speed_cmd.dtype == np.float32


def test_attitude_target_validation():
    core = FlightCore(AF)
    assert core.set_attitude_target(0.1, -0.1, 0.0, 300.0)
    assert core.mode == SETPOINT_ATTITUDE
    assert not core.set_attitude_target(float("nan"), 0.0, 0.0, 300.0)
    assert not core.set_attitude_target(0.0, 0.0, 0.0, -1.0)
    assert not core.set_attitude_target(1.0, 0.0, 0.0, 300.0)      # beyond FC_TILT_MAX (30 deg)
    assert core.setpoint.tolist() == pytest.approx([0.1, -0.1, 0.0, 300.0])
    assert core.set_position_target(0, 0, -2, 0) and core.mode == SETPOINT_POSITION
    assert not core.set_position_target(0, float("inf"), -2, 0)


# ------------------------------------------------------------------ deformation commands
def test_set_deform_accepts_in_range_and_commands_the_servos():
    core = FlightCore(AF)
    ok, reason = core.set_deform(0, 0.22, math.radians(30))
    assert ok, reason
    out = core.tick(0, *hover_meas())
    assert out.arm_length_cmd[0] == pytest.approx(0.22) and out.fold_cmd[0] == pytest.approx(math.radians(30))
    assert np.all(out.arm_length_cmd[1:] == F32(AF.arm_length_nominal)) and np.all(out.fold_cmd[1:] == 0)
    ok, _ = core.set_deform(None, 0.16, math.radians(-20))
    assert ok
    lengths, folds = core.deform_command()
    assert np.allclose(lengths, 0.16) and np.allclose(folds, math.radians(-20))


@pytest.mark.parametrize("args", [
    (0, float("nan"), 0.0), (0, 0.2, float("inf")), (4, 0.2, 0.0), (-1, 0.2, 0.0), (True, 0.2, 0.0),
    (0, 0.10, 0.0), (0, 0.30, 0.0), (0, 0.2, math.radians(50)), (None, 0.2, math.radians(-46)),
    (0, "x", 0.0),
])
def test_set_deform_refuses_bad_values_and_keeps_state(args):
    core = FlightCore(AF)
    before = core.deform_command()
    ok, reason = core.set_deform(*args)
    assert not ok and reason
    after = core.deform_command()
    assert np.array_equal(before[0], after[0]) and np.array_equal(before[1], after[1])


def test_set_deform_refuses_the_singular_configuration():
    """alpha = (0, 90, 0, 90) deg, the paper's own singular point, reached in steps that are each in range."""
    core = FlightCore(AF)
    d = math.radians(45)
    assert core.set_deform(0, 0.2, d)[0]
    assert core.set_deform(1, 0.2, -d)[0]
    assert core.set_deform(2, 0.2, d)[0]
    target_sv = min_singular_value(wrench_map_for(AF, [0.2] * 4, [d, -d, d, -d]), AF.arm_length_nominal)
    assert target_sv < MIN_SINGULAR_VALUE            # independent oracle: the SVD says singular
    ok, reason = core.set_deform(3, 0.2, -d)
    assert not ok and "ill-conditioned" in reason
    assert core.deform_command()[1][3] == 0.0


def test_guard_threshold_matches_the_svd_everywhere_on_a_sweep():
    """Accept/refuse agrees with the shared SVD guard on a random sweep of whole-vehicle commands."""
    rng = np.random.default_rng(7)
    for _ in range(200):
        core = FlightCore(AF, controller="pid")
        lengths = rng.uniform(AF.arm_length_min, AF.arm_length_max, 4)
        folds = rng.choice([-1, 1], 4) * rng.uniform(math.radians(35), math.radians(45), 4)
        ok_all, _ = core.check_arm_state(lengths, folds)
        sv = min_singular_value(wrench_map_for(AF, lengths, folds), AF.arm_length_nominal)
        assert ok_all == (sv >= MIN_SINGULAR_VALUE)


def test_core_speaks_the_c_kernels_numbers():
    """The core's setpoint kinds and flag bits (prunefc.conventions, so that it imports without
    the build) are the compiled kernels' own, for the C tick and for a baseline alike."""
    for controller in ("adrc", "pid"):
        core = FlightCore(AF, controller=controller)
        assert core.mode == kernels.MODE_POSITION
        assert core.tick(0, *hover_meas()).flags & kernels.FLAG_DISARMED
        assert core.set_attitude_target(0.0, 0.0, 0.0, 300.0) and core.mode == kernels.MODE_ATTITUDE


# ------------------------------------------------------------------ the baselines as C kernels
def _baseline_twin(controller: str):
    """The cext kernel FlightCore should be flying, built independently from the airframe and preset."""
    from firmware_py.lqr import HoverLQR
    model = dict(dt=0.001, mass=AF.total_mass, g=AF.g, inertia=np.asarray(AF.nominal_inertia), kf=AF.kf,
                 km=AF.km, speed_min=AF.speed_min, speed_max=AF.speed_max, lever_ref=AF.arm_length_nominal)
    values = P.preset("tuned")
    if controller == "pid":
        return kernels.PidKernel(model, values)
    design = HoverLQR(AF.total_mass, np.asarray(AF.nominal_inertia), AF.g, 0.001)
    design.set_gains(values)
    return kernels.LqrKernel(model, design)


def _moving_meas(k: int):
    """A measurement that moves (so integrators, D terms and flags all change), float32."""
    t = k * 0.001
    q = np.array([math.cos(0.02 * math.sin(t)), 0.02 * math.sin(3 * t), -0.015, 0.3 * math.sin(t)], F32)
    q /= np.linalg.norm(q)
    return (np.array([0.1 * math.sin(t), -0.2, -3.0 + 0.1 * t], F32), np.array([0.2, -0.1, 0.05], F32),
            q.astype(F32), np.array([0.01, -0.02, 0.03], F32), np.full(4, AF.arm_length_nominal, F32),
            np.array([0.0, 0.2 * min(t, 1.0), 0.0, 0.0], F32))


@pytest.mark.parametrize("controller", ["pid", "lqr"])
def test_baseline_flies_the_c_kernel_bit_for_bit(controller):
    """FlightCore's baseline is the float32 C kernel (cext PidKernel / LqrKernel): its commands are
    the independently built kernel's bit for bit, through a position step, an attitude segment and
    a re-arm; the outputs are views onto the kernel's struct (nothing copied per tick)."""
    core = FlightCore(AF, controller=controller)
    twin = _baseline_twin(controller)
    assert core.out.rotor_speed_cmd.base is not None and core.out.rotor_speed_cmd.dtype == F32
    core.set_position_target(1.0, -0.5, -4.0, 3.0)
    twin.set_position_target(1.0, -0.5, -4.0, 3.0)
    core.arm()
    twin.reset()
    twin.set_armed(True)
    for k in range(600):
        if k == 300:
            assert core.set_attitude_target(0.05, -0.04, 0.3, 380.0)
            twin.set_attitude_target(0.05, -0.04, 0.3, 380.0)
        if k == 450:
            core.disarm()
            twin.set_armed(False)
        if k == 460:
            core.arm()
            twin.reset()
            twin.set_armed(True)
        meas = _moving_meas(k)
        out = core.tick(k * 1000, *meas)
        flags = twin.tick(*meas)
        assert out.flags == flags
        np.testing.assert_array_equal(out.rotor_speed_cmd, twin.rotor_cmd)
        np.testing.assert_array_equal(out.wrench, twin.wrench)
        np.testing.assert_array_equal(out.att_ref, twin.att_ref)
    assert core._baseline.armed and not out.flags & FLAG_DISARMED


def test_controller_switches_in_flight_and_back():
    """ADRC -> PID -> LQR -> ADRC while armed and hovering: every switch keeps commanding the hover
    (a fresh controller from the next measurement), the outputs follow the new kernel."""
    core = FlightCore(AF)
    core.set_position_target(0.0, 0.0, -3.0, 0.0)
    core.arm()
    t = 0
    for value, name in ((1, "pid"), (2, "lqr"), (0, "adrc"), (2, "lqr")):
        for _ in range(100):
            out = core.tick(t, *hover_meas())
            t += 1000
        assert core.set_param("FC_CONTROLLER", value) and core.controller == name
        assert core.armed
        for _ in range(100):
            out = core.tick(t, *hover_meas())
            t += 1000
        assert not out.flags & FLAG_DISARMED
        assert np.allclose(out.rotor_speed_cmd, AF.hover_speed, rtol=0.02), name
        target = core._adrc if core._adrc is not None else core._baseline
        assert out.rotor_speed_cmd is target.rotor_cmd
    # a switch while disarmed stays disarmed
    core.disarm()
    assert core.set_param("FC_CONTROLLER", 1)
    assert core.tick(t, *hover_meas()).flags & FLAG_DISARMED


@pytest.mark.parametrize("controller", ["pid", "lqr"])
def test_model_scales_reach_the_baseline_kernel_in_place(controller):
    """FC_MASS_SCALE / FC_INERT_SCALE reach the baseline's model between ticks with its integrators
    kept (the LQR's K re-solved for the new model); the result is the twin built on that model."""
    core = FlightCore(AF, controller=controller)
    core.set_position_target(0.5, 0.0, -3.0, 0.0)
    core.arm()
    for k in range(200):
        core.tick(k * 1000, *_moving_meas(k))
    ints = (core._baseline.vel_int if controller == "pid" else core._baseline.pos_int).copy()
    assert np.abs(ints).max() > 0
    assert core.set_param("FC_MASS_SCALE", 1.2) and core.set_param("FC_INERT_SCALE", 0.8)
    b = core._baseline
    assert b.params[1] == F32(AF.total_mass * 1.2)                    # pfc_base_model_t.mass
    np.testing.assert_array_equal(b.params[3:6], (np.asarray(AF.nominal_inertia) * 0.8).astype(F32))
    kept = b.vel_int if controller == "pid" else b.pos_int
    if controller == "pid":
        np.testing.assert_array_equal(kept, ints)
    else:
        np.testing.assert_array_equal(kept, np.clip(ints, -b.pos_int_max, b.pos_int_max).astype(F32))
        from firmware_py.lqr import HoverLQR
        design = HoverLQR(AF.total_mass * 1.2, np.asarray(AF.nominal_inertia) * 0.8, AF.g, 0.001)
        design.set_gains(core.params())
        np.testing.assert_array_equal(b.K, design.k.astype(F32))
        assert b.thrust_hover == pytest.approx(AF.total_mass * 1.2 * AF.g, rel=1e-6)


def test_baseline_gains_reach_the_kernel():
    core = FlightCore(AF, controller="pid")
    assert core.set_param("PID_RATE_P", 9.0) and core._baseline.get_param("rate_p") == F32(9.0)
    assert core.set_param("FC_TILT_MAX", 0.4)
    assert core._baseline.get_param("tan_tilt_max") == pytest.approx(math.tan(0.4), rel=1e-6)
    core = FlightCore(AF, controller="lqr")
    k0 = core._baseline.K.copy()
    assert core.set_param("LQR_Q_XY", 10.0)
    assert not np.array_equal(core._baseline.K, k0)
    np.testing.assert_array_equal(core._baseline.K, core._design.k.astype(F32))
    k1 = core._baseline.K.copy()
    assert core.set_param("ADRC_Z_B01", 150.0)              # not the LQR's: K untouched
    np.testing.assert_array_equal(core._baseline.K, k1)


def test_baseline_ignores_the_kernels_arithmetic():
    """The baselines exist in float32 only: FC_KERNELS set while one flies is stored, the baseline
    keeps flying (its integrators too), and the ADRC picks the value up at the next switch."""
    core = FlightCore(AF, controller="pid")
    core.set_position_target(0.5, 0.0, -3.0, 0.0)
    core.arm()
    for k in range(100):
        core.tick(k * 1000, *_moving_meas(k))
    before = core._baseline
    ints = before.vel_int.copy()
    assert core.set_param("FC_KERNELS", 1) and core.get_param("FC_KERNELS") == 1
    assert core._baseline is before and np.array_equal(before.vel_int, ints)
    core2 = FlightCore(AF, controller="lqr", kernels="fixed")
    assert type(core2._baseline).__name__ == "LqrKernel"
