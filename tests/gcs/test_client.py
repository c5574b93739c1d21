"""The gcs library and script against a scripted fake autopilot (no firmware), and the .param formats."""
from __future__ import annotations

import argparse
import math
import socket
import threading

import numpy as np
import pytest

from gcs.cli import _Runner
from gcs.cli import main as gcs_main
from gcs.client import GcsError, Vehicle, quaternion_from_euler
from gcs.paramfile import ParamFileError, read_params, write_params
from prunefc.dialect import mavlink

m = mavlink()


# ------------------------------------------------------------------------------------------ param files
@pytest.mark.parametrize("style", ["mavproxy", "qgc"])
def test_param_files_round_trip_every_float32_exactly(tmp_path, style):
    rng = np.random.default_rng(5)
    values = {f"P{i:02d}_{'X' * (i % 8)}": float(np.float32(v)) for i, v in
              enumerate(np.concatenate([rng.normal(0, 1e3, 30), rng.uniform(-1e-6, 1e-6, 10), [0.0, -0.0, 1e30]]))}
    values["FC_CONTROLLER"] = 2.0
    types = {"FC_CONTROLLER": m.MAV_PARAM_TYPE_INT32}
    path = tmp_path / f"p.{style}.param"
    write_params(path, values, types, style=style)
    back = read_params(path)
    assert list(back) == sorted(values)
    assert {k: float(np.float32(v)) for k, v in back.items()} == values
    text = path.read_text()
    assert ("FC_CONTROLLER\t2\t6" in text) if style == "qgc" else ("FC_CONTROLLER    2\n" in text)


def test_param_file_errors_name_file_and_line(tmp_path):
    p = tmp_path / "bad.param"
    p.write_text("# ok\nA 1\nB two\n")
    with pytest.raises(ParamFileError, match=r"bad.param:3: value 'two' of B"):
        read_params(p)
    p.write_text("A_NAME_LONGER_THAN_16 1\n")
    with pytest.raises(ParamFileError, match="longer than 16"):
        read_params(p)
    p.write_text("1 1 A\n")
    with pytest.raises(ParamFileError, match=":1:"):
        read_params(p)


def test_quaternion_matches_the_plant_convention():
    from sim_bridge.plant import quaternion_from_euler as plant_q
    rng = np.random.default_rng(2)
    for r, p, y in rng.uniform(-1.5, 1.5, (20, 3)):
        assert np.allclose(quaternion_from_euler(r, p, y), plant_q(r, p, y), atol=1e-12)


# ------------------------------------------------------------------------------------------ fake autopilot
class FakeAutopilot:
    """Answers HEARTBEAT requests and COMMAND_LONGs with a scripted result (and a reason STATUSTEXT)."""

    def __init__(self, results: dict[int, tuple[int, str]] | None = None, silent: bool = False) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.port = self.sock.getsockname()[1]
        self.mav = m.MAVLink(None, srcSystem=1, srcComponent=1)
        self.results = results or {}
        self.silent = silent
        self.commands: list = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.thread.start()

    def send(self, msg, addr) -> None:
        self.sock.sendto(msg.pack(self.mav), addr)

    def run(self) -> None:
        parser = m.MAVLink(None)
        while not self.stop.is_set():
            try:
                data, addr = self.sock.recvfrom(4096)
            except socket.timeout:
                continue
            for msg in parser.parse_buffer(data) or []:
                if msg.get_type() == "HEARTBEAT":
                    self.send(m.MAVLink_heartbeat_message(m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_GENERIC, 0, 0, 3, 3),
                              addr)
                elif msg.get_type() == "COMMAND_LONG":
                    self.commands.append(msg)
                    if self.silent or msg.command == m.MAV_CMD_REQUEST_MESSAGE:
                        continue
                    result, reason = self.results.get(msg.command, (m.MAV_RESULT_ACCEPTED, ""))
                    if reason:
                        self.send(m.MAVLink_statustext_message(m.MAV_SEVERITY_WARNING, reason.encode()), addr)
                    self.send(m.MAVLink_command_ack_message(msg.command, result, 0, 0, 255, 190), addr)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(2)
        self.sock.close()


def test_refusal_raises_with_result_and_reason_and_acceptance_returns():
    ap = FakeAutopilot({m.MAV_CMD_NAV_TAKEOFF: (m.MAV_RESULT_TEMPORARILY_REJECTED, "takeoff refused: disarmed")})
    try:
        with Vehicle(f"udpout:127.0.0.1:{ap.port}", timeout=3) as v:
            assert v.wait_heartbeat() == (1, 1)
            v.arm()
            with pytest.raises(GcsError) as e:
                v.takeoff(2.0)
            assert e.value.result == m.MAV_RESULT_TEMPORARILY_REJECTED
            assert str(e.value) == "MAV_CMD_NAV_TAKEOFF refused (TEMPORARILY_REJECTED): takeoff refused: disarmed"
            takeoff = [c for c in ap.commands if c.command == m.MAV_CMD_NAV_TAKEOFF][0]
            assert takeoff.param7 == 2.0 and math.isnan(takeoff.param4)
    finally:
        ap.close()


def test_no_ack_times_out_with_a_clear_message_after_retries():
    ap = FakeAutopilot(silent=True)
    try:
        with Vehicle(f"udpout:127.0.0.1:{ap.port}", timeout=0.9) as v:
            v.wait_heartbeat()
            with pytest.raises(GcsError, match=r"MAV_CMD_COMPONENT_ARM_DISARM: no COMMAND_ACK within 0.9 s"):
                v.arm()
            arms = [c for c in ap.commands if c.command == m.MAV_CMD_COMPONENT_ARM_DISARM]
            assert [c.confirmation for c in arms] == [0, 1, 2], "resent with confirmation counting up"
    finally:
        ap.close()


def test_script_exit_codes_against_the_fake(tmp_path, capsys):
    ap = FakeAutopilot({m.MAV_CMD_PRUNEFC_DEFORM: (m.MAV_RESULT_DENIED, "deform refused: fold 90 deg outside")})
    try:
        url = f"udpout:127.0.0.1:{ap.port}"
        assert gcs_main(["--connect", url, "--timeout", "3", "arm"]) == 0
        assert gcs_main(["--connect", url, "--timeout", "3", "deform", "1", "--fold", "90"]) == 1
        err = capsys.readouterr().err
        assert "MAV_CMD_PRUNEFC_DEFORM refused (DENIED): deform refused: fold 90 deg outside" in err
        deform = [c for c in ap.commands if c.command == m.MAV_CMD_PRUNEFC_DEFORM][0]
        assert deform.param1 == 1 and math.isnan(deform.param2) and deform.param3 == 90
    finally:
        ap.close()
    with pytest.raises(SystemExit) as e:
        gcs_main(["goto", "1", "2"])
    assert e.value.code == 2


def test_no_vehicle_is_a_clear_error(capsys):
    port = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    port.bind(("127.0.0.1", 0))
    url = f"udpout:127.0.0.1:{port.getsockname()[1]}"
    assert gcs_main(["--connect", url, "--timeout", "0.6", "arm"]) == 1
    assert "no HEARTBEAT from a vehicle" in capsys.readouterr().err
    port.close()


def test_mission_parse_errors_name_the_line_before_anything_flies(tmp_path):
    f = tmp_path / "m.txt"
    f.write_text("arm\n# comment\ntakeoff 2\ngoto 1 2   # missing z\n")
    with pytest.raises(GcsError, match=r"m.txt:4: cannot parse 'goto 1 2'"):
        _Runner(None, quiet=True).do_mission(argparse.Namespace(file=str(f)))
