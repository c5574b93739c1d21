"""Free local ports: the one helper every launcher and test uses to pick a port for a child process.

Standard library only.  A port found free here can be taken by someone else
before the child binds it; whoever starts the child must therefore be ready
to try again (``lab.launcher`` does), or let the child bind port 0 itself and
report what it got (the simulator does).
"""
from __future__ import annotations

import socket

__all__ = ["free_port"]


def free_port(kind: int = socket.SOCK_DGRAM, host: str = "127.0.0.1") -> int:
    """A port the OS says is free now on ``host`` (UDP by default; ``socket.SOCK_STREAM`` for TCP)."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind((host, 0))
        return s.getsockname()[1]
