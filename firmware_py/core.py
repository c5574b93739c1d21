"""FlightCore: the pure control core of the firmware (no I/O, no clock, no sockets).

It takes one measurement per tick and returns actuator commands, holding all of
its state in preallocated buffers.  Every controller runs in the C kernels (cext,
one C call per tick): the ADRC in float32 or fixed point, the PID and LQR baselines
in float32 (``cext._kernels.PidKernel`` / ``LqrKernel``, cext/include/pfc_base.h),
with the ADRC tick's inputs, outputs and allocation.  The LQR's gains are solved on
the host at parameter change (firmware_py.lqr.HoverLQR), as an MCU port would
precompute them; firmware_py/pid.py and lqr.py stay the baselines' float64 oracles.

Contract (docs/architecture.md)::

    core = FlightCore(airframe, controller="adrc", kernels="float32", params=None)
    core.set_param(name, value) -> bool ; core.get_param(name) ; core.param_names()
    core.arm() / core.disarm() ; core.armed
    core.set_position_target(x, y, z, yaw)              # NED
    core.set_attitude_target(roll, pitch, yaw, thrust_n)
    core.set_deform(arm_index_or_None, length_m, fold_rad) -> (ok, reason)
    est = core.estimate(time_usec, sensors)              # the onboard estimator on one tick of readings
    out = core.tick(time_usec, pos_ned, vel_ned, quat, omega_body, arm_lengths, folds)
    out.rotor_speed_cmd[4], out.arm_length_cmd[4], out.fold_cmd[4], out.flags
    core.eso_state() -> (z1[6], z2[6], z3[6], u[6])

``kernels`` is ``"float32"``, ``"fixed"`` or a kernel backend's ``PREFIX:ARG`` name
(:mod:`firmware_py.kernel_backends`; ``mcu:stm32f405`` is the processor in the loop, which
the lab registers): the backend then runs the ADRC tick and the estimator, and
``core.kernel_backend`` is it.  The baselines have no backend build: under any
``kernels`` (``fixed``, ``mcu:TARGET``) they fly the host's float32 kernels, with the
estimator still the backend's (docs/pil.md).

Flying on sensors is ``est = core.estimate(t, sensors)`` then ``core.tick(t,
est.pos, est.vel, est.quat, est.omega, sensors.enc_lengths, sensors.enc_folds)``;
flying on the truth (the comparison mode) feeds the plant's state to ``tick``.
The two calls stay apart so that the vehicle logic can look at the estimate
(failsafes, landing) before the controller runs on it.
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from prunefc.airframe import Airframe
from prunefc.conventions import SETPOINT_ATTITUDE, SETPOINT_POSITION
from prunefc.geometry import MIN_SINGULAR_VALUE, min_singular_value, wrench_map_for

from . import kernel_backends
from . import params as P
from ._adrc import controller_class, param_vector
from .lqr import HoverLQR

F32 = np.float32

CONTROLLERS = ("adrc", "pid", "lqr")
KERNELS = ("float32", "fixed")

#: how finely set_deform samples the servo path when checking conditioning
_PATH_SAMPLES = 16


class CoreOutput:
    """One tick's commands; the arrays are reused from tick to tick (copy them to keep)."""

    __slots__ = ("rotor_speed_cmd", "arm_length_cmd", "fold_cmd", "flags", "wrench", "att_ref")

    def __init__(self) -> None:
        self.rotor_speed_cmd = np.zeros(4, dtype=F32)
        self.arm_length_cmd = np.zeros(4, dtype=F32)
        self.fold_cmd = np.zeros(4, dtype=F32)
        self.flags = 0
        self.wrench = np.zeros(4, dtype=F32)    # requested [T, Mx, My, Mz]
        self.att_ref = np.zeros(3, dtype=F32)   # attitude reference fed to the inner loop


def _initial_values(params) -> dict[str, float]:
    """Parameter values from a preset name, an override mapping, or None (tuned)."""
    if params is None:
        return P.preset("tuned")
    if isinstance(params, str):
        return P.preset(params)
    values = P.preset(str(params.get("preset", "tuned")))
    for name, value in params.items():
        if name == "preset":
            continue
        ok, reason = P.validate(name, value)
        if not ok:
            raise ValueError(reason)
        values[name] = float(value)
    return values


class FlightCore:
    """The flight controller's core: ADRC (C kernels) or a baseline, plus deformation commands."""

    def __init__(self, airframe: Airframe, controller: str = "adrc", kernels: str = "float32",
                 params: Mapping[str, float] | str | None = None) -> None:
        if controller not in CONTROLLERS:
            raise ValueError(f"controller must be one of {CONTROLLERS}, got {controller!r}")
        # a backend (``mcu:TARGET``: the processor in the loop) flies one of the two builds'
        # arithmetic in its own kernels; FC_KERNELS keeps meaning that arithmetic (0/1)
        self._backend = None
        if kernel_backends.is_backend_name(kernels):
            self._backend = kernel_backends.resolve(kernels)
            arithmetic = self._backend.arithmetic
        elif kernels not in KERNELS:
            raise ValueError(f"kernels must be one of {KERNELS} or PREFIX:TARGET (mcu:stm32f405), got {kernels!r}")
        else:
            arithmetic = kernels
        self.airframe = airframe
        self.dt = 0.001
        self._values = _initial_values(params)
        self._values["FC_CONTROLLER"] = float(CONTROLLERS.index(controller))
        self._values["FC_KERNELS"] = float(KERNELS.index(arithmetic))
        self.out = CoreOutput()
        self._armed = False
        self._mode = SETPOINT_POSITION
        self._sp = np.zeros(4)                   # position target [x, y, z, yaw] or attitude [r, p, y, T]
        self._arm_len_cmd = np.full(4, airframe.arm_length_nominal)
        self._fold_cmd = np.zeros(4)
        self._lever_ref = airframe.arm_length_nominal
        self._kmod = None
        self._adrc = None
        self._baseline = None        # cext PidKernel / LqrKernel when a baseline flies
        self._design = None          # the LQR's host-side design (HoverLQR: K from the Riccati equation)
        self._build_controller()
        from .estimator import OnboardEstimator
        self.estimator = OnboardEstimator(self._estimator_values(),
                                          None if self._backend is None else self._backend.estimator_class())
        self.out.arm_length_cmd[:] = self._arm_len_cmd
        self.out.fold_cmd[:] = self._fold_cmd

    # ------------------------------------------------------------------ the tick's C body
    #: the bound cext FlightTick (None: not bound, or kernels it cannot run); rebuilt with the controller
    flight_tick = None
    _flight_tick_buffers = None

    def bind_flight_tick(self, nav: np.ndarray, enc_lengths: np.ndarray, enc_folds: np.ndarray):
        """Run this core's estimator and controller through one C object per tick from now on
        (``cext._kernels.FlightTick``: the estimate into ``nav``, the control tick, the actuator outputs),
        equal to :meth:`estimate` then :meth:`tick` on the estimate; use it as :meth:`fast_estimate` and
        :meth:`fast_tick`. ``nav`` is a float32 buffer of 13 or 21 words, the encoders' arrays the
        drivers' (4 float32 each). Returns the FlightTick, or None where it cannot run these kernels (a
        kernel backend's, fixed point or the C not built): the two-call path then stays the one."""
        self._flight_tick_buffers = (nav, enc_lengths, enc_folds)
        self._rebind_flight_tick()
        return self.flight_tick

    def _rebind_flight_tick(self) -> None:
        self.flight_tick = None
        bufs = self._flight_tick_buffers
        if bufs is None:
            return
        try:
            from cext._kernels import FlightTick
        except ImportError:
            return
        ctl = self._adrc if self._adrc is not None else self._baseline
        try:
            self.flight_tick = FlightTick(self.estimator.kernel, ctl, float(self.airframe.speed_max), *bufs)
        except TypeError:      # a backend's, fixed point's or a subclassed kernel: its own tick must run
            self.flight_tick = None

    def fast_estimate(self, time_usec: int, sensors) -> list[float]:
        """:meth:`estimate` through the bound FlightTick: the readings' ``updated`` bits consumed, the
        estimate in the bound ``nav`` and the controller's input; returns [pos3, vel3, quat4] floats
        (``flight_tick.healthy`` for the estimator's verdict)."""
        vals = self.flight_tick.estimate(time_usec, sensors.updated)
        sensors.updated = 0
        return vals

    def fast_tick(self) -> CoreOutput:
        """:meth:`tick` on the estimate of the last :meth:`fast_estimate`, through the bound FlightTick;
        the actuator controls and decoded speeds are in ``flight_tick.controls`` / ``.speeds``."""
        out = self.out
        out.flags = self.flight_tick.control()
        return out

    # ------------------------------------------------------------------ model
    def model_mass(self) -> float:
        """The mass the controller believes (airframe total x FC_MASS_SCALE)."""
        return self.airframe.total_mass * self._values["FC_MASS_SCALE"]

    def model_inertia(self) -> np.ndarray:
        """The inertia diagonal the controller believes (Table 2 x FC_INERT_SCALE)."""
        return np.asarray(self.airframe.nominal_inertia) * self._values["FC_INERT_SCALE"]

    @property
    def controller(self) -> str:
        """Active controller name."""
        return CONTROLLERS[int(self._values["FC_CONTROLLER"])]

    @property
    def kernels(self) -> str:
        """Active ADRC kernel build name (a backend's full name, e.g. ``mcu:stm32f405``)."""
        if self._backend is not None:
            return self._backend.name
        return KERNELS[int(self._values["FC_KERNELS"])]

    @property
    def kernel_backend(self):
        """The kernel backend flying this core (``lab.mcu.pil.Processor`` for ``mcu:TARGET``), or None."""
        return self._backend

    def _build_controller(self) -> None:
        name = self.controller
        if name == "adrc":
            if self._backend is not None:
                kmod, cls = self._backend.controller_class()
            else:
                kmod, cls = controller_class(self.kernels)     # ImportError here leaves everything as it was
            self._kmod = kmod
            self._adrc = cls(self._adrc_params())
            self._adrc.set_armed(self._armed)
            self._forward_setpoint()
            # the output arrays are views onto the C output struct: no copy per tick
            self.out.rotor_speed_cmd = self._adrc.rotor_cmd
            self.out.wrench = self._adrc.wrench
            self.out.att_ref = self._adrc.att_ref
            self._baseline = None
        else:
            # the baselines exist as float32 kernels only, whatever FC_KERNELS or the backend says
            kmod, _ = controller_class("float32")          # ImportError here leaves everything as it was
            if name == "pid":
                baseline = kmod.PidKernel(self._baseline_model(), self._values)
                design = None
            else:
                design = self._lqr_design()
                baseline = kmod.LqrKernel(self._baseline_model(), design)
            self._baseline, self._design = baseline, design
            self._baseline.set_armed(self._armed)
            self._adrc = None
            self._forward_setpoint()
            # views onto the kernel's output struct, as for the ADRC
            self.out.rotor_speed_cmd = self._baseline.rotor_cmd
            self.out.wrench = self._baseline.wrench
            self.out.att_ref = self._baseline.att_ref
        self._rebind_flight_tick()

    def _baseline_model(self) -> dict:
        """The model a baseline kernel flies on and allocates with (pfc_base_model_t)."""
        af = self.airframe
        return dict(dt=self.dt, mass=self.model_mass(), g=af.g, inertia=self.model_inertia(), kf=af.kf,
                    km=af.km, speed_min=af.speed_min, speed_max=af.speed_max, lever_ref=self._lever_ref,
                    guard_min=0.006)

    def _lqr_design(self) -> HoverLQR:
        """The LQR's gains for the current model and weights, solved on the host (scipy)."""
        design = HoverLQR(self.model_mass(), self.model_inertia(), self.airframe.g, self.dt)
        design.set_gains(self._values)
        return design

    def _adrc_params(self) -> np.ndarray:
        return param_vector(self._kmod, self._values, self.airframe, self.model_mass(), self.model_inertia(),
                            self._lever_ref)

    def _forward_setpoint(self) -> None:
        target = self._adrc if self._adrc is not None else self._baseline
        if self._mode == SETPOINT_POSITION:
            target.set_position_target(*(float(v) for v in self._sp))
        else:
            target.set_attitude_target(*(float(v) for v in self._sp))

    def _estimator_values(self) -> dict[str, float]:
        """The parameter values with ``EST_GRAVITY`` 0 resolved to the airframe's gravity (what the
        accelerometer reads at rest: the paper's 9.76 m/s^2, not the standard 9.80665)."""
        values = dict(self._values)
        if values.get("EST_GRAVITY", 0.0) == 0.0:
            values["EST_GRAVITY"] = float(self.airframe.g)
        return values

    # ------------------------------------------------------------------ parameters
    def param_names(self) -> list[str]:
        """Every parameter name, in table order."""
        return list(P.PARAMS)

    def get_param(self, name: str) -> float:
        """Current value of a parameter (KeyError for an unknown name)."""
        return self._values[name]

    def set_param(self, name: str, value: float) -> bool:
        """Set one parameter; False (state unchanged) if unknown, out of range or non-finite."""
        ok, _ = P.validate(name, value)
        if not ok:
            return False
        old = self._values[name]
        self._values[name] = float(value)
        if P.PARAMS[name].field.startswith("est."):
            self.estimator.set_params(self._estimator_values())
            return True
        if name == "FC_KERNELS" and self._backend is not None and float(value) != old:
            # the backend's image is built for one arithmetic (mcu:stm32f103 is the fixed build)
            self._values[name] = old
            return False
        if name == "FC_KERNELS" and self._adrc is None:
            # a baseline flies the float32 kernels under either arithmetic: nothing to rebuild
            # (the value takes effect when FC_CONTROLLER selects the ADRC again)
            return True
        if name in ("FC_CONTROLLER", "FC_KERNELS"):
            if float(value) != old:
                try:
                    self._build_controller()
                except ImportError:
                    # that build is not available (raised before anything was replaced): keep flying
                    self._values[name] = old
                    return False
            return True
        if self._adrc is not None:
            self._adrc.set_params(self._adrc_params())
            return True
        # a baseline: in place, between ticks, its integrators kept (as the ADRC keeps its states)
        model_changed = name in ("FC_MASS_SCALE", "FC_INERT_SCALE")
        if model_changed:
            self._baseline.set_model(self._baseline_model())
        if self.controller == "pid":
            self._baseline.set_params(self._values)
        elif model_changed:
            # K depends on the model and on the weights: re-solved on the host, then copied in
            # (the integrals are kept, re-clamped to the new limits)
            self._design = self._lqr_design()
            self._baseline.set_params(self._design)
        elif name.startswith("LQR_") or name == "FC_TILT_MAX":
            self._design.set_gains(self._values)
            self._baseline.set_params(self._design)
        return True

    def params(self) -> dict[str, float]:
        """A copy of every parameter value."""
        return dict(self._values)

    # ------------------------------------------------------------------ commands
    @property
    def armed(self) -> bool:
        """True between arm() and disarm()."""
        return self._armed

    def arm(self) -> None:
        """Arm: the controller states are re-seeded from the next measurement."""
        if not self._armed:
            self._armed = True
            if self._adrc is not None:
                self._adrc.reset()          # TD/ESO re-seed from the next measurement
                self._adrc.set_armed(True)
            else:
                self._baseline.reset()      # integrators, D memory, last flags, nominal allocation
                self._baseline.set_armed(True)

    def disarm(self) -> None:
        """Disarm: rotors commanded to zero from the next tick."""
        self._armed = False
        if self._adrc is not None:
            self._adrc.set_armed(False)
        else:
            self._baseline.set_armed(False)

    def set_position_target(self, x: float, y: float, z: float, yaw: float) -> bool:
        """Position target, NED metres, yaw rad. Returns False (ignored) on a non-finite value."""
        v = (x, y, z, yaw)
        if not all(math.isfinite(float(a)) for a in v):
            return False
        if self._mode != SETPOINT_POSITION:
            self._mode = SETPOINT_POSITION
        self._sp[:] = v
        self._forward_setpoint()
        return True

    def set_attitude_target(self, roll: float, pitch: float, yaw: float, thrust_n: float) -> bool:
        """Attitude target (rad) with a collective thrust (N). False on non-finite or negative thrust."""
        v = (roll, pitch, yaw, thrust_n)
        if not all(math.isfinite(float(a)) for a in v) or thrust_n < 0.0:
            return False
        tilt = float(self._values["FC_TILT_MAX"])
        if abs(roll) > tilt or abs(pitch) > tilt:
            return False
        self._mode = SETPOINT_ATTITUDE
        self._sp[:] = v
        self._forward_setpoint()
        return True

    @property
    def mode(self) -> int:
        """SETPOINT_POSITION or SETPOINT_ATTITUDE."""
        return self._mode

    @property
    def setpoint(self) -> np.ndarray:
        """The active setpoint (a copy): [x, y, z, yaw] or [roll, pitch, yaw, thrust]."""
        return self._sp.copy()

    def deform_command(self) -> tuple[np.ndarray, np.ndarray]:
        """Commanded arm lengths (m) and folds (rad), copies."""
        return self._arm_len_cmd.copy(), self._fold_cmd.copy()

    def check_arm_state(self, lengths, folds) -> tuple[bool, str]:
        """Range and conditioning check of one arm configuration."""
        af = self.airframe
        lengths = np.asarray(lengths, float)
        folds = np.asarray(folds, float)
        if not (np.all(np.isfinite(lengths)) and np.all(np.isfinite(folds))):
            return False, "non-finite arm state"
        eps = 1e-9
        if np.any(lengths < af.arm_length_min - eps) or np.any(lengths > af.arm_length_max + eps):
            return False, f"length outside [{af.arm_length_min}, {af.arm_length_max}] m"
        if np.any(folds < af.fold_min - eps) or np.any(folds > af.fold_max + eps):
            return False, f"fold outside [{af.fold_min_deg:g}, {af.fold_max_deg:g}] deg"
        sv = min_singular_value(wrench_map_for(af, lengths, folds), self._lever_ref)
        if sv < MIN_SINGULAR_VALUE:
            return False, (f"allocation ill-conditioned: min singular value {sv:.3g} < {MIN_SINGULAR_VALUE} "
                           f"at lengths {np.round(lengths, 3).tolist()} folds(deg) "
                           f"{np.round(np.degrees(folds), 1).tolist()}")
        return True, "ok"

    def _servo_path(self, l0, f0, l1, f1):
        """Arm states along the rate-limited servo motion from (l0, f0) to (l1, f1)."""
        af = self.airframe
        tl = np.abs(l1 - l0) / af.arm_length_rate
        tf = np.abs(f1 - f0) / af.arm_fold_rate
        t_end = float(max(tl.max(), tf.max()))
        if t_end <= 0.0:
            return
        for k in range(1, _PATH_SAMPLES + 1):
            t = t_end * k / _PATH_SAMPLES
            sl = np.where(tl > 0, np.minimum(t / np.where(tl > 0, tl, 1.0), 1.0), 1.0)
            sf = np.where(tf > 0, np.minimum(t / np.where(tf > 0, tf, 1.0), 1.0), 1.0)
            yield l0 + sl * (l1 - l0), f0 + sf * (f1 - f0)

    def set_deform(self, arm_index: int | None, length_m: float, fold_rad: float) -> tuple[bool, str]:
        """Command one arm (index 0..3) or all (None) to a length and fold.

        Validated before anything changes: finite values, the airframe's ranges,
        and the allocation's conditioning (smallest singular value of the
        normalised wrench map, guard ``prunefc.geometry.MIN_SINGULAR_VALUE``) at
        the target *and* along the servo path from the current command (the
        servos move each joint at its own rate limit).  Refused -> unchanged.
        """
        if arm_index is not None:
            if isinstance(arm_index, bool) or not isinstance(arm_index, (int, np.integer)) \
                    or not 0 <= int(arm_index) <= 3:
                return False, f"arm index must be 0..3 or None, got {arm_index!r}"
        try:
            length_m = float(length_m)
            fold_rad = float(fold_rad)
        except (TypeError, ValueError):
            return False, "length and fold must be numbers"
        if not (math.isfinite(length_m) and math.isfinite(fold_rad)):
            return False, "non-finite length or fold"
        lengths = self._arm_len_cmd.copy()
        folds = self._fold_cmd.copy()
        idx = slice(None) if arm_index is None else int(arm_index)
        lengths[idx] = length_m
        folds[idx] = fold_rad
        ok, reason = self.check_arm_state(lengths, folds)
        if not ok:
            return False, reason
        for lp, fp in self._servo_path(self._arm_len_cmd, self._fold_cmd, lengths, folds):
            ok, reason = self.check_arm_state(lp, fp)
            if not ok:
                return False, "on the way: " + reason
        self._arm_len_cmd[:] = lengths
        self._fold_cmd[:] = folds
        self.out.arm_length_cmd[:] = lengths
        self.out.fold_cmd[:] = folds
        return True, "ok"

    # ------------------------------------------------------------------ tick
    def estimate(self, time_usec: int, sensors):
        """Run the onboard estimator on one tick of readings (a ``firmware_py.sensing.SensorInput``).

        Returns the estimator, whose ``pos``, ``vel``, ``quat`` and ``omega`` are
        the state to fly on and ``healthy`` / ``status`` its verdict; the
        readings' ``updated`` bits are consumed.
        """
        est = self.estimator
        est.step(time_usec, sensors)
        sensors.consumed()
        return est

    def tick(self, time_usec: int, pos_ned, vel_ned, quat, omega_body, arm_lengths, folds) -> CoreOutput:
        """One control step (dt = 1 ms): measurement in (float32 arrays), commands out.

        Disarmed: rotors commanded to the airframe's speed_min (zero on the paper's),
        controller states held for re-seeding.
        """
        out = self.out
        if self._adrc is not None:
            out.flags = self._adrc.tick(pos_ned, vel_ned, quat, omega_body, arm_lengths, folds)
            return out
        out.flags = self._baseline.tick(pos_ned, vel_ned, quat, omega_body, arm_lengths, folds)
        return out

    def eso_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """ESO states (z1, z2, z3) and last applied virtual control u, 6 channels each (zeros for baselines)."""
        if self._adrc is not None:
            return self._adrc.eso_state()
        z = np.zeros(6)
        return z, z.copy(), z.copy(), z.copy()
