"""Vehicle forwards to one helper per job: same signatures as the helpers, and its state is theirs."""
from __future__ import annotations

import inspect
import socket

import pytest

from gcs.client import Vehicle
from gcs.commands import CommandProtocol
from gcs.flight import FlightActions
from gcs.inbox import Inbox
from gcs.link import Link
from gcs.params import ParamProtocol
from gcs.telemetry import Telemetry

FORWARDED = [
    (Link, ["close", "send", "add_listener", "wait_heartbeat"]),
    (Inbox, ["wait_until", "wait_message", "statustexts_since"]),
    (CommandProtocol, ["command"]),
    (FlightActions, ["arm", "disarm", "takeoff", "land", "goto", "wait_position", "attitude", "deform",
                     "wait_deformed", "sleep"]),
    (Telemetry, ["position", "status_line", "watch"]),
    (ParamProtocol, ["param_get", "param_set", "param_list", "param_types"]),
]


@pytest.mark.parametrize("helper,name", [(h, n) for h, names in FORWARDED for n in names])
def test_a_forwarded_method_has_the_helpers_signature(helper, name):
    # the facade repeats each signature; a default changed on one side only would be silently shadowed
    assert inspect.signature(getattr(Vehicle, name)) == inspect.signature(getattr(helper, name))


def test_the_vehicles_state_is_its_helpers_state():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    try:
        with Vehicle(f"udpout:127.0.0.1:{sock.getsockname()[1]}", timeout=0.5) as v:
            v.target_system, v.target_component = 7, 3
            assert (v.inbox.target_system, v.inbox.target_component) == (7, 3)
            v.timeout = 2.5
            assert v.inbox.timeout == 2.5
            assert v.latest is v.inbox.latest and v.params is v.inbox.params and v._cond is v.inbox.cond
            assert v.conn is v.link.conn and not v.signed
    finally:
        sock.close()
