"""The onboard state estimator the firmware flies on: the C estimator (cext) fed from the parameter table.

``OnboardEstimator`` wraps ``cext._kernels.Estimator`` (cext/include/pfc_est.h: a
15-state error-state EKF, or a complementary filter, docs/estimator.md).  It is
built from the firmware's parameter values (the ``est.*`` rows of
:mod:`firmware_py.params`), runs one C call per 1 ms tick and exposes the C
output struct as float32 views, so that a tick creates no Python objects::

    est = OnboardEstimator(values)            # values: name -> value (params.preset())
    status = est.step(time_usec, sens)        # sens: firmware_py.sensing.SensorInput or alike
    est.pos, est.vel, est.quat, est.omega     # NED m, m/s, [w,x,y,z] body->NED, rad/s body
    est.gyro_bias, est.accel_bias, est.var_pos, est.var_vel, est.var_att
    est.test_ratios                           # [vel, pos (horizontal), hgt, mag]: > 1 rejected
    est.status, est.healthy, est.report()

``sens`` is any object with float32 ``gyro``, ``accel``, ``mag``, ``gps_pos``,
``gps_vel`` (3 each), scalars ``baro_alt``, ``gps_eph``, ``gps_epv``, ``gps_yaw``
and the ``updated`` bits (``SENS_*``); or a packed float32 vector in ``SENS_LAYOUT``
order (19 words, or 20 with the bits as the last word); or ``est.sens``, the C
input struct itself (fill its views in place, no copy).
"""
from __future__ import annotations

import math

from collections.abc import Mapping

import numpy as np

from . import params as P

try:
    from cext import _kernels as _k
except ImportError as exc:  # pragma: no cover - the build is a setup step
    _k = None
    _IMPORT_ERROR = exc
else:
    _IMPORT_ERROR = None

F32 = np.float32

SENS_IMU, SENS_MAG, SENS_BARO, SENS_GPS, SENS_GPS_YAW = 1, 2, 4, 8, 16

#: firmware parameter name -> pfc_est_params_t field, for the estimator rows of the table
PARAM_FIELDS: dict[str, str] = {p.name: p.field[4:] for p in P.PARAMS.values() if p.field.startswith("est.")}


def _module():
    if _k is None:
        raise ImportError("cext._kernels is not built; run `make setup` or "
                          "`PRUNEFC_BUILD_ONLY=cext/ python setup.py build_ext --inplace`") from _IMPORT_ERROR
    return _k


def param_vector(values: Mapping[str, float] | None = None) -> np.ndarray:
    """float32 vector in the C field order (cext EST_PARAM_NAMES): the C defaults, then every
    estimator row of ``values`` (firmware names) that is present.  ``dt`` stays 1 ms; an
    ``EST_GRAVITY`` of 0 (the table's "the airframe's") keeps the C default, the standard g:
    :class:`firmware_py.core.FlightCore` resolves it to its airframe's first."""
    k = _module()
    vec = np.array(k.est_default_params(), dtype=F32)
    if values:
        for name, field in PARAM_FIELDS.items():
            if name in values and not (name == "EST_GRAVITY" and values[name] == 0.0):   # 0: keep the default
                vec[k.EST_PARAM_INDEX[field]] = float(values[name])
    vec[k.EST_PARAM_INDEX["dt"]] = 0.001
    return vec


class SensorSample:
    """The estimator's input struct as float32 views (what ``OnboardEstimator.sens`` is).

    Fill ``gyro``, ``accel``, ``mag``, ``gps_pos``, ``gps_vel`` in place and set the
    scalars and ``updated``; ``OnboardEstimator.step(t, est.sens)`` then copies nothing.
    """

    __slots__ = ("_buf", "gyro", "accel", "mag", "gps_pos", "gps_vel", "updated")

    def __init__(self, est) -> None:
        self._buf = est.sens_buffer
        self.gyro, self.accel, self.mag = est.gyro, est.accel, est.mag
        self.gps_pos, self.gps_vel = est.gps_pos, est.gps_vel
        self.updated = 0

    @property
    def baro_alt(self) -> float:
        return float(self._buf[9])

    @baro_alt.setter
    def baro_alt(self, v: float) -> None:
        self._buf[9] = v

    @property
    def gps_eph(self) -> float:
        return float(self._buf[16])

    @gps_eph.setter
    def gps_eph(self, v: float) -> None:
        self._buf[16] = v

    @property
    def gps_epv(self) -> float:
        return float(self._buf[17])

    @gps_epv.setter
    def gps_epv(self, v: float) -> None:
        self._buf[17] = v

    @property
    def gps_yaw(self) -> float:
        return float(self._buf[18])

    @gps_yaw.setter
    def gps_yaw(self, v: float) -> None:
        self._buf[18] = v


def _sqrt(x: float) -> float:
    """numpy's sqrt of a float: NaN for a negative one (a covariance gone bad reports, it does not raise)."""
    return math.sqrt(x) if x >= 0.0 else math.nan


class OnboardEstimator:
    """The C estimator with the firmware's parameters; see the module docstring."""

    def __init__(self, values: Mapping[str, float] | None = None, kernel_class=None) -> None:
        """``kernel_class``: what builds the C estimator from its parameter vector, default
        ``cext._kernels.Estimator``; a kernel backend's (firmware_py.kernel_backends) otherwise."""
        k = _module()
        self._k = k
        self._est = (kernel_class or k.Estimator)(param_vector(values))
        e = self._est
        self.pos, self.vel, self.quat, self.omega = e.pos, e.vel, e.quat, e.omega
        #: pos, vel, quat, omega as one view (the C output struct starts with them), for a one-copy read
        self.navigation = e.output_buffer[0:13]
        self.gyro_bias, self.accel_bias = e.gyro_bias, e.accel_bias
        self.var_pos, self.var_vel, self.var_att = e.var_pos, e.var_vel, e.var_att
        self.test_ratios = e.test_ratios
        self.sens = SensorSample(e)
        self._diverged = k.EST_DIVERGED

    # ------------------------------------------------------------------ parameters
    def set_params(self, values: Mapping[str, float]) -> None:
        """Take the estimator rows of ``values`` (others ignored); effective next tick, no reset.
        A change of EST_TYPE switches the filter and keeps the state (docs/estimator.md)."""
        self._est.set_params(param_vector(values))

    def params(self) -> dict[str, float]:
        """The C parameter struct by field name (for inspection)."""
        return {n: float(v) for n, v in zip(self._k.EST_PARAM_NAMES, self._est.params)}

    def reset(self) -> None:
        """Forget everything: the next tick with a valid IMU sample re-aligns at the origin."""
        self._est.reset()

    # ------------------------------------------------------------------ the tick
    def step(self, time_usec: int, sens) -> int:
        """One 1 ms tick on the readings ``sens`` (see the module docstring); returns the status bits."""
        e = self._est
        if sens is self.sens or getattr(sens, "bound_to", None) is self.sens:    # the struct itself: no copy
            return e.step(time_usec, sens.updated)
        if isinstance(sens, np.ndarray):
            if sens.shape[0] > self._k.SENS_NFLOATS:
                return e.step_packed(time_usec, sens[:self._k.SENS_NFLOATS], int(sens[self._k.SENS_NFLOATS]))
            raise ValueError(f"a packed sensor vector needs the updated bits as word {self._k.SENS_NFLOATS}")
        return e.step_values(time_usec, sens.gyro, sens.accel, sens.mag, sens.baro_alt, sens.gps_pos,
                             sens.gps_vel, sens.gps_eph, sens.gps_epv, sens.updated, getattr(sens, "gps_yaw", 0.0))

    @property
    def status(self) -> int:
        """PFC_EST_* bits of the last tick: bits 0..15 are MAVLink ESTIMATOR_STATUS_FLAGS."""
        return self._est.status

    @property
    def healthy(self) -> bool:
        """The estimate exists (a valid IMU sample has aligned it) and has not diverged."""
        return bool(self._est.initialised) and not (self._est.status & self._diverged)

    @property
    def diverged(self) -> bool:
        return bool(self._est.status & self._diverged)

    @property
    def aligned(self) -> bool:
        """Tilt aligned from the accelerometer and yaw from the magnetometer (or the GNSS heading)."""
        return bool(self._est.status & self._k.EST_ALIGNED)

    def report(self) -> tuple[int, tuple[float, float, float, float], tuple[float, float]]:
        """For ESTIMATOR_STATUS: (status bits, (vel, pos_horiz, pos_vert, mag) test ratios,
        (horizontal, vertical) position accuracy in m, 1-sigma from the covariance)."""
        r = self.test_ratios.tolist()
        vp = self.var_pos.tolist()
        return int(self._est.status), (r[0], r[1], r[2], r[3]), (_sqrt(vp[0] + vp[1]), _sqrt(vp[2]))

    @property
    def job(self) -> str:
        """The heavy job the last tick ran: none, predict, gps_vel, gps_pos, mag, gps_yaw, baro."""
        return self._k.EST_JOBS[self._est.job]

    @property
    def kernel(self):
        """The Cython ``cext._kernels.Estimator`` (covariance ``P``, nominal state, batch ``run``)."""
        return self._est
