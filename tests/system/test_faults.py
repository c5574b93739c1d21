"""Process faults the other way round: kill -9 the *plant* process in flight and start a new one.

The firmware process must notice (``STATUSTEXT`` "plant link silent", a
wall-clock ``HEARTBEAT`` with ``system_status`` CRITICAL while armed), keep
answering its ground station, and resynchronise with the new plant, which
starts again from t = 0 ("plant time went backwards", lockstep resumes, the
firmware's clock does not run backwards, the vehicle can be armed again on
the new plant's ground).
"""
from __future__ import annotations

import signal
import socket
import subprocess
import time

import pytest
from support.deadlines import DEADLINE_S
from support.stack import needs_firmware, running_stack

from gcs import Vehicle
from prunefc.dialect import mavlink
from prunefc.ports import free_port

m = mavlink()

pytestmark = [pytest.mark.processes, needs_firmware]


def test_kill_9_plant_in_flight_firmware_reports_it_and_resynchronises_with_a_new_plant(tmp_path):
    hil_port = free_port(socket.SOCK_STREAM)          # fixed, so the new plant listens where the firmware dials
    with running_stack(tmp_path, hil_port=hil_port, param_file=str(tmp_path / "store")) as st:
        with Vehicle(st.endpoints()["gcs_url"], timeout=DEADLINE_S) as v:
            v.wait_heartbeat()
            v.arm()
            v.takeoff(1.0)
            t_before = v.time_boot_ms
            assert t_before > 0
            t0 = time.monotonic()
            st.sim.send_signal(signal.SIGKILL)
            st.sim.wait(DEADLINE_S)
            v.wait_until(lambda: any("plant link silent" in t for t in v.statustexts_since(t0)), DEADLINE_S,
                         "the firmware's 'plant link silent'")
            v.wait_until(lambda: v.latest["HEARTBEAT"].system_status == m.MAV_STATE_CRITICAL, DEADLINE_S,
                         "a CRITICAL heartbeat while armed without a plant")
            assert st.fw.poll() is None, "the firmware died with its plant"
            # a new plant process on the same port, from t = 0
            st.sim = subprocess.Popen(st.sim_command(), stdout=subprocess.PIPE, stderr=st._out("sim2"), text=True)
            st._read_ready(DEADLINE_S)
            t1 = time.monotonic()
            v.wait_until(lambda: any("went backwards" in t or "plant connected" in t
                                     for t in v.statustexts_since(t1)), DEADLINE_S, "the firmware noticing the new plant")
            v.wait_until(lambda: v.latest["HEARTBEAT"].system_status == m.MAV_STATE_ACTIVE and
                         v.time_boot_ms > t_before + 500, DEADLINE_S, "lockstep with the new plant")
            assert v.time_boot_ms > t_before, "the firmware clock ran backwards"
            v.disarm(force=True)                          # the new plant stands on its ground
            v.sleep(0.5)
            v.arm()


def test_signed_firmware_process_killed_and_restarted_keeps_a_monotonic_stream(tmp_path):
    """``prunefc firmware --signing-key`` as a process: kill -9, restart, the same GCS keeps accepting it."""
    import hashlib
    import struct

    from support.fakes import FakePlant, Gcs, start_firmware, stop_firmware

    from firmware_py.links import SigningTimestampStore
    from prunefc.ports import free_port as free_udp

    key = hashlib.sha256(b"process signing").digest()
    keyfile = tmp_path / "key.hex"
    keyfile.write_text(key.hex())
    store = tmp_path / "fw.param"
    api_port = free_udp()

    def start(plant):
        return start_firmware(plant.port, free_udp(), api_port, store, "--signing-key", str(keyfile))

    def stamps(g):
        out = []
        for msg in g.received:
            buf = msg.get_msgbuf()
            out.append(struct.unpack("<IH", bytes(buf[-12:-6]))[0] + (struct.unpack("<IH", bytes(buf[-12:-6]))[1] << 32))
        return out

    plant = FakePlant()
    plant.start()
    g = Gcs(api_port)
    g.sign_with(key)
    proc = start(plant)
    try:
        assert g.connect(30)
        g.pump(0.5)
        first = stamps(g)
        assert first and g.parser.signing.reject_count == 0
        proc.send_signal(signal.SIGKILL)
        proc.wait(DEADLINE_S)
        reserved = SigningTimestampStore(str(store) + ".sigts").load()
        assert reserved > max(first)                      # reserved ahead of everything the dead run sent
        plant.stop()
        plant = FakePlant()
        plant.start()
        g.pump(0.3)            # what the dead run had already sent still sits in our socket: take it first
        n = len(g.received)
        proc = start(plant)
        assert g.connect(30)
        g.pump(0.5)
        second = stamps(g)[n:]
        assert second and min(second) >= reserved > max(first)
        assert g.parser.signing.reject_count == 0, "the GCS refused the restarted firmware's stream"
    finally:
        stop_firmware(proc)
        g.close()
        plant.stop()
