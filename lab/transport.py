"""What the scenario runner (:mod:`lab.runner`) and its MAVLink transport (:mod:`lab.runner_mavlink`) share.

Kept apart from both so that neither imports the other to reach it: the
runner imports the transport lazily, and the transport raises this error.
"""
from __future__ import annotations


class TransportUnavailable(RuntimeError):
    """The MAVLink lockstep transport cannot run here (a process or mechanism it needs is missing)."""
