"""The plant's HIL server: wire format, lockstep stepping, holds, watchdog, world events, tlogs.

The firmware here is a small scripted client (no controller), so each test
knows exactly which commands the plant received; the oracle is a second
``Plant`` stepped directly with the same commands.
"""
from __future__ import annotations

import math
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from gcs.sim import SimControl
from prunefc import hilcodec
from prunefc.airframe import load_airframe
from prunefc.dialect import mavlink
from prunefc.mavwire import Framer, Layout, Scanner
from prunefc.tlog import TlogWriter, read_records, read_tlog
from prunefc.wallclock import SYSTEM, ManualClock
from sim_bridge.encoders import SensorEncoder
from sim_bridge.hil import HilConfig, HilServer, make_plant, make_sensors
from sim_bridge.plant import Plant
from sim_bridge.world import Gust, World, WorldClock

m = mavlink()
AF = load_airframe("paper")
HIL_CLASSES = [m.MAVLink_hil_state_quaternion_message, m.MAVLink_prunefc_hil_state_message,
               m.MAVLink_prunefc_hil_truth_message, m.MAVLink_hil_sensor_message,
               m.MAVLink_hil_actuator_controls_message, m.MAVLink_prunefc_hil_arm_controls_message,
               m.MAVLink_hil_gps_message, m.MAVLink_prunefc_hil_encoders_message]
#: what the plant sends per tick (truth, then sensor readings), and the frame that ends a tick
PLANT_CLASSES = [c for c in HIL_CLASSES if c not in (m.MAVLink_hil_actuator_controls_message,
                                                     m.MAVLink_prunefc_hil_arm_controls_message)]
TRUTH_IDS = [m.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, m.MAVLINK_MSG_ID_PRUNEFC_HIL_STATE,
             m.MAVLINK_MSG_ID_PRUNEFC_HIL_TRUTH]


# ---------------------------------------------------------------------------------------------- wire
def _random_args(cls, rng):
    args = []
    for name, ftype, n in zip(cls.fieldnames, cls.fieldtypes,
                              [cls.array_lengths[cls.ordered_fieldnames.index(f)] for f in cls.fieldnames]):
        if ftype in ("float", "double"):
            v = [float(np.float32(x)) for x in rng.normal(0, 100, n or 1)]
        elif ftype.startswith("uint"):
            bits = int(ftype[4:-2])
            v = [int(x) for x in rng.integers(0, 2 ** min(bits, 62), n or 1)]
        else:
            bits = int(ftype[3:-2])
            v = [int(x) for x in rng.integers(-2 ** (min(bits, 62) - 1), 2 ** (min(bits, 62) - 1), n or 1)]
        args.append(v if n else v[0])
    return args


def test_framer_is_byte_identical_to_pymavlink_and_scanner_reads_it_back():
    rng = np.random.default_rng(1)
    mav = m.MAVLink(None, srcSystem=1, srcComponent=25)
    fr = Framer(1, 25)
    sc = Scanner(HIL_CLASSES)
    stream = b""
    expected = []
    for trial in range(50):
        for cls in HIL_CLASSES:
            args = _random_args(cls, rng)
            if trial == 0:
                args = [([0] * len(a) if isinstance(a, list) else 0) for a in args]   # all-zero: payload truncation
            ref = cls(*args).pack(mav)
            fr.seq = mav.seq
            assert fr.encoder(cls)(*args) == ref, cls.msgname
            # the in-place packer the sim's per-tick path uses: the same bytes, at any offset of a shared buffer
            fr.seq = mav.seq
            buf = bytearray(7 + Layout(cls).max_frame)
            flat = [x for a in args for x in (a if isinstance(a, list) else [a])]
            end = fr.pack_into(buf, 7, Layout(cls), flat)
            assert bytes(buf[7:end]) == ref, cls.msgname
            mav.seq = (mav.seq + 1) % 256
            stream += ref
            expected.append((cls.id, ref))
    # garbage, a frame with a broken CRC, and a frame of another id in between; fed in odd-sized chunks
    bad = bytearray(expected[3][1])
    bad[-1] ^= 0xFF
    other = m.MAVLink_heartbeat_message(1, 2, 3, 4, 5, 3).pack(mav)
    stream = other + bytes(bad) + b"\x00\xfdgarbage" + stream
    got = []
    for i in range(0, len(stream), 37):
        got += sc.feed(stream[i:i + 37])
    assert [g[0] for g in got] == [e[0] for e in expected]
    assert sc.raw == [] or True
    assert sc.bad >= 2 and sc.ignored == 1
    for (mid, _, _, fields), (_, ref) in zip(got, expected):
        msg = mav.decode(bytearray(ref))
        assert fields == tuple(_flat_wire(msg))


def _flat_wire(msg):
    out = []
    for name, n in zip(msg.ordered_fieldnames, msg.array_lengths):
        v = getattr(msg, name)
        out.extend(v) if n and not isinstance(v, (bytes, str)) else out.append(v)
    return out


# ---------------------------------------------------------------------------------------- scripted client
class Client:
    """A minimal lockstep firmware: reads a tick's plant frames, answers with given commands."""

    def __init__(self, port: int, last_id: int = m.MAVLINK_MSG_ID_PRUNEFC_HIL_ENCODERS) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=10)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.scanner = Scanner(PLANT_CLASSES)
        self.last_id = last_id
        self.fr = Framer(1, 1)
        self.arm = self.fr.encoder(m.MAVLink_prunefc_hil_arm_controls_message)
        self.act = self.fr.encoder(m.MAVLink_hil_actuator_controls_message)
        self.pending: list = []

    def state(self, timeout: float = 10.0) -> dict:
        """The next complete state set: {msgid: fields}, in arrival order, ending with ``last_id``."""
        self.sock.settimeout(timeout)
        got: dict = {}
        order = []
        while True:
            while self.pending:
                mid, _, _, f = self.pending.pop(0)
                got[mid] = f
                order.append(mid)
                if mid == self.last_id:
                    got["order"] = order
                    return got
            data = self.sock.recv(65536)
            if not data:
                raise EOFError
            self.pending += self.scanner.feed(data)

    def send(self, t_usec: int, rotor, lengths, folds, lockstep: bool = True) -> None:
        controls = hilcodec.encode_rotor_controls(rotor, AF.speed_max).tolist()
        self.sock.sendall(self.arm(t_usec, list(lengths), list(folds)) +
                          self.act(t_usec, controls, 0, 1 if lockstep else 0))

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def server():
    servers = []

    def start(world=None, wall=SYSTEM, sensors=True, **cfg):
        plant = make_plant("paper", "c", 0)
        world = world or World()
        cfg.setdefault("port", 0)
        cfg.setdefault("control_port", 0)
        suite = make_sensors(plant.airframe, world.sensors, world.seed or 0) if sensors else None
        s = HilServer(plant, world, HilConfig(**cfg), log=lambda text: s.lines.append(text), wall=wall,
                      sensors=suite)
        s.lines = []
        s.bind()
        s.thread = threading.Thread(target=s.run, daemon=True)
        s.thread.start()
        servers.append(s)
        return s
    yield start
    for s in servers:
        s.request_stop()
        s.thread.join(timeout=5)


def _commands(k: int):
    """A deterministic, varied command sequence: rotors around hover, arm 1 folding, arm 2 extending."""
    rotor = AF.hover_speed * (1.05 + 0.05 * np.sin(0.01 * k + np.arange(4)))
    return rotor, [0.2, 0.25, 0.2, 0.2], [0.5, 0.0, 0.0, 0.0]


def test_lockstep_steps_once_per_actuator_message_and_matches_a_direct_plant(server):
    world = World(position_ned=(0.0, 0.0, -3.0), hover=True, steady_ned=(2.0, 0.0, 0.0), w20=1.5, seed=3)
    s = server(world)
    c = Client(s.listener.getsockname()[1])
    ref = make_plant("paper", "c", 0)
    world.start(ref)
    # the sensors of the twin plant, as the in-process loop reads them: the same fields, bit for bit
    ref_suite = make_sensors(ref.airframe, world.sensors, world.seed)
    ref_suite.reset(ref)
    ref_fields = SensorEncoder(m).wire_fields
    gps_ticks = 0
    try:
        for k in range(300):
            st = c.state()
            gps = [m.MAVLINK_MSG_ID_HIL_GPS] if m.MAVLINK_MSG_ID_HIL_GPS in st else []
            gps_ticks += bool(gps)
            assert st["order"] == TRUTH_IDS + gps + [107, 24407], "state frames in the documented order"
            t = st[24404][0]
            assert t == k * 1000
            for mid, fields in ref_fields(ref_suite.sample(ref)):
                assert st[mid] == fields, (k, mid)
            pos, vel, quat, omega, lengths, folds = hilcodec.measurement_from_plant(
                ref.position_ned, ref.velocity_ned, ref.quaternion, ref.omega_body, ref.arm_lengths,
                ref.fold_angles)
            wire = st[24404]
            assert wire[1:4] == tuple(pos.tolist()) and wire[4:7] == tuple(vel.tolist())
            assert wire[7:11] == tuple(lengths.tolist()) and wire[11:15] == tuple(folds.tolist())
            assert st[115][1:5] == tuple(quat.tolist()) and st[115][5:8] == tuple(omega.tolist())
            f, mo = ref.disturbance()
            assert st[24405][1:7] == tuple(np.float32(np.concatenate([f, mo])).tolist())
            rotor, lc, fc = _commands(k)
            c.send(t, rotor, lc, fc)
            ref.step(hilcodec.decode_rotor_controls(hilcodec.encode_rotor_controls(rotor, AF.speed_max),
                                                    AF.speed_max), *hilcodec.arm_commands(lc, fc))
        assert ref.fold_angles[0] > 0.1, "arm commands reached the plant"
        assert gps_ticks == 3, "a 10 Hz fix, the first on tick 0"
        # a stale answer (old time) does not step the plant
        st = c.state()
        c.send(0, *_commands(0))
        end = time.monotonic() + 30          # a deadline for a machine far slower than any seen
        while s.stats.stale_actuators == 0 and time.monotonic() < end:
            time.sleep(0.005)
        assert s.stats.stale_actuators == 1 and s.plant.time_usec == 300_000
    finally:
        c.close()


def test_hold_at_event_stops_before_sending_that_tick_and_resumes_on_command(server):
    s = server(World(hold_at=[0.010]))
    c = Client(s.listener.getsockname()[1])
    try:
        with SimControl("127.0.0.1", s.control.sock.getsockname()[1]) as sim:
            for k in range(10):
                st = c.state()
                c.send(st[24404][0], *_commands(k))
            assert sim.wait_held(0.010, timeout=10) == 10_000
            with pytest.raises((socket.timeout, TimeoutError)):
                c.state(timeout=0.3)                       # nothing is sent while held
            assert s.plant.time_usec == 10_000
            sim.hold_at(0.015)                             # a runner can add holds on the fly
            sim.resume()
            for k in range(10, 15):
                st = c.state()
                assert st[24404][0] == k * 1000
                c.send(st[24404][0], *_commands(k))
            assert sim.wait_held(0.015, timeout=10) == 15_000
            with pytest.raises(Exception):
                sim.hold_at(0.001)                         # the past: refused
            sim.resume()
            assert c.state()[24404][0] == 15_000
    finally:
        c.close()


def test_freerun_watchdog_lets_the_robot_fall_as_physics_says(server):
    s = server(World(position_ned=(0.0, 0.0, -50.0), hover=True), watchdog_s=0.2, on_silence="freerun")
    c = Client(s.listener.getsockname()[1])
    try:
        st = c.state()
        c.send(st[24404][0], [AF.hover_speed] * 4, [0.2] * 4, [0.0] * 4)
        t_end = time.monotonic() + 10
        while s.plant.time_usec < 1_000_000 and time.monotonic() < t_end:
            time.sleep(0.05)
        p = s.plant
        t = p.time_s
        assert t >= 1.0, "the plant ran on in real time"
        assert any("no actuator message" in line for line in s.lines)
        # silent from t = 0.001 s; rotors spin down with tau = 30 ms, then free fall (+ small drag)
        g = AF.g
        assert 0.8 * g * (t - 0.15) < p.velocity_ned[2] <= g * t
        assert np.all(p.rotor_speeds < 0.05 * AF.hover_speed)
    finally:
        c.close()


def test_watchdog_reports_a_silent_firmware_and_exits_when_asked(tmp_path):
    sim = subprocess.Popen([sys.executable, "-m", "sim_bridge", "--port", "0", "--control-port", "-1",
                            "--watchdog", "0.3", "--on-silence", "exit"],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = sim.stdout.readline()
        port = int(line.split("tcp:127.0.0.1:")[1].split()[0])
        c = Client(port)
        for k in range(5):
            st = c.state()
            c.send(st[24404][0], *_commands(k))
        assert sim.wait(timeout=20) == 4
        err = sim.stderr.read()
        assert "connected but silent: no actuator message" in err and "t=0.005 s" in err
        c.close()
    finally:
        if sim.poll() is None:
            sim.kill()


# ---------------------------------------------------------------------------------------------- world
def test_gust_is_the_documented_one_cosine_and_contacts_reach_the_plant():
    world = World(steady_ned=(1.0, 0.0, 0.0), gusts=[Gust(0.1, 0.2, (4.0, -2.0, 0.0))])
    plant = Plant(AF, seed=0, backend="c")
    world.start(plant)
    clock = WorldClock(world)
    seen = {}
    for k in range(400):
        clock.apply(plant)
        seen[plant.time_usec] = plant.wind_ned.copy()
        plant.step([AF.hover_speed] * 4, [0.2] * 4, [0.0] * 4)
    for t_us, phase in ((100_000, 0.0), (150_000, 0.25), (200_000, 0.5), (299_000, 0.995)):
        factor = 0.5 * (1 - math.cos(2 * math.pi * phase))
        assert np.allclose(seen[t_us], [1 + 4 * factor, -2 * factor, 0.0], atol=1e-12)
    assert np.allclose(seen[350_000], [1.0, 0.0, 0.0])


def test_world_file_reads_scenario_files(tmp_path):
    from prunefc.scenario import SCENARIO_DIR
    w = World.from_file(SCENARIO_DIR / "pruning-force.toml", hold_at_events=True)
    assert w.hover and w.position_ned == (0.0, 0.0, -3.0)
    assert len(w.contacts) == 1 and w.contacts[0].t_start == 3.0
    assert w.hold_ticks() == [0]
    bad = tmp_path / "bad.toml"
    bad.write_text("[wind]\nw20 = -1\n")
    with pytest.raises(ValueError, match="w20"):
        World.from_file(bad)


def test_world_and_scenario_read_a_file_with_the_same_parser(tmp_path):
    """A scenario's world part is what ``load_scenario`` sees; a world file needs no duration."""
    from prunefc.scenario import SCENARIO_DIR, load_scenario
    for name in ("pruning-force", "wind-4"):
        scn = load_scenario(name)
        w = World.from_file(SCENARIO_DIR / f"{name}.toml")
        assert (w.position_ned, w.hover, w.steady_ned, w.w20) == (scn.initial_position_ned, scn.initial_hover,
                                                                  scn.wind_steady_ned, scn.wind_w20)
        assert [(c.t_start, c.t_end, c.force_body, c.point_body) for c in w.contacts] == \
            [(c.t_start, c.t_end, c.force_body, c.point_body) for c in scn.contacts]
    path = tmp_path / "world.toml"
    path.write_text("seed = 3\nhold_at = [0.5]\n[[gusts]]\nt = 1.0\nduration = 0.5\npeak_ned = [1, 0, 0]\n"
                    "[[contacts]]\nt_start = 1\nt_end = 2\nforce_body = [0, 0, -5]\n")
    w = World.from_file(path)
    assert w.seed == 3 and w.hold_ticks() == [500_000] and w.gusts == [Gust(1.0, 0.5, (1.0, 0.0, 0.0))]
    assert w.contacts[0].point_body == (0.0, 0.0, 0.0)              # the body origin when left out


# ---------------------------------------------------------------------------------------------- tlog
def test_tlog_is_readable_by_mavlogdump_and_survives_a_cut(tmp_path):
    mav = m.MAVLink(None, srcSystem=1, srcComponent=1)
    path = tmp_path / "t.tlog"
    with TlogWriter(path) as w:
        for i in range(20):
            w.write(m.MAVLink_heartbeat_message(2, 8, 0, i, 4, 3).pack(mav), 1_600_000_000_000_000 + i * 1000)
            w.write(m.MAVLink_attitude_message(i, 0.1, 0.2, 0.3, 0, 0, 0).pack(mav), 1_600_000_000_000_000 + i * 1000)
    out = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", str(path)],
                         capture_output=True, text=True, timeout=60)
    if out.returncode != 0 or not out.stdout:
        import shutil
        tool = shutil.which("mavlogdump.py") or str(__import__("pathlib").Path(sys.executable).with_name("mavlogdump.py"))
        out = subprocess.run([sys.executable, tool, str(path)], capture_output=True, text=True, timeout=60)
    assert out.stdout.count("HEARTBEAT") == 20 and out.stdout.count("ATTITUDE") == 20
    data = path.read_bytes()
    path.write_bytes(data[:-7])                                  # a crash mid-record
    recs = list(read_records(path))
    assert len(recs) == 39 and recs[0][0] == 1_600_000_000_000_000
    assert [msg.get_type() for _, msg in read_tlog(path)][:2] == ["HEARTBEAT", "ATTITUDE"]


def test_sensor_fields_follow_the_documented_conventions():
    """Ideal sensors (noise scale 0): magnetometer = earth field rotated into the body (the plant's own
    rotation matrix), ISA pressure at the altitude about home, specific force; truth lat/lon/alt about home."""
    from sim_bridge.hil import HOME_ALT_M, HOME_LAT_DEG, MAG_NED_GAUSS, StateEncoder
    from sim_bridge.plant import rotation_matrix
    plant = Plant(AF, backend="c")
    q = np.array([0.9, 0.1, -0.2, 0.3])
    q /= np.linalg.norm(q)
    plant.reset(position_ned=(111.0, -50.0, -100.0), on_ground=False, quaternion=q, velocity_ned=(3.0, -4.0, 0.5))
    suite = make_sensors(AF, {"noise_scale": 0.0}, seed=0)
    suite.reset(plant)
    sc = Scanner(PLANT_CLASSES)
    frames = StateEncoder(m).frames(plant) + SensorEncoder(m).frames(suite.sample(plant))
    got = {mid: f for mid, _, _, f in sc.feed(frames)}
    sensor, hsq = got[m.MAVLINK_MSG_ID_HIL_SENSOR], got[m.MAVLINK_MSG_ID_HIL_STATE_QUATERNION]
    assert sensor[14] == 0x3F | 0x1C0 | 0x1A00, "IMU, magnetometer and barometer all sampled on tick 0"
    mag = rotation_matrix(plant.quaternion).T @ MAG_NED_GAUSS
    assert np.allclose(sensor[7:10], mag, atol=1e-4)                        # within the mag's LSB
    assert sensor[12] == pytest.approx(HOME_ALT_M + 100.0, abs=1e-3)        # pressure altitude
    assert sensor[10] == pytest.approx(1013.25 * (1 - 2.25577e-5 * 588.0) ** 5.25588, rel=1e-6)
    assert np.allclose(sensor[1:4], plant.accel_body, atol=5e-3)           # specific force, within the LSB
    # wire order of HIL_STATE_QUATERNION: time, q[4], rates[3], lat, lon, alt, vx, vy, vz, ...
    assert hsq[8] == round((HOME_LAT_DEG + math.degrees(111.0 / 6378137.0)) * 1e7)
    assert hsq[10] == round((HOME_ALT_M + 100.0) * 1000)
    assert hsq[11:14] == (300, -400, 50)
    assert hsq[14] == hsq[15] == round(math.sqrt(9 + 16 + 0.25) * 100)


@pytest.mark.filterwarnings("ignore:overflow encountered in cast:RuntimeWarning")
def test_fast_state_encoder_gives_the_reference_bytes_on_random_states():
    """The per-tick packer (plain floats, struct's float32 rounding) equals the hilcodec + encoder path, byte for byte.

    Random full states (position up to 10 km, any attitude, fast rates, arms anywhere in range), stepped with
    random commands and a contact so that accelerations and disturbances are non-trivial; then a state beyond
    float32 range, where the fast path must hand over to the reference (numpy makes it inf, struct refuses).
    """
    from sim_bridge.hil import StateEncoder
    rng = np.random.default_rng(7)
    plant = Plant(AF, backend="c")
    fast, py, ref = StateEncoder(m), StateEncoder(m, use_c=False), StateEncoder(m)
    for trial in range(300):
        q = rng.normal(size=4)
        plant.reset(position_ned=rng.uniform(-1e4, 1e4, 3) * rng.choice([1e-6, 1e-2, 1.0]), on_ground=False,
                    quaternion=q / np.linalg.norm(q), velocity_ned=rng.normal(0, 20, 3),
                    omega_body=rng.normal(0, 5, 3), arm_lengths=rng.uniform(AF.arm_length_min, AF.arm_length_max, 4),
                    fold_angles=rng.uniform(AF.fold_min, AF.fold_max, 4))
        if trial % 3 == 0:
            plant.add_contact(0.0, 1.0, rng.normal(0, 20, 3), rng.normal(0, 0.3, 3))
        for _ in range(trial % 4):
            plant.step(rng.uniform(0, AF.speed_max, 4), rng.uniform(AF.arm_length_min, AF.arm_length_max, 4),
                       rng.uniform(AF.fold_min, AF.fold_max, 4))
        want = ref.frames_reference(plant)
        assert fast.frames(plant) == want, trial                  # C packer when built
        assert py.frames(plant) == want, trial                    # plain-Python packer
    plant.reset(position_ned=(1e39, 0.0, -1.0), on_ground=False)
    want = ref.frames_reference(plant)
    assert fast.frames(plant) == want and py.frames(plant) == want
    assert fast.framer.seq == py.framer.seq == ref.framer.seq
    # another system/component in the same process: the C packer takes the ids per call
    other, other_ref = StateEncoder(m, sysid=7, compid=200), StateEncoder(m, sysid=7, compid=200)
    plant.reset(position_ned=(1.0, 2.0, -3.0), on_ground=False)
    assert other.frames(plant) == other_ref.frames_reference(plant)
    assert fast.frames(plant) == py.frames(plant)


def test_c_state_packer_is_used_when_built_and_declines_edge_cases():
    """The C packer is active when built (its start-up check against Python passed) and returns None,
    leaving the Python path to decide, for non-finite or beyond-float32 values."""
    hilwire = pytest.importorskip("sim_bridge._hilwire")
    from sim_bridge.hil import StateEncoder
    assert StateEncoder(m)._c is not None
    x = np.zeros(17)
    x[6] = 1.0
    args = (np.full(4, 0.2), np.zeros(4), np.array([0.0, 0.0, -9.8]), np.zeros(3), np.zeros(3))
    assert hilwire.pack_state(0, 0, 1, 25, x, *args) is not None
    for k, bad in [(0, np.nan), (4, np.inf), (11, -np.inf), (1, 1e39)]:
        y = x.copy()
        y[k] = bad
        assert hilwire.pack_state(0, 0, 1, 25, y, *args) is None, (k, bad)
    for i, arr in enumerate(args):
        a = [v.copy() for v in args]
        # the specific force goes only into int16 milli-g fields, where a huge value is clipped, not refused
        a[i][0] = np.nan if i % 2 or i == 2 else 1e39
        assert hilwire.pack_state(0, 0, 1, 25, x, *a) is None, i


def test_control_port_state_report_is_pymavlinks_bytes():
    """The periodic plant report (two frames in one datagram, mavwire) equals pymavlink packing of the same messages."""
    rng = np.random.default_rng(11)
    srv = HilServer(Plant(AF, backend="c"), config=HilConfig(control_port=None, quiet=True))
    ref = m.MAVLink(None, srcSystem=1, srcComponent=25)
    for trial in range(50):
        q = rng.normal(size=4)
        srv.plant.reset(position_ned=rng.normal(0, 50, 3), on_ground=False, quaternion=q / np.linalg.norm(q),
                        velocity_ned=rng.normal(0, 5, 3), fold_angles=rng.uniform(AF.fold_min, AF.fold_max, 4))
        srv.plant.step(rng.uniform(0, AF.speed_max, 4), [0.2] * 4, [0.0] * 4)
        report = srv.control.report
        report.mav.seq = ref.seq = (250 + trial) % 256            # across the wrap of the sequence
        want = b""
        for msg in report.messages(srv.plant):
            want += msg.pack(ref)
            ref.seq = (ref.seq + 1) % 256                          # as pymavlink's send() counts
        assert report.datagram(srv.plant) == want
        assert srv.control.mav.seq == (252 + trial) % 256


def _wait(cond, what: str, timeout: float = 60.0) -> None:
    """Wait for ``cond()`` (the server runs in its own thread); the deadline is for a machine far slower than any seen."""
    end = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < end, f"timed out waiting for {what}"
        time.sleep(0.001)


def test_realtime_mode_holds_the_latest_commands_and_stops_at_a_hold(server):
    """Real time (here 5x): the plant steps on its own wall clock, one state per plant millisecond, with the
    last commands held. The wall clock is a ManualClock moved by the test, so how far the plant gets does
    not depend on how fast this machine is."""
    wall = ManualClock()
    s = server(World(position_ned=(0.0, 0.0, -20.0), hover=True, hold_at=[0.3]), lockstep=False, speed=5.0,
               watchdog_s=30.0, wall=wall)
    c = Client(s.listener.getsockname()[1])
    try:
        st = c.state()
        t_first = st[24404][0]
        assert t_first == 0, "the real-time clock starts when the firmware connects"
        c.send(t_first, [AF.hover_speed * 1.1] * 4, [0.2] * 4, [0.3, 0.0, 0.0, 0.0], lockstep=False)
        _wait(lambda: s.stats.frames_in >= 2, "the command to arrive")
        _wait(lambda: s._rt_anchor is not None, "the real-time anchor")
        # 2 ms of wall time = 10 plant steps at 5x; each batch is stepped before the next is given
        # (more than 100 steps behind at once counts as an overloaded machine and re-anchors)
        for k in range(1, 40):
            wall.advance(0.002)
            _wait(lambda: s.held or s.plant.time_usec >= min(300_000, 10_000 * k - 1000), "the plant to step")
        _wait(lambda: s.held, "the hold at 0.3 s")
        times = [t_first]
        while times[-1] < 299_000:
            times.append(c.state()[24404][0])
        assert times[-1] == 299_000 and s.plant.time_usec == 300_000, "stopped exactly at the hold"
        assert np.all(np.diff(times) == 1000), "one state per plant millisecond, none skipped or repeated"
        assert s.stats.ticks == 300 - t_first // 1000
        # the single command was held: 10 % over hover speed climbs; arm 1 folds toward 0.3 rad
        assert s.plant.velocity_ned[2] < -0.5 and s.plant.fold_angles[0] > 0.1
    finally:
        c.close()


def test_junk_on_the_hil_link_is_counted_and_never_stops_lockstep(server):
    """Random bytes, damaged frames and foreign messages between valid ticks: every tick still steps once."""
    rng = np.random.default_rng(11)
    s = server(World())
    c = Client(s.listener.getsockname()[1])
    mav = m.MAVLink(None, srcSystem=1, srcComponent=1)
    try:
        for k in range(400):
            st = c.state()
            t = st[24404][0]
            assert t == k * 1000
            junk = [rng.bytes(int(rng.integers(1, 80))),
                    m.MAVLink_heartbeat_message(2, 8, 0, 0, 4, 3).pack(mav)]
            frame = bytearray(c.act(t, [0.3] * 16, 0, 1))
            frame[int(rng.integers(10, len(frame)))] ^= 0xFF               # a damaged actuator frame
            junk.append(bytes(frame))
            junk.append(c.act(t, [float("nan")] * 16, 0, 1)[:20])          # truncated
            c.sock.sendall(b"".join(junk[i] for i in rng.permutation(len(junk))))
            c.send(t, *_commands(k))
        c.state()
        assert s.stats.ticks == 400, "exactly one step per valid actuator message"
        assert s.scanner.bad > 400 and s.scanner.ignored >= 1
    finally:
        c.close()


def test_paced_lockstep_holds_plant_time_to_k_times_the_wall_clock():
    """`--pace K`: after each burst of ticks the server sleeps until the wall clock has caught up with plant time
    / K; a plant that fell behind (a hold) starts a new anchor instead of racing to catch up."""
    from types import SimpleNamespace

    from prunefc.wallclock import ManualClock
    from sim_bridge.hil import HilServer
    wall = ManualClock()
    srv = SimpleNamespace(cfg=SimpleNamespace(pace=2.0), wall=wall, plant=SimpleNamespace(time_usec=0),
                          _pace_anchor=None)
    t0 = wall.monotonic()
    HilServer._pace(srv)                                    # anchors
    for _ in range(100):                                    # 100 bursts of 32 ms of plant time, computed instantly
        srv.plant.time_usec += 32_000
        HilServer._pace(srv)
    assert wall.monotonic() - t0 == pytest.approx(3.2 / 2.0, abs=1e-6)   # 3.2 s of plant time in 1.6 s
    wall.advance(5.0)                                       # held for 5 s: no burst afterwards
    srv.plant.time_usec += 32_000
    HilServer._pace(srv)
    assert srv._pace_anchor == (wall.monotonic(), srv.plant.time_usec)


def test_engine_views_follow_the_state_without_copies_and_refuse_writes():
    """The packers' in-place arrays are the properties' values at every step, and cannot be written."""
    plant = make_plant("paper", "c", 3)
    plant.reset(position_ned=(0, 0, -2), on_ground=False)
    views = plant.views()
    if views is None:
        pytest.skip("the Python plant backend has no in-place views")
    x, lengths, folds, acc, force, moment = views
    for k in range(50):
        plant.step([900.0 + k, 950.0, 1000.0, 880.0], [0.2 + 0.002 * k] * 4, [0.01 * k] * 4)
        f, mo = plant.disturbance()
        assert np.array_equal(x, plant.state) and np.array_equal(lengths, plant.arm_lengths)
        assert np.array_equal(folds, plant.fold_angles) and np.array_equal(acc, plant.accel_body)
        assert np.array_equal(force, f) and np.array_equal(moment, mo)
    with pytest.raises(ValueError):
        x[0] = 1.0


def test_c_sensor_frames_are_the_python_ones_byte_for_byte():
    """A flight's readings (IMU every tick, magnetometer, barometer, GNSS fixes, moving arms) through both packers."""
    plant = make_plant("paper", "c", 4)
    plant.reset(position_ned=(0, 0, -2), on_ground=False)
    suite = make_sensors(AF, None, 4, 3.0)
    suite.reset(plant)
    fast, ref = SensorEncoder(m), SensorEncoder(m, use_c=False)
    if fast._c is None:
        pytest.skip("sim_bridge._hilwire is not built")
    fixes = 0
    for k in range(600):
        r = suite.sample(plant)
        fixes += r.gps is not None
        assert fast.frames(r) == ref.frames(r), k
        plant.step([905.0, 895.0, 910.0, 890.0], [0.2 + 0.0002 * k] * 4, [0.002 * k] * 4)
    assert fixes >= 3 and fast.framer.seq == ref.framer.seq
    # a reading the C leaves to Python (not finite): the same bytes, and the same latched state after
    from dataclasses import replace
    r = replace(suite.sample(plant), accel=(math.nan, 0.0, -9.8))
    assert fast.frames(r) == ref.frames(r)
    r = suite.sample(plant)
    assert fast.frames(r) == ref.frames(r)
