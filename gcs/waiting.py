"""Waiting on a condition variable for a predicate, with a wall-clock timeout."""
from __future__ import annotations

import threading
from typing import Any, Callable

from prunefc.wallclock import SYSTEM, WallClock


def wait_on_condition(cond: threading.Condition, predicate: Callable[[], Any], seconds: float,
                      wall: WallClock = SYSTEM) -> Any:
    """``predicate()``'s first truthy value, re-checked whenever ``cond`` is notified; None after ``seconds``.

    Each wait is capped at 0.1 s, so a predicate that turns true without a notify is still seen.
    """
    deadline = wall.monotonic() + seconds
    with cond:
        while True:
            value = predicate()
            if value:
                return value
            left = deadline - wall.monotonic()
            if left <= 0:
                return None
            cond.wait(min(left, 0.1))
