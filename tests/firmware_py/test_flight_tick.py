"""The control task's C body (``cext._kernels.FlightTick``) against the two-call path it replaces.

The oracle is the Python path the firmware and the in-process loop keep: ``FlightCore.estimate``
then ``FlightCore.tick`` on the estimate, the rotor codec of ``prunefc.hilcodec`` (numpy:
``encode_rotor_controls`` / ``decode_rotor_controls``), and the two ``Framer`` encoders of the
actuator frames.  Everything is compared bit for bit, on a real plant with its sensor models, for
the three controllers; then two whole firmwares, one on each path, are fed the same HIL stream and
must send the same bytes.
"""
from __future__ import annotations

import socket

import numpy as np
import pytest

from firmware_py import core as core_mod
from firmware_py.core import FlightCore
from firmware_py.sensing import SensorInput
from prunefc import hilcodec
from prunefc.airframe import load_airframe
from prunefc.dialect import mavlink

kernels = pytest.importorskip("cext._kernels")
if not hasattr(kernels, "FlightTick"):
    pytest.skip("cext._kernels without FlightTick (an old build)", allow_module_level=True)

F32 = np.float32


def _stream(airframe, seed: int, ticks: int):
    """(time, readings, encoder) of a plant that a reference core flies; yields before each plant step and
    takes the rotor commands back through ``send``."""
    from sim_bridge.encoders import SensorEncoder
    from sim_bridge.hil import make_sensors
    from sim_bridge.plant import Plant

    plant = Plant(airframe, dt=0.001, seed=seed)
    plant.set_wind(steady_ned=(1.0, -0.5, 0.0), w20=3.0)
    plant.reset(position_ned=(0.0, 0.0, -2.0), on_ground=False)
    suite = make_sensors(airframe, None, seed, 2.0)        # twice the noise: more of the estimator's gates
    suite.reset(plant)
    enc = SensorEncoder(mavlink())
    for _ in range(ticks):
        r = suite.sample(plant)
        cmd = yield plant.time_usec, enc.wire_fields(r)
        plant.step(*cmd)


@pytest.mark.parametrize("controller", ["adrc", "pid", "lqr"])
def test_flight_tick_is_estimate_then_tick_bit_for_bit(controller):
    af = load_airframe("paper")
    ref, fast = FlightCore(af, controller=controller), FlightCore(af, controller=controller)
    s_ref, s_fast = SensorInput(), SensorInput()
    s_ref.bind(ref.estimator.sens)
    s_fast.bind(fast.estimator.sens)
    nav = np.zeros(21, dtype=F32)
    ft = fast.bind_flight_tick(nav, s_fast.enc_lengths, s_fast.enc_folds)
    assert ft is not None and fast.flight_tick is ft
    for c in (ref, fast):
        c.set_position_target(0.5, -0.25, -2.5, 0.3)
        c.arm()
    gen = _stream(af, 7, 3000)
    t, fields = next(gen)
    speed_max = af.speed_max
    moved = 0
    for k in range(3000):
        if k == 1500:      # a fold mid-flight: the allocation changes under both
            for c in (ref, fast):
                assert c.set_deform(1, 0.2, 0.4)[0]
        for msgid, f in fields:
            s_ref.feed(msgid, f)
            s_fast.feed(msgid, f)
        est = ref.estimate(t, s_ref)
        meas = hilcodec.measurement_from_plant(est.pos, est.vel, est.quat, est.omega, s_ref.enc_lengths,
                                               s_ref.enc_folds)
        out_ref = ref.tick(t, *meas)
        ref_cmd = out_ref.rotor_speed_cmd.copy()
        ref_flags = int(out_ref.flags)
        vals = fast.fast_estimate(t, s_fast)
        assert s_fast.updated == 0 and s_ref.updated == 0
        assert nav[:13].tobytes() == est.navigation.tobytes(), f"tick {k}: the estimate"
        assert nav[13:].tobytes() == s_ref.enc_lengths.tobytes() + s_ref.enc_folds.tobytes()
        assert vals == est.navigation[:10].tolist()
        assert ft.healthy == est.healthy
        out_fast = fast.fast_tick()
        assert out_fast.rotor_speed_cmd.tobytes() == ref_cmd.tobytes(), f"tick {k}: rotor commands"
        assert int(out_fast.flags) == ref_flags
        controls = hilcodec.encode_rotor_controls(ref_cmd, speed_max)
        assert ft.controls.tobytes() == controls.tobytes()
        assert ft.speeds.tobytes() == hilcodec.decode_rotor_controls(controls, speed_max).tobytes()
        moved += bool(np.any(ref_cmd != ref_cmd[0]))
        lengths, folds = hilcodec.arm_commands(out_ref.arm_length_cmd, out_ref.fold_cmd)
        try:
            t, fields = gen.send((ft.speeds.tolist(), lengths, folds))
        except StopIteration:
            break
    assert moved > 100          # the rotors did differ from each other: a flight, not a constant


def test_the_codec_edge_cases_match_numpy():
    """Rotor commands NaN, infinite, negative, -0.0, above the top speed and denormal: the controls and
    decoded speeds are numpy's, bit for bit (the controller's output struct is written directly)."""
    af = load_airframe("paper")
    core = FlightCore(af)
    s = SensorInput()
    s.bind(core.estimator.sens)
    ft = core.bind_flight_tick(np.zeros(13, dtype=F32), s.enc_lengths, s.enc_folds)
    ctl = core._adrc
    cases = [np.nan, np.inf, -np.inf, -1.0, -0.0, 0.0, 1e-42, af.speed_max, af.speed_max * 1.5, 123.456]
    rng = np.random.default_rng(3)
    for _ in range(200):
        cmd = np.array(rng.choice(cases, 4), dtype=F32)
        ctl.output_buffer[0:4] = cmd
        ft.encode()
        controls = hilcodec.encode_rotor_controls(cmd, af.speed_max)
        assert ft.controls.tobytes() == controls.tobytes()
        assert ft.speeds.tobytes() == hilcodec.decode_rotor_controls(controls, af.speed_max).tobytes()


def test_flight_tick_refuses_what_it_cannot_run():
    af = load_airframe("paper")
    core = FlightCore(af)
    est, ctl = core.estimator.kernel, core._adrc
    buf4 = np.zeros(4, dtype=F32)

    class Counting(kernels.AdrcController):       # a subclass may add to its tick: its own tick must run
        pass

    with pytest.raises(TypeError):
        kernels.FlightTick(est, Counting(), af.speed_max, np.zeros(13, F32), buf4, buf4)
    with pytest.raises(ValueError):
        kernels.FlightTick(est, ctl, 0.0, np.zeros(13, F32), buf4, buf4)
    with pytest.raises(ValueError):
        kernels.FlightTick(est, ctl, af.speed_max, np.zeros(12, F32), buf4, buf4)
    with pytest.raises(ValueError):
        kernels.FlightTick(est, ctl, af.speed_max, np.zeros(13, F32), np.zeros(3, F32), buf4)


def test_the_core_rebinds_its_flight_tick_with_the_controller():
    af = load_airframe("paper")
    core = FlightCore(af)
    s = SensorInput()
    s.bind(core.estimator.sens)
    first = core.bind_flight_tick(np.zeros(21, F32), s.enc_lengths, s.enc_folds)
    assert first.controller is core._adrc and first.estimator is core.estimator.kernel
    assert core.set_param("FC_CONTROLLER", 1.0)                       # the PID
    assert core.flight_tick is not first and core.flight_tick.controller is core._baseline
    assert core.set_param("FC_CONTROLLER", 0.0)
    assert core.flight_tick.controller is core._adrc
    if core.set_param("FC_KERNELS", 1.0):                             # fixed point, where it is built
        ft = core.flight_tick
        assert ft is None or type(ft.controller) is kernels.AdrcController


# ------------------------------------------------------------------------------- the firmware on both paths
def _firmware(controller: str, c_path: bool, monkeypatch):
    from firmware_py import app

    with monkeypatch.context() as mp:
        if not c_path:
            mp.setattr(app, "make_sensor_input", SensorInput)
            mp.setattr(core_mod.FlightCore, "bind_flight_tick", lambda self, *a: None)
        sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sink.bind(("127.0.0.1", 0))
        fw = app.Firmware(app.FirmwareConfig(gcs_port=0, api_port=0, gcs_remote=sink.getsockname(),
                                             api_remote=sink.getsockname(), quiet=True, controller=controller))
    assert (fw.core.flight_tick is not None) == c_path
    plant_end, fw_end = socket.socketpair()
    fw_end.setblocking(False)
    plant_end.setblocking(False)
    fw.hil.sock = fw_end
    return fw, plant_end, sink


@pytest.mark.parametrize("controller", ["adrc", "lqr"])
def test_a_firmware_on_the_c_body_sends_the_bytes_of_one_on_the_python_path(controller, monkeypatch):
    from prunefc.mavwire import Scanner
    from sim_bridge.encoders import SensorEncoder, StateEncoder
    from sim_bridge.hil import make_sensors
    from sim_bridge.plant import Plant

    m = mavlink()
    af = load_airframe("paper")
    pair = [_firmware(controller, True, monkeypatch), _firmware(controller, False, monkeypatch)]
    plant = Plant(af, dt=0.001, seed=5)
    plant.set_wind(steady_ned=(0.5, 0.5, 0.0), w20=2.0)
    plant.reset(position_ned=(0.0, 0.0, -2.0), on_ground=False)
    suite = make_sensors(af, None, 5, 1.0)
    suite.reset(plant)
    states, sensors = StateEncoder(m), SensorEncoder(m)
    scanner = Scanner((m.MAVLink_hil_actuator_controls_message, m.MAVLink_prunefc_hil_arm_controls_message))
    try:
        sent_frames = 0
        for k in range(2500):
            data = states.frames(plant) + sensors.frames(suite.sample(plant))
            got = []
            for fw, plant_end, _ in pair:
                plant_end.send(data)
                fw._poll_hil(0)
                fw._on_hil_messages()
                if k == 0:
                    assert fw.vehicle.arm().ok
                try:
                    got.append(plant_end.recv(65536))
                except BlockingIOError:
                    got.append(b"")
            assert got[0] == got[1], f"tick {k}: the two firmwares sent different frames"
            for fw, _, _ in pair:
                if k == 600:
                    assert fw.vehicle.deform(1, 0.2, 20.0).ok
                if k == 1200:
                    assert fw.vehicle.position_setpoint(1.0, -0.5, -2.5, 0.0, (True,) * 4).ok
            cmd = hilcodec.rotor_commands([0.0] * 4, af.speed_max)
            lengths, folds = plant.arm_lengths, plant.fold_angles
            for msgid, _s, _c, f in scanner.feed(got[0]):
                if msgid == m.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS:
                    cmd = hilcodec.rotor_commands(f[2:6], af.speed_max)
                    sent_frames += 1
                else:
                    lengths, folds = f[1:5], f[5:9]
            plant.step(cmd, lengths, folds)
        assert sent_frames >= 2400
        a, b = pair[0][0], pair[1][0]
        assert a.state.vector.tobytes() == b.state.vector.tobytes()
        assert a.vehicle.armed and a.vehicle.pos == b.vehicle.pos
        assert abs(plant.position_ned[2] + 2.0) < 1.0     # flown, not fallen
    finally:
        for fw, plant_end, sink in pair:
            fw.close()
            plant_end.close()
            sink.close()
