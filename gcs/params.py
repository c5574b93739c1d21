"""Parameters over MAVLink: ``PARAM_REQUEST_READ``, ``PARAM_SET`` and ``PARAM_REQUEST_LIST`` against ``PARAM_VALUE``."""
from __future__ import annotations

from prunefc.wallclock import SYSTEM, WallClock

from .errors import GcsError
from .inbox import Inbox
from .link import Link
from .wire import f32
from .wire import m as _m


class ParamProtocol:
    """Reads and sets the parameters of the vehicle ``inbox`` targets; the values arrive in ``inbox.params``."""

    def __init__(self, link: Link, inbox: Inbox, wall: WallClock = SYSTEM) -> None:
        self.link = link
        self.inbox = inbox
        self.wall = wall

    def param_get(self, name: str, timeout: float | None = None) -> float:
        """Read one parameter (``PARAM_REQUEST_READ`` -> ``PARAM_VALUE``)."""
        inbox = self.inbox
        t0 = self.wall.monotonic()
        with inbox.cond:
            inbox.params.pop(name, None)
        for _ in range(3):
            self.link.send(_m.MAVLink_param_request_read_message(inbox.target_system, inbox.target_component,
                                                                 name.encode(), -1))
            try:
                return inbox.wait_until(lambda: inbox.params.get(name), (timeout or inbox.timeout) / 3,
                                        f"PARAM_VALUE {name}")[0]
            except GcsError:
                refusal = inbox.refusal_since(t0, ("no parameter",))
                if refusal:
                    raise GcsError(f"param get {name}: {refusal}") from None
        raise GcsError(f"param get {name}: no PARAM_VALUE within {timeout or inbox.timeout:g} s")

    def param_set(self, name: str, value: float, timeout: float | None = None) -> float:
        """Set one parameter; returns the value now in force; GcsError if the firmware kept another value."""
        inbox = self.inbox
        if len(name) > 16:
            raise GcsError(f"param set {name}: names have at most 16 characters")
        t0 = self.wall.monotonic()
        ptype = inbox.params.get(name, (0.0, _m.MAV_PARAM_TYPE_REAL32))[1]
        with inbox.cond:
            inbox.params.pop(name, None)
        got = None
        for _ in range(3):
            self.link.send(_m.MAVLink_param_set_message(inbox.target_system, inbox.target_component, name.encode(),
                                                        float(value), ptype))
            try:
                got = inbox.wait_until(lambda: inbox.params.get(name), (timeout or inbox.timeout) / 3,
                                       f"PARAM_VALUE {name}")[0]
                break
            except GcsError:
                if inbox.refusal_since(t0, ("no parameter",)):
                    break
        if got is None:
            refusal = inbox.refusal_since(t0, (name, "param"))
            raise GcsError(f"param set {name}: " + (refusal or f"no PARAM_VALUE within {timeout or inbox.timeout:g} s"))
        if f32(got) != f32(value):
            self.wall.sleep(0.02)
            refusal = inbox.refusal_since(t0, (name, "param", "refused", "outside"))
            raise GcsError(f"param set {name} = {value:g} refused (value stays {got:g})"
                           + (f": {refusal}" if refusal else ""))
        return got

    def param_list(self, timeout: float | None = None) -> dict[str, float]:
        """Every parameter (``PARAM_REQUEST_LIST``, then the missing indices one by one)."""
        inbox = self.inbox
        timeout = 30.0 if timeout is None else timeout
        with inbox.cond:
            inbox.params.clear()
            inbox.param_index.clear()
            inbox.param_count = -1
        self.link.send(_m.MAVLink_param_request_list_message(inbox.target_system, inbox.target_component))
        deadline = self.wall.monotonic() + timeout
        inbox.wait_until(lambda: inbox.param_count >= 0, timeout, "the first PARAM_VALUE")
        while True:
            try:
                inbox.wait_until(lambda: len(inbox.param_index) >= inbox.param_count, 1.0, "all PARAM_VALUEs")
                break
            except GcsError:
                if self.wall.monotonic() > deadline:
                    raise GcsError(f"param list: got {len(inbox.param_index)} of {inbox.param_count} "
                                   f"parameters in {timeout:g} s") from None
                missing = [i for i in range(inbox.param_count) if i not in inbox.param_index]
                for i in missing[:50]:
                    self.link.send(_m.MAVLink_param_request_read_message(inbox.target_system,
                                                                         inbox.target_component, b"", i))
        with inbox.cond:
            return {inbox.param_index[i]: inbox.params[inbox.param_index[i]][0] for i in sorted(inbox.param_index)}

    def param_types(self) -> dict[str, int]:
        """``MAV_PARAM_TYPE`` of every parameter seen so far."""
        with self.inbox.cond:
            return {name: t for name, (_, t) in self.inbox.params.items()}
