"""Test-suite set-up: ``support`` (the shared fakes and fixtures) importable from every test module.

The tests mirror the source tree (``tests/<package>/test_<module>.py``, process-level
tests in ``tests/system``) and are imported with ``--import-mode=importlib``, so two
packages may each have a ``test_cli.py``; this directory goes on ``sys.path`` for
``support`` alone.
"""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

_TESTS = str(Path(__file__).resolve().parent)
if _TESTS not in sys.path:
    sys.path.insert(0, _TESTS)


@pytest.fixture
def rig(tmp_path):
    """A firmware thread + fake lockstep plant + UDP ground station (:class:`support.rig.Rig`), closed after."""
    from support.rig import Rig
    r = Rig(tmp_path)
    yield r
    r.close()
