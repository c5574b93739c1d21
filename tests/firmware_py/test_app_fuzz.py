"""Fuzzing both links of a hovering vehicle: nothing crashes, nothing moves, every bad frame is counted.

While the vehicle hovers in lockstep, the GCS link receives random bytes,
mutated valid frames (bit flips, truncation, wrong length byte, unknown ids)
and valid messages carrying NaN, infinities and absurd values; the HIL link
gets junk, damaged state frames and unknown ids between the plant's states.
Pass criteria: the firmware keeps answering every plant step (no
tick skipped: the actuator stream has one frame per millisecond of plant
time), the hover error stays within 5 cm, the vehicle's state is unchanged
(armed, mode, targets, arm commands), and the drop counters grew by at
least the number of malformed frames sent.  The default run sends 5,000
GCS frames; ``-m slow`` sends 100,000 to each link.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from support.fakes import FakePlant, m
from support.fuzzing import malformed as malformed_frame
from support.fuzzing import valid_but_absurd
from support.rig import Rig, snapshot


def _fuzz(tmp_path, n_frames: int) -> None:
    plant = FakePlant(junk_every=1)
    r = Rig(tmp_path, plant=plant)
    g, fw = r.gcs, r.fw
    rng = np.random.default_rng(2024)
    try:
        r.wait_steps(20)
        assert g.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == m.MAV_RESULT_ACCEPTED
        assert g.command(m.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 1.0).result == m.MAV_RESULT_ACCEPTED
        assert g.wait("EXTENDED_SYS_STATE", lambda e: e.landed_state == m.MAV_LANDED_STATE_IN_AIR, 60) is not None
        r.wait_steps(plant.steps + 4000)                       # settle
        target = np.array(fw.vehicle.target_pos)
        before = snapshot(fw)
        k0 = plant.steps
        hil_bad0 = fw.hil.counters.rx_dropped
        gcs_bad0 = fw.gcs_links[1].counters.rx_dropped
        good = m.MAVLink_command_long_message(1, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0).pack(g.mav)
        malformed = 0
        for i in range(n_frames):
            if i % 3 == 2:
                g.send_raw(valid_but_absurd(rng, g.mav))
            else:
                g.send_raw(malformed_frame(rng, good))
                malformed += 1
            if i % 200 == 199:
                r.wait_steps(plant.steps + 2)     # pace: count the firmware's drops, not the kernel's
        # the HIL link gets 4 junk items per tick: run until it has had as many as the GCS link
        r.wait_steps(max(plant.steps + 500, k0 + n_frames // 4 + 1), timeout=600)
        k1 = plant.steps
        assert r.thread.is_alive() and plant.error is None
        assert snapshot(fw) == before
        times = np.array([t for t, _, _, _ in plant.actuator_msgs[k0:k1]])
        assert np.all(np.diff(times) == 1000), "a control tick was skipped"
        pos = np.array(plant.positions[k0:k1])
        assert np.max(np.linalg.norm(pos - target, axis=1)) < 0.05
        # every malformed datagram counted on the GCS link, every junk item on the HIL link
        assert fw.gcs_links[1].counters.rx_dropped - gcs_bad0 >= malformed
        assert fw.hil.counters.rx_dropped - hil_bad0 >= (k1 - k0) * 4
        since = g.mark()
        ss = g.wait("SYS_STATUS", timeout=20, since=since)
        # SYS_STATUS reports the count at its send time (saturating at 65535)
        assert ss is not None and min(0xFFFF, malformed) <= ss.errors_comm <= min(0xFFFF, fw.status.rx_dropped)
        assert g.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == m.MAV_RESULT_ACCEPTED   # still answering
        print(f"fuzz: {n_frames} GCS frames ({malformed} malformed), {(k1 - k0) * 4} HIL junk items over "
              f"{k1 - k0} ticks, hover error max {np.max(np.linalg.norm(pos - target, axis=1)) * 100:.2f} cm")
    finally:
        r.close()


def test_fuzz_both_links_while_hovering(tmp_path):
    _fuzz(tmp_path, 5_000)


@pytest.mark.slow
def test_fuzz_100k_frames_while_hovering(tmp_path):
    _fuzz(tmp_path, 100_000)
