"""How long a test waits for something that should happen, before calling it a failure.

Every wait in the tests is on a condition (a message, a count, a process state) and
returns as soon as it holds; the deadline only bounds a failure. It is set for a
machine 5x slower than the slowest seen here under load (two cores, a busy loop on one,
the other test worker on the other), so a slow or busy machine never fails a test
that a fast one passes.
"""
from __future__ import annotations

#: seconds to wait for a process, a link or a protocol exchange to get where it should
DEADLINE_S = 60.0
