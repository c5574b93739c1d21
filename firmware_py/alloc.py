"""Allocation for the numpy baselines: wrench -> rotor speeds through the ADRC's own allocation.

The firmware flies the baselines' C kernels (cext/include/pfc_base.h), which allocate
inside their tick; this module serves the numpy baselines, their float64 oracle in the
tests (tests/cext/test_baselines.py).

The ADRC allocates inside the C tick (cext ``pfc_alloc_invert`` +
``pfc_alloc_saturate``, docs/kernels.md).  The PID and LQR baselines produce a
wrench in Python and must see the *same* allocation and saturation priority
(thrust > roll/pitch > yaw), so this module calls those same C kernels (float32,
``cext._kernels``) on the map built from the measured arm state.  There is
deliberately no second copy of the rules here, nor a float64 fallback: a
baseline that allocated differently without the build would not be the
comparison it claims to be.  The flag bits returned are ``prunefc.conventions``'
``FLAG_SAT_*``.
"""
from __future__ import annotations

import numpy as np

from prunefc.airframe import Airframe
from prunefc.geometry import wrench_map_for


def _kernels():
    """The compiled kernels, imported on first use so that this module imports without the build."""
    try:
        from cext import _kernels
    except ImportError as exc:
        raise ImportError("the baselines allocate through the C kernels (cext._kernels), which are not built; "
                          "run `make setup` or `PRUNEFC_BUILD_ONLY=cext/ python setup.py build_ext --inplace`"
                          ) from exc
    return _kernels


class Allocator:
    """Guarded inverse of the wrench map for the measured arms, recomputed only when they move."""

    def __init__(self, airframe: Airframe) -> None:
        self.af = airframe
        self.n2_min = airframe.speed_min ** 2
        self.n2_max = airframe.speed_max ** 2
        self.lever_ref = airframe.arm_length_nominal
        self._k = _kernels()
        self._key = None
        self.c = np.eye(4)
        self._cn_inv = np.eye(4)

    def update(self, lengths, folds) -> None:
        """Rebuild C and its normalised inverse if the measured arm state changed.

        No guard here: FlightCore.set_deform refuses ill-conditioned commands
        before the arms ever move.
        """
        lengths = np.asarray(lengths, np.float32)
        folds = np.asarray(folds, np.float32)
        key = lengths.tobytes() + folds.tobytes()
        if key == self._key:
            return
        self._key = key
        af = self.af
        # float64 map for the achieved wrench; the float32 one the kernels invert, as the tick does
        self.c = wrench_map_for(af, lengths.astype(float), folds.astype(float))
        c32 = self._k.wrench_map(lengths, folds, af.kf, af.km)
        _, inv = self._k.alloc_invert(c32, af.kf, af.km, self.lever_ref, 0.0)
        self._cn_inv = inv.reshape(4, 4)

    def allocate(self, wrench, lengths, folds) -> tuple[np.ndarray, int, np.ndarray]:
        """Rotor speeds (rad/s), saturation flags, and the wrench those speeds produce (float64)."""
        self.update(lengths, folds)
        af = self.af
        n2, fl = self._k.alloc_saturate(self._cn_inv, np.asarray(wrench, np.float32).reshape(1, 4), af.kf,
                                        af.km, self.lever_ref, self.n2_min, self.n2_max)
        n2 = np.maximum(n2.reshape(4).astype(float), 0.0)
        return np.sqrt(n2), int(fl.reshape(-1)[0]), self.c @ n2
