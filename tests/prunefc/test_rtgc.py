"""The start-up heap leaves the collector's view once the processes run."""
from __future__ import annotations

import gc
import weakref

from prunefc import rtgc


def test_settle_collects_the_garbage_first_then_freezes_what_is_alive():
    class Cycle:
        pass

    a = Cycle()
    a.self = a                          # garbage only the cyclic collector can free
    gone = weakref.ref(a)
    b = Cycle()
    b.self = b                          # alive: kept, and frozen
    del a
    frozen = rtgc.settle()
    try:
        assert gone() is None           # collected before the freeze, not frozen with the living
        assert frozen == gc.get_freeze_count() > 0
        assert not any(o is b for o in gc.get_objects())         # out of the collector's generations
        new = Cycle()
        assert any(o is new for o in gc.get_objects())           # what comes after is still collected
    finally:
        gc.unfreeze()
