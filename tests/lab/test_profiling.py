"""The profile's attribution of py-spy samples to categories."""
from __future__ import annotations

import math

from lab.profiling import FIRMWARE_CATEGORIES, categorize


def test_samples_go_to_the_innermost_frame_that_names_a_category():
    raw = [
        "main (cli.py:1);Firmware._run_lockstep (app.py:9);Firmware._control_task (app.py:3);"
        "FlightCore.tick (core.py:4) 6",
        "main (cli.py:1);Firmware._run_lockstep (app.py:9);Firmware._telemetry_task (app.py:5);"
        "Telemetry.run (telemetry.py:2);payload_of (mavwire.py:7) 3",
        "main (cli.py:1);Firmware._run_lockstep (app.py:9) 1",     # the loop itself
        "main (cli.py:1) 2",                                        # nothing we name
        "garbage",
    ]
    shares = categorize(raw, FIRMWARE_CATEGORIES)
    assert math.isclose(shares["control task"], 0.5)
    assert math.isclose(shares["telemetry"], 0.25)
    assert math.isclose(shares["main loop, waits, scheduler"], 1 / 12)
    assert math.isclose(shares["other"], 1 / 6)
    assert math.isclose(sum(shares.values()), 1.0)
    assert categorize([], FIRMWARE_CATEGORIES) == {}
