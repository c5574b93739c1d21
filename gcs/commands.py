"""Acknowledged commands: ``COMMAND_LONG`` resent until its ``COMMAND_ACK``; a refusal raises with its reason."""
from __future__ import annotations

from prunefc.wallclock import SYSTEM, WallClock

from .errors import GcsError
from .inbox import Inbox
from .link import Link
from .wire import command_name, result_name
from .wire import m as _m


class CommandProtocol:
    """Sends commands on ``link`` to the vehicle ``inbox`` targets, and claims their ACKs from it."""

    def __init__(self, link: Link, inbox: Inbox, wall: WallClock = SYSTEM) -> None:
        self.link = link
        self.inbox = inbox
        self.wall = wall

    def command(self, command: int, *params: float, timeout: float | None = None, check: bool = True,
                retries: int = 3) -> int:
        """Send ``COMMAND_LONG`` and wait for its ``COMMAND_ACK``; returns the ``MAV_RESULT``.

        Resent (``confirmation`` counting up) if no answer within a share of the
        timeout.  With ``check`` a result other than ACCEPTED raises GcsError
        naming the command, the result and the firmware's reason.
        """
        inbox = self.inbox
        p = list(params) + [0.0] * (7 - len(params))
        timeout = inbox.timeout if timeout is None else timeout
        t0 = self.wall.monotonic()
        name = command_name(command)
        with inbox.cond:
            for stale in [a for a in inbox.acks if a.command == command]:
                inbox.acks.remove(stale)
        ack = None
        for attempt in range(retries):
            self.link.send(_m.MAVLink_command_long_message(inbox.target_system, inbox.target_component, command,
                                                           attempt, *p))
            try:
                ack = inbox.wait_until(lambda: next((a for a in inbox.acks if a.command == command), None),
                                       timeout / retries, f"COMMAND_ACK of {name}")
                break
            except GcsError:
                continue
        if ack is None:
            raise GcsError(f"{name}: no COMMAND_ACK within {timeout:g} s (is the firmware running?)")
        with inbox.cond:
            inbox.acks.remove(ack)
        if check and ack.result != _m.MAV_RESULT_ACCEPTED:
            self.wall.sleep(0.02)   # the reason's STATUSTEXT goes out just before the ACK; let the reader catch up
            reasons = inbox.statustexts_since(t0)
            why = f": {reasons[-1]}" if reasons else ""
            raise GcsError(f"{name} refused ({result_name(ack.result)}){why}", ack.result)
        return ack.result
