"""The firmware as an OS process: command line, kill -9 and restart with persisted parameters, docs."""
from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from support.fakes import FakePlant, Gcs, free_port, m, start_firmware, stop_firmware

from firmware_py import cli
from firmware_py.params import PARAMS
from firmware_py.vehicle import FIRMWARE_PARAMS
from prunefc.tlog import read_tlog

ROOT = Path(__file__).resolve().parents[2]


def test_help_lists_the_promised_options():
    out = subprocess.run([sys.executable, "-m", "lab", "firmware", "--help"], capture_output=True, text=True,
                         timeout=60, cwd=ROOT)
    assert out.returncode == 0
    for opt in ("--hil", "--lockstep", "--realtime", "--gcs-port", "--api-port", "--param-file", "--airframe",
                "--controller", "--kernels", "--tlog", "--sysid"):
        assert opt in out.stdout, opt


def test_bad_options_fail_with_a_message():
    assert cli.main(["--airframe", "no_such_airframe", "--quiet", "--gcs-port", "0", "--api-port", "0"]) == 2
    with pytest.raises(SystemExit):
        cli.main(["--hil", "nonsense"])


def test_docs_cover_every_parameter_and_option():
    doc = (ROOT / "docs" / "mavlink.md").read_text()
    for name in list(PARAMS) + list(FIRMWARE_PARAMS):
        assert f"`{name}`" in doc, name
    for action in cli.build_parser()._actions:
        for opt in action.option_strings:
            if opt.startswith("--") and opt != "--help":
                assert opt in doc, opt


@pytest.mark.processes
def test_kill_9_then_restart_keeps_parameters_and_reconnects(tmp_path):
    store = tmp_path / "fw.param"
    plant = FakePlant()
    plant.start()
    gcs_port, api_port = free_port(), free_port()
    proc = start_firmware(plant.port, gcs_port, api_port, store, "--tlog", str(tmp_path / "run.tlog"))
    gcs = Gcs(api_port)
    try:
        assert gcs.connect(30)
        since = gcs.mark()
        gcs.send(m.MAVLink_param_set_message(1, 1, b"ADRC_Z_B0", 1.5, m.MAV_PARAM_TYPE_REAL32))
        pv = gcs.wait("PARAM_VALUE", lambda p: p.param_id == "ADRC_Z_B0", 10, since)
        assert pv is not None and pv.param_value == 1.5
        steps_before = plant.steps
        assert steps_before > 0
        gcs.pump(1.0)     # the tlog is flushed every 0.5 s: a crash loses at most that tail
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)

        # the plant saw its firmware go; a new firmware process comes back to the same store
        plant.stop()
        plant2 = FakePlant()
        plant2.start()
        proc = start_firmware(plant2.port, gcs_port, api_port, store)
        assert gcs.connect(30)
        since = gcs.mark()
        end = time.monotonic() + 30
        pv = None
        while pv is None and time.monotonic() < end:
            gcs.send(m.MAVLink_param_request_read_message(1, 1, b"ADRC_Z_B0", -1))
            pv = gcs.wait("PARAM_VALUE", lambda p: p.param_id == "ADRC_Z_B0", 1.0, since)
        assert pv is not None and pv.param_value == 1.5
        end = time.monotonic() + 30
        while plant2.steps < 100:
            assert time.monotonic() < end, "restarted firmware did not drive the plant"
            time.sleep(0.05)
        plant2.stop()
    finally:
        stop_firmware(proc)
        gcs.close()
        plant.stop()
    assert not any(p.name.endswith(".tmp") for p in tmp_path.iterdir())
    # the tlog of the killed process is readable up to its last whole record, both links in it
    types = {msg.get_type() for _, msg in read_tlog(tmp_path / "run.tlog")}
    assert {"HIL_ACTUATOR_CONTROLS", "PRUNEFC_HIL_STATE", "PARAM_SET", "PARAM_VALUE", "HEARTBEAT"} <= types


def test_bench_provider_reports_the_firmware_figures():
    from firmware_py import tickbench
    fig = tickbench.measure(300)
    assert set(fig) == {"fw_tick_us", "fw_ticks_per_s", "fw_control_task_p50_us", "fw_control_task_p99_us",
                        "fw_control_task_max_us", "fw_telemetry_task_p50_us", "fw_telemetry_cpu_frac"}
    assert 0 < fig["fw_control_task_p50_us"] <= fig["fw_control_task_p99_us"] <= fig["fw_control_task_max_us"]
    assert 0 < fig["fw_telemetry_cpu_frac"] < 1        # a share of the firmware's own time
    assert fig["fw_ticks_per_s"] == pytest.approx(1e6 / fig["fw_tick_us"])
