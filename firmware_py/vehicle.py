"""Supervisory state of the firmware: armed state, landed state, takeoff, landing, geofence, failsafes.

Pure logic on top of :class:`firmware_py.core.FlightCore`: no I/O.  Each
request (arm, takeoff, land, a setpoint, a deform) is checked against the
vehicle's state and the firmware's own parameters and either applied to the
core or refused with a reason; a refusal changes nothing.  The links turn the
outcome into ``COMMAND_ACK`` results and ``STATUSTEXT`` (firmware_py.commands).

Decisions (docs/mavlink.md, "Vehicle logic"):

- *Home* is the position at the first plant state after boot and at every
  accepted arm on the ground; ``MAV_CMD_DO_SET_HOME`` moves it (until the next
  such arm).  It is the geofence's centre and the reference of its height limit.
- *The ground* is where the vehicle last armed on the ground (the first plant
  state before that): heights of takeoff and landing are above it
  (``ground_z - z``, NED), so a home moved elsewhere cannot make the land
  detector think it is flying.
- *On the ground* means less than ``LND_HEIGHT`` above the ground and slower than
  0.3 m/s; the firmware has no other ground sensor.
- *Takeoff* sets one position target ``TKO height`` above the current point;
  the core's tracking differentiator shapes the climb.  Landed state becomes
  IN_AIR once 90 % of the height is reached.
- *Land* ramps the height target down at ``LND_SPEED`` to 0.3 m below home
  (so the vehicle settles on the ground rather than hovering over it); when it
  has been on the ground for ``LND_DISARM_S`` it disarms.
- *Geofence*: position setpoints and takeoff heights outside ``GF_RADIUS``
  (horizontal, from home) or ``[0, GF_ALT_MAX]`` (height) are refused.
- *Modes* (:mod:`firmware_py.modes`): a mode request is judged by the mode
  machine and carried out here.  Setpoint streams act in OFFBOARD (a stream
  that starts in IDLE or POSITION selects it), never in LAND, RTL or MISSION.
- *Velocity setpoints*: the core tracks positions, so a velocity target moves
  the position target at that velocity every control tick (1 kHz); a velocity
  target older than ``OFF_VEL_TOUT`` stops the motion (hold where the target is).
- *Mission*: the stored mission (:mod:`firmware_py.mission`) is flown in MISSION by
  :mod:`firmware_py.auto`, its targets moving at ``MIS_SPEED`` (or a DO_CHANGE_SPEED) and
  checked against the geofence; a final land or return hands over to LAND or RTL, else it holds.
- *Return to launch*: climb to ``RTL_ALT`` above home if lower, fly to over home,
  land; the target moves at ``RTL_SPEED`` along each leg, and a leg ends when the
  vehicle is within ``RTL_REACHED_M`` of its end and nearly still.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from firmware_py import auto as A
from firmware_py import mission as MS
from firmware_py import modes as M
from firmware_py.params import Param
from prunefc.attitude import euler_from_quaternion
from prunefc.conventions import (  # HEARTBEAT custom_mode values: one definition, shared with the ground station
    MODE_ATTITUDE,
    MODE_IDLE,
    MODE_LAND,
    MODE_MISSION,
    MODE_NAMES,  # noqa: F401 - re-exported: firmware_py.vehicle.MODE_* name the vehicle's modes
    MODE_OFFBOARD,
    MODE_POSITION,
    MODE_RTL,
    MODE_TAKEOFF,
)
from prunefc.geodesy import geodetic, ned_from_geodetic
from prunefc.wallclock import WallClock

# MAV_RESULT values (common.xml)
ACCEPTED = 0
TEMPORARILY_REJECTED = 1
DENIED = 2
UNSUPPORTED = 3
FAILED = 4

# MAV_LANDED_STATE
LANDED_UNDEFINED = 0
LANDED_ON_GROUND = 1
LANDED_IN_AIR = 2
LANDED_TAKEOFF = 3
LANDED_LANDING = 4

#: magic number of COMPONENT_ARM_DISARM param2 that forces a disarm in flight (as PX4 and ArduPilot)
FORCE_DISARM_MAGIC = 21196

#: the firmware's own parameters (names <= 16 chars), same row type as the flight core's
FIRMWARE_PARAMS: dict[str, Param] = {p.name: p for p in (
    Param("GF_RADIUS", 50.0, 1.0, 10000.0, "m", "geofence: max horizontal distance of a setpoint from home", "fw.gf_radius"),
    Param("GF_ALT_MAX", 30.0, 1.0, 10000.0, "m", "geofence: max setpoint height above home", "fw.gf_alt_max"),
    Param("TKO_ALT", 2.5, 0.3, 10000.0, "m", "takeoff height when NAV_TAKEOFF param7 is NaN", "fw.tko_alt"),
    Param("LND_SPEED", 0.5, 0.05, 5.0, "m/s", "landing descent rate", "fw.lnd_speed"),
    Param("LND_HEIGHT", 0.15, 0.01, 2.0, "m", "height above home under which the vehicle counts as on the ground", "fw.lnd_height"),
    Param("LND_DISARM_S", 0.5, 0.0, 30.0, "s", "time on the ground before a landing disarms", "fw.lnd_disarm_s"),
    Param("FS_GCS_TIMEOUT", 5.0, 0.0, 300.0, "s", "GCS heartbeat lost after this long (firmware and wall time; 0 off)",
          "fw.fs_gcs_timeout"),
    Param("FS_GCS_LAND_S", 10.0, 0.0, 600.0, "s", "GCS lost: hold this long, then land", "fw.fs_gcs_land_s"),
    Param("FS_SP_TIMEOUT", 0.5, 0.0, 60.0, "s", "attitude-target stream lost after this long -> position hold (0 off)",
          "fw.fs_sp_timeout"),
    Param("FS_TILT_MAX", 60.0, 0.0, 180.0, "deg", "tilt beyond this triggers FS_ACTION (0 off)", "fw.fs_tilt_max"),
    Param("FS_ACTION", 0, 0, 1, "-", "tilt / non-finite state failsafe: 0 disarm, 1 land", "fw.fs_action",
          integer=True),
    Param("RTL_ALT", 5.0, 0.5, 10000.0, "m", "return to launch: climb to this height above home if lower "
          "(at most GF_ALT_MAX)", "fw.rtl_alt"),
    Param("RTL_SPEED", 1.0, 0.1, 10.0, "m/s", "return to launch: speed of the target along the climb and the way home",
          "fw.rtl_speed"),
    Param("OFF_VEL_TOUT", 0.5, 0.05, 10.0, "s", "offboard velocity target older than this -> hold", "fw.off_vel_tout"),
    Param("MIS_SPEED", 1.0, 0.1, 10.0, "m/s", "mission: speed of the target along a leg until a DO_CHANGE_SPEED",
          "fw.mis_speed"),
    Param("MIS_ACC_RAD", 0.3, 0.05, 100.0, "m", "mission: waypoint acceptance radius when the item's param2 is 0",
          "fw.mis_acc_rad"),
    Param("MIS_DFM_TOUT", 10.0, 0.5, 120.0, "s", "mission: a deform item goes on after this if the arms lag",
          "fw.mis_dfm_tout"),
)}

_GROUND_SPEED = 0.3      # m/s: slower than this near home counts as on the ground
#: how far below home (m) a target may lie before the geofence refuses it: home is the estimate of the
#: moment it was taken, so it is only known to the estimate's height error (RTK-class 1.6 cm 1-sigma; a
#: vehicle started hovering took home in the air, and a target at the very height it hovers at read
#: 5 mm "below home" and was refused); 0.1 m is six of those sigmas and far from the ground
HOME_FLOOR_TOL_M = 0.1
_LAND_BELOW = 0.3        # m: the landing ramp ends this far below home
#: m: a return-to-launch leg is done when the vehicle is this close to the leg's end, and slower than
#: _GROUND_SPEED (then the next leg starts)
RTL_REACHED_M = 0.3
#: return-to-launch legs
RTL_CLIMB, RTL_HOME, RTL_LAND = 1, 2, 3
_WIRE_TOL = 1e-6         # m or rad: float32 rounding of a range limit on the wire is not "out of range"


def _finite(*vals: float) -> bool:
    return all(math.isfinite(v) for v in vals)


@dataclass
class Outcome:
    """Result of a request: a MAV_RESULT and, when refused or notable, a reason for STATUSTEXT."""

    result: int
    reason: str = ""

    @property
    def ok(self) -> bool:
        return self.result == ACCEPTED


class Vehicle:
    """Arming, takeoff/land sequencing, setpoint checks and the geofence around one FlightCore."""

    def __init__(self, core, airframe, wall: WallClock) -> None:
        self.core = core
        # the GCS-lost failsafe needs both firmware and wall time to pass (a held plant must not trip it);
        # firmware time comes with each call, wall time only from this clock
        self._wall = wall
        self.airframe = airframe
        self.values = {name: p.default for name, p in FIRMWARE_PARAMS.items()}
        self.armed = False
        self.mode = MODE_IDLE
        self.landed_state = LANDED_UNDEFINED
        self.have_state = False
        self.state_finite = True
        self.time_us = 0
        self.pos = (0.0, 0.0, 0.0)
        self.vel = (0.0, 0.0, 0.0)
        self._quat = [1.0, 0.0, 0.0, 0.0]
        self.home = (0.0, 0.0, 0.0)
        self.home_set = False
        self.ground_z = 0.0          # NED z of the ground the vehicle last stood on (heights are above it)
        self.home_changes = 0        # counts every change of home (first state, arm, DO_SET_HOME)
        # the accepted targets, reported in POSITION_TARGET_LOCAL_NED
        self.target_pos = (0.0, 0.0, 0.0)
        self.target_yaw = 0.0
        self.target_att = (0.0, 0.0, 0.0, 0.0)   # roll, pitch, yaw, thrust N
        self.deform_refused = False
        # offboard velocity target: per axis (x, y, z NED, m/s) or None where the axis holds its position;
        # yaw rate rad/s or None; integrated into the position target every control tick
        self.target_vel: tuple[float | None, float | None, float | None] = (None, None, None)
        self.target_yaw_rate: float | None = None
        self._vel_sp_us = 0
        self._vel_last_us = 0
        # return to launch: the current leg, its start point and the time it started
        self.rtl_leg = 0
        self._rtl_from = (0.0, 0.0, 0.0)
        self._rtl_to = (0.0, 0.0, 0.0)
        self._rtl_t0 = 0
        self._land_t0 = 0
        self._land_z0 = 0.0
        self._ground_since: int | None = None
        self._takeoff_height = 0.0
        self.events: list[str] = []   # notable happenings for STATUSTEXT (drained by the app)
        # failsafe bookkeeping (firmware time in us, wall time in s)
        self.gcs_seen_us: int | None = None
        self.gcs_seen_wall = 0.0
        self.gcs_lost = False
        self._gcs_lost_us = 0
        self.att_sp_us = 0
        self.failsafes = 0
        self._nonfinite_since: int | None = None
        # the stored mission (the GCS handler uploads it) and the run through it while in MISSION
        self.missions = MS.MissionStore()
        self.flight: A.MissionFlight | None = None
        #: items done (MISSION_ITEM_REACHED) and whether the current item moved, drained by the app
        self.mission_reached: list[int] = []
        self.mission_current_changed = False
        self._arms_meas: tuple = ((0.0,) * 4, (0.0,) * 4)

    # --- parameters ---------------------------------------------------------------------------
    def get_param(self, name: str) -> float:
        """A firmware parameter's value."""
        return self.values[name]

    def set_param(self, name: str, value: float) -> bool:
        """Set a firmware parameter (the store has validated the range)."""
        self.values[name] = float(value)
        if name == "FS_TILT_MAX":
            self._tilt_cos = None
        return True

    _tilt_cos = None

    def _tilt_cos_min(self) -> float:
        # cos(FS_TILT_MAX), worked out when the parameter changes rather than every tick
        if self._tilt_cos is None:
            self._tilt_cos = math.cos(math.radians(min(self.values["FS_TILT_MAX"], 180.0)))
        return self._tilt_cos

    # --- state ----------------------------------------------------------------------------------
    def height(self) -> float:
        """Height above the ground the vehicle last stood on, metres."""
        return self.ground_z - self.pos[2]

    def on_ground(self) -> bool:
        """Near home height and nearly still (the firmware's land detector)."""
        vx, vy, vz = self.vel
        return (self.height() < self.values["LND_HEIGHT"]
                and vx * vx + vy * vy + vz * vz < _GROUND_SPEED * _GROUND_SPEED)

    def observe(self, time_us: int, pos, vel, quat, arms=None, folds=None) -> None:
        """Take the latest plant state (called by the control task before the core's tick); ``arms`` and
        ``folds`` (measured lengths m, folds rad) tell a mission's deform item when the arms got there."""
        p = pos.tolist() if hasattr(pos, "tolist") else [float(v) for v in pos]
        v = vel.tolist() if hasattr(vel, "tolist") else [float(x) for x in vel]
        q = quat.tolist() if hasattr(quat, "tolist") else [float(x) for x in quat]
        self.observe_flat(time_us, p + v + q, arms, folds)

    def observe_flat(self, time_us: int, s: list, arms=None, folds=None) -> None:
        """:meth:`observe` with the state as one list of floats [pos3, vel3, quat4] (what the control
        task's C body returns)."""
        if arms is not None and folds is not None:
            self._arms_meas = (arms, folds)
        # one sum is non-finite iff some element is (or the sum overflows: absurd values anyway)
        self.state_finite = math.isfinite(s[0] + s[1] + s[2] + s[3] + s[4] + s[5] + s[6] + s[7] + s[8] + s[9])
        if not self.state_finite:
            self._nonfinite(time_us)
            return
        self._nonfinite_since = None
        self.time_us = time_us
        self.pos = (s[0], s[1], s[2])
        self.vel = (s[3], s[4], s[5])
        q = self._quat = s[6:10]
        if not self.home_set:
            self._take_home(self.pos)
            self.target_pos = self.pos
            self.target_yaw = self.yaw
        self.have_state = True
        self._update_landed(time_us)
        if self.armed:
            self._check_failsafes(time_us, q)      # may land, hold or disarm: read again below
            if self.armed and self.mode == MODE_OFFBOARD and self._velocity_active():
                self._velocity_step(time_us)
            if self.armed and self.mode == MODE_MISSION and self.flight is not None:
                self._mission_step(time_us)

    @property
    def yaw(self) -> float:
        """Measured yaw (rad), from the last finite quaternion."""
        return euler_from_quaternion(self._quat)[2]

    # --- failsafes (docs/mavlink.md "Failsafes") -----------------------------------------------------
    def gcs_heartbeat(self, now_us: int) -> None:
        """A ground station's HEARTBEAT arrived at firmware time ``now_us``."""
        self.gcs_seen_us = now_us
        self.gcs_seen_wall = self._wall.monotonic()
        if self.gcs_lost:
            self.gcs_lost = False
            self.events.append("GCS regained (the failsafe action stays until a new command)")

    def _check_failsafes(self, now_us: int, q) -> None:
        vals = self.values
        # excessive tilt: cos(tilt) = 1 - 2 (x^2 + y^2) for a unit quaternion body -> NED
        tilt_max = vals["FS_TILT_MAX"]
        if tilt_max > 0.0:
            c = 1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2])
            if c < self._tilt_cos_min():
                tilt = math.degrees(math.acos(max(-1.0, min(1.0, c))))
                self._failsafe_action(f"failsafe: tilt {tilt:.0f} deg beyond FS_TILT_MAX={tilt_max:g}", now_us)
                return
        # attitude-target stream lost: hold the current position
        sp_to = vals["FS_SP_TIMEOUT"]
        if sp_to > 0.0 and self.mode == MODE_ATTITUDE and now_us - self.att_sp_us > sp_to * 1e6:
            self.failsafes += 1
            self._hold_here()
            self.events.append(f"failsafe: no attitude target for {sp_to:g} s: hold")
        # GCS lost: hold, then land (only once a GCS has been heard since boot)
        gcs_to = vals["FS_GCS_TIMEOUT"]
        if gcs_to > 0.0 and self.gcs_seen_us is not None:
            if not self.gcs_lost:
                if now_us - self.gcs_seen_us > gcs_to * 1e6 and self._wall.monotonic() - self.gcs_seen_wall > gcs_to:
                    self.gcs_lost = True
                    self._gcs_lost_us = now_us
                    self.failsafes += 1
                    if self.mode not in (MODE_LAND, MODE_RTL):   # already coming down / home
                        self._hold_here()
                    self.events.append(f"failsafe: GCS lost for {gcs_to:g} s, holding position")
            elif self.mode not in (MODE_LAND, MODE_RTL) and now_us - self._gcs_lost_us > vals["FS_GCS_LAND_S"] * 1e6:
                self.land(now_us)
                self.events.append("failsafe: GCS still lost, landing")

    def _hold_here(self) -> None:
        self._stop_velocity()
        self.rtl_leg = 0
        x, y, z = self.pos
        self.target_pos = (x, y, z)
        self.target_yaw = self.yaw
        self.core.set_position_target(x, y, z, self.target_yaw)
        self.mode = MODE_POSITION

    def _failsafe_action(self, reason: str, now_us: int) -> None:
        self.failsafes += 1
        if int(self.values["FS_ACTION"]) == 1 and self.state_finite:
            if self.mode != MODE_LAND:
                self.land(now_us)
                self.events.append(reason + ": landing")
        else:
            self._disarm()
            self.events.append(reason + ": disarmed")

    def estimator_failed(self, reason: str, now_us: int) -> None:
        """The onboard estimator reports itself diverged: the failsafe action, once per failure."""
        if not self.armed or self._estimator_failed:
            return
        self._estimator_failed = True
        self._failsafe_action(f"failsafe: estimator {reason}", now_us)

    def estimator_recovered(self) -> None:
        """The estimator is healthy again (a later failure counts anew)."""
        self._estimator_failed = False

    _estimator_failed = False

    def _nonfinite(self, now_us: int) -> None:
        """A non-finite plant state: FS_ACTION disarm at once; land cannot fly blind, so it waits 0.1 s first."""
        if not self.armed:
            return
        if self._nonfinite_since is None:
            self._nonfinite_since = now_us
        if int(self.values["FS_ACTION"]) == 0 or now_us - self._nonfinite_since > 100_000:
            self.failsafes += 1
            self._disarm()
            self.events.append("failsafe: state estimate not finite: disarmed")

    def _update_landed(self, now_us: int) -> None:
        if not self.armed:
            self.landed_state = LANDED_ON_GROUND if self.on_ground() else LANDED_IN_AIR
            return
        if self.mode == MODE_TAKEOFF:
            self.landed_state = LANDED_TAKEOFF
            if self.height() >= 0.9 * self._takeoff_height:
                self.mode = MODE_POSITION
                self.landed_state = LANDED_IN_AIR
                self.events.append(f"takeoff complete at {self.height():.2f} m")
        elif self.mode == MODE_LAND or (self.mode == MODE_RTL and self.rtl_leg == RTL_LAND):
            self.landed_state = LANDED_LANDING
            self._land_step(now_us)
        elif self.mode == MODE_RTL:
            self.landed_state = LANDED_IN_AIR     # climbing or on the way home (the last leg lands: LANDING)
            self._rtl_step(now_us)
        elif self.landed_state in (LANDED_UNDEFINED, LANDED_ON_GROUND, LANDED_LANDING):
            self.landed_state = LANDED_ON_GROUND if self.on_ground() else LANDED_IN_AIR
        elif self.landed_state == LANDED_TAKEOFF:
            self.landed_state = LANDED_IN_AIR

    def _land_step(self, now_us: int) -> None:
        t = (now_us - self._land_t0) * 1e-6
        floor = self.ground_z + _LAND_BELOW
        z = min(floor, self._land_z0 + self.values["LND_SPEED"] * t)
        x, y, _ = self.target_pos
        self.target_pos = (x, y, z)
        self.core.set_position_target(x, y, z, self.target_yaw)
        if self.on_ground():
            if self._ground_since is None:
                self._ground_since = now_us
            if (now_us - self._ground_since) * 1e-6 >= self.values["LND_DISARM_S"]:
                self._disarm()
                self.landed_state = LANDED_ON_GROUND
                self.events.append("landed, disarmed")
        else:
            self._ground_since = None

    # --- requests --------------------------------------------------------------------------------
    def arm(self, force: bool = False) -> Outcome:
        """Arm on the ground with a finite state; home is reset to the current position.

        ``force`` (param2 = 21196, as for disarm) also arms in the air, keeping home:
        scripted runs that start hovering (the scenario runner) need it."""
        if self.armed:
            return Outcome(ACCEPTED, "already armed")
        if not self.have_state:
            return Outcome(TEMPORARILY_REJECTED, "arm refused: no state from the plant yet")
        if not self.state_finite:
            return Outcome(DENIED, "arm refused: state estimate not finite")
        in_air = not self.on_ground()
        if in_air and not force:
            return Outcome(TEMPORARILY_REJECTED, "arm refused: not on the ground (moving or above home)")
        if not in_air:
            self._take_home(self.pos)
        self.target_pos = self.pos
        self.target_yaw = self.yaw
        self.core.set_position_target(*self.pos, self.yaw)
        self.core.arm()
        self.armed = True
        self.mode = MODE_IDLE
        self.landed_state = LANDED_IN_AIR if in_air else LANDED_ON_GROUND
        return Outcome(ACCEPTED, "armed in the air (forced)" if in_air else "")

    def _disarm(self) -> None:
        self.core.disarm()
        self.armed = False
        self.mode = MODE_IDLE
        self.rtl_leg = 0
        self._stop_velocity()
        self._ground_since = None

    def disarm(self, force: bool = False) -> Outcome:
        """Disarm on the ground; in the air only with ``force`` (param2 = 21196)."""
        if not self.armed:
            return Outcome(ACCEPTED, "already disarmed")
        if not force and not self.on_ground():
            return Outcome(DENIED, f"disarm refused in flight (height {self.height():.2f} m); "
                                   f"param2={FORCE_DISARM_MAGIC} forces it")
        self._disarm()
        return Outcome(ACCEPTED, "disarmed in flight (forced)" if force and not self.on_ground() else "")

    def takeoff(self, height: float, yaw: float = math.nan) -> Outcome:
        """Climb to ``height`` above home (NaN: ``TKO_ALT``) over the current point."""
        if not self.armed:
            return Outcome(TEMPORARILY_REJECTED, "takeoff refused: disarmed")
        if self.mode in (MODE_TAKEOFF, MODE_LAND, MODE_RTL) or self.landed_state == LANDED_IN_AIR:
            return Outcome(TEMPORARILY_REJECTED, "takeoff refused: already flying")
        if math.isnan(height):
            height = self.values["TKO_ALT"]
        if not math.isfinite(height):
            return Outcome(DENIED, "takeoff refused: altitude not finite")
        if math.isinf(yaw):
            return Outcome(DENIED, "takeoff refused: yaw not finite")
        if not (0.3 <= height <= self.values["GF_ALT_MAX"]):
            return Outcome(DENIED, f"takeoff refused: {height:g} m outside [0.3, GF_ALT_MAX={self.values['GF_ALT_MAX']:g}]")
        yaw_t = self.yaw if math.isnan(yaw) else math.remainder(yaw, 2 * math.pi)
        x, y, _ = self.pos
        z = self.ground_z - height
        self._takeoff_height = height
        self.target_pos = (x, y, z)
        self.target_yaw = yaw_t
        self.core.set_position_target(x, y, z, yaw_t)
        self.mode = MODE_TAKEOFF
        self.landed_state = LANDED_TAKEOFF
        return Outcome(ACCEPTED)

    def land(self, now_us: int) -> Outcome:
        """Descend at ``LND_SPEED`` from the current point, from firmware time ``now_us``; disarm on the ground."""
        if not self.armed:
            return Outcome(TEMPORARILY_REJECTED, "land refused: disarmed")
        if self.mode == MODE_LAND:
            return Outcome(ACCEPTED, "already landing")
        self.rtl_leg = 0
        self._begin_descent(now_us, self.pos[0], self.pos[1], self.yaw)
        self.mode = MODE_LAND
        return Outcome(ACCEPTED)

    def _begin_descent(self, now_us: int, x: float, y: float, yaw: float) -> None:
        """Start the landing ramp over (x, y) from the current height at firmware time ``now_us``."""
        self._stop_velocity()
        z = self.pos[2]
        self.target_pos = (x, y, z)
        self.target_yaw = yaw
        self._land_t0 = now_us
        self._land_z0 = z
        self._ground_since = None
        self.landed_state = LANDED_LANDING
        self.core.set_position_target(x, y, z, yaw)

    # --- modes (firmware_py.modes judges, this carries out) ------------------------------------------
    def mode_facts(self, now_us: int) -> M.Facts:
        """What the mode machine is told about the vehicle now."""
        sp_to = self.values["FS_SP_TIMEOUT"]
        fresh = self.mode == MODE_ATTITUDE and (sp_to <= 0.0 or now_us - self.att_sp_us <= sp_to * 1e6)
        return M.Facts(armed=self.armed, on_ground=self.have_state and self.on_ground()
                       and self.mode != MODE_TAKEOFF, attitude_stream=fresh, has_mission=len(self.missions) > 0)

    def set_mode(self, requested: int, now_us: int) -> Outcome:
        """MAV_CMD_DO_SET_MODE / SET_MODE: enter ``requested`` if the mode machine allows it now."""
        if not self.have_state or not self.state_finite:
            return Outcome(TEMPORARILY_REJECTED, f"mode {M.name(requested)} refused: no finite state yet")
        d = M.transition(self.mode, requested, self.mode_facts(now_us))
        if not d.ok or not d.change:
            return Outcome(d.result, d.reason)
        if requested == MODE_TAKEOFF:
            return self.takeoff(math.nan)
        if requested == MODE_LAND:
            return self.land(now_us)
        if requested == MODE_RTL:
            return self.return_to_launch(now_us)
        if requested == MODE_POSITION:
            self._hold_here()
            return Outcome(ACCEPTED)
        if requested == MODE_MISSION:
            return self.start_mission(now_us)
        if requested == MODE_OFFBOARD:
            # from a plan of the firmware's own (takeoff, land, return) the vehicle stops where it is;
            # from a hold it keeps its target, which a setpoint stream then moves
            if self.mode in (MODE_TAKEOFF, MODE_LAND, MODE_RTL, MODE_MISSION):
                self._hold_here()
            self.mode = MODE_OFFBOARD     # a landing's LANDING state is re-detected on the next tick
            return Outcome(ACCEPTED)
        return Outcome(DENIED, f"mode {M.name(requested)} cannot be entered")   # the machine allows no other

    # --- missions (firmware_py.auto flies them) ----------------------------------------------------
    def mission_to_local(self, lat: float, lon: float, alt: float, relative: bool) -> tuple[float, float, float]:
        """A mission item's global point -> local NED (relative altitudes are above home)."""
        if relative:
            alt = alt + geodetic(*self.home)[2]
        return ned_from_geodetic(lat, lon, alt)

    def start_mission(self, now_us: int) -> Outcome:
        """Mode MISSION: fly the stored mission from its current item (on the ground: that must be a takeoff)."""
        if not self.armed:
            return Outcome(TEMPORARILY_REJECTED, "mission refused: disarmed")
        if not len(self.missions):
            return Outcome(TEMPORARILY_REJECTED, "mission refused: no mission")
        first = self.missions.items[self.missions.current]
        if self.mode != MODE_TAKEOFF and self.on_ground() and first.command != MS.NAV_TAKEOFF:
            return Outcome(TEMPORARILY_REJECTED, f"mission refused: on the ground, and item "
                                                 f"{self.missions.current} is no takeoff")
        self._stop_velocity()
        self.rtl_leg = 0
        self.target_pos = self.pos if self.on_ground() else self.target_pos
        self.flight = A.MissionFlight(self.missions.items, self.missions.current, self.mission_to_local,
                                      self.values["MIS_SPEED"], self.values["MIS_ACC_RAD"],
                                      self.values["MIS_DFM_TOUT"])
        self.mode = MODE_MISSION
        self.events.append(f"mission started at item {self.missions.current} of {len(self.missions)}")
        return Outcome(ACCEPTED)

    def mission_target(self, pos: tuple[float, float, float]) -> None:
        """The mission moves the position target (yaw kept)."""
        self.target_pos = (float(pos[0]), float(pos[1]), float(pos[2]))
        self.core.set_position_target(*self.target_pos, self.target_yaw)

    def _mission_step(self, now_us: int) -> None:
        fl = self.flight
        fl.step(self, now_us, *self._arms_meas)
        if fl.events:
            self.events.extend(fl.events)
            fl.events.clear()
        if fl.reached:
            self.mission_reached.extend(fl.reached)
            fl.reached.clear()
        if fl.seq != self.missions.current and 0 <= fl.seq < len(self.missions):
            self.missions.current = fl.seq
            self.mission_current_changed = True
        if fl.finished is not None:
            self.flight = None
            if fl.finished == A.LAND:
                self.land(now_us)
            elif fl.finished == A.RTL:
                self.return_to_launch(now_us)
            else:
                self._hold_here()

    def return_to_launch(self, now_us: int) -> Outcome:
        """MAV_CMD_NAV_RETURN_TO_LAUNCH / mode RTL: climb to RTL_ALT if lower, fly over home, land."""
        if not self.armed:
            return Outcome(TEMPORARILY_REJECTED, "return to launch refused: disarmed")
        if self.mode == MODE_RTL:
            return Outcome(ACCEPTED, "already returning")
        if self.mode != MODE_TAKEOFF and self.on_ground():
            return Outcome(TEMPORARILY_REJECTED, "return to launch refused: on the ground")
        self._stop_velocity()
        self.mode = MODE_RTL
        x, y, z = self.pos
        rtl_z = self.home[2] - min(self.values["RTL_ALT"], self.values["GF_ALT_MAX"])
        self.target_yaw = self.yaw
        if z > rtl_z:                                 # lower than RTL_ALT (NED: z larger): climb first
            self._rtl_leg(RTL_CLIMB, (x, y, z), (x, y, rtl_z), now_us)
        else:
            self._rtl_leg(RTL_HOME, (x, y, z), (self.home[0], self.home[1], z), now_us)
        return Outcome(ACCEPTED)

    def _rtl_leg(self, leg: int, start, end, now_us: int) -> None:
        self.rtl_leg = leg
        self._rtl_from = tuple(float(v) for v in start)
        self._rtl_to = tuple(float(v) for v in end)
        self._rtl_t0 = now_us
        self.target_pos = self._rtl_from
        self.core.set_position_target(*self._rtl_from, self.target_yaw)

    def _rtl_step(self, now_us: int) -> None:
        """Move the target along the current leg at RTL_SPEED; start the next leg once the vehicle is there."""
        (x0, y0, z0), (x1, y1, z1) = self._rtl_from, self._rtl_to
        length = math.dist(self._rtl_from, self._rtl_to)
        s = (now_us - self._rtl_t0) * 1e-6 * self.values["RTL_SPEED"]
        f = 1.0 if length <= s or length == 0.0 else s / length
        target = (x0 + (x1 - x0) * f, y0 + (y1 - y0) * f, z0 + (z1 - z0) * f)
        self.target_pos = target
        self.core.set_position_target(*target, self.target_yaw)
        vx, vy, vz = self.vel
        # the next leg starts once the vehicle is there and nearly still: a landing begun while it still
        # drifts sideways touches down moving, and a quadrotor tips over on its legs
        if f < 1.0 or math.dist(self.pos, self._rtl_to) > RTL_REACHED_M \
                or vx * vx + vy * vy + vz * vz > _GROUND_SPEED * _GROUND_SPEED:
            return
        if self.rtl_leg == RTL_CLIMB:
            self._rtl_leg(RTL_HOME, self._rtl_to, (self.home[0], self.home[1], z1), now_us)
        else:
            self.rtl_leg = RTL_LAND
            self._begin_descent(now_us, x1, y1, self.target_yaw)
            self.events.append("return to launch: over home, landing")

    def reposition(self, pos, yaw: float | None, change_mode: bool, now_us: int) -> Outcome:
        """MAV_CMD_DO_REPOSITION: fly to ``pos`` (local NED; None = that coordinate kept) in OFFBOARD.

        A command, not a stream: with ``change_mode`` (the flag MAVProxy's `guided` sets) it also ends a
        landing or a return; without it the vehicle must already be in a mode that takes targets."""
        if not self.armed:
            return Outcome(TEMPORARILY_REJECTED, "reposition refused: disarmed")
        if self.mode != MODE_TAKEOFF and self.on_ground():
            return Outcome(TEMPORARILY_REJECTED, "reposition refused: on the ground (take off first)")
        if self.mode in M.AUTONOMOUS and not change_mode:
            return Outcome(TEMPORARILY_REJECTED, f"reposition refused in {M.name(self.mode)} "
                                                 "(param2 bit 1 changes the mode)")
        x, y, z = self.pos
        nx, ny, nz = (h if v is None else v for v, h in zip(pos, (x, y, z)))
        fence = self.fence_check(nx, ny, nz)
        if fence:
            return Outcome(DENIED, "reposition refused: " + fence)
        self._stop_velocity()
        self.rtl_leg = 0
        self.target_pos = (nx, ny, nz)
        self.target_yaw = self.target_yaw if yaw is None else math.remainder(yaw, 2 * math.pi)
        self.core.set_position_target(nx, ny, nz, self.target_yaw)
        self.mode = MODE_OFFBOARD     # a landing's LANDING state is re-detected on the next tick
        return Outcome(ACCEPTED)

    # --- offboard velocity targets ---------------------------------------------------------------------
    def _velocity_active(self) -> bool:
        return self.target_yaw_rate is not None or any(v is not None for v in self.target_vel)

    def _stop_velocity(self) -> None:
        self.target_vel = (None, None, None)
        self.target_yaw_rate = None

    def _velocity_step(self, now_us: int) -> None:
        """Integrate the velocity target into the position target (one control tick); stale -> hold."""
        if now_us - self._vel_sp_us > self.values["OFF_VEL_TOUT"] * 1e6:
            self._stop_velocity()
            self.events.append(f"velocity target older than OFF_VEL_TOUT={self.values['OFF_VEL_TOUT']:g} s: hold")
            return
        dt = max(0, now_us - self._vel_last_us) * 1e-6
        self._vel_last_us = now_us
        if dt == 0.0:
            return
        tx, ty, tz = self.target_pos
        vx, vy, vz = self.target_vel
        nx = tx if vx is None else tx + vx * dt
        ny = ty if vy is None else ty + vy * dt
        nz = tz if vz is None else tz + vz * dt
        fence = self.fence_check(nx, ny, nz)
        if fence:
            self._stop_velocity()
            self.events.append("velocity target stopped at the geofence: " + fence)
            return
        nyaw = self.target_yaw if self.target_yaw_rate is None else \
            math.remainder(self.target_yaw + self.target_yaw_rate * dt, 2 * math.pi)
        self.target_pos = (nx, ny, nz)
        self.target_yaw = nyaw
        self.core.set_position_target(nx, ny, nz, nyaw)

    def _take_home(self, pos: tuple[float, float, float]) -> None:
        """Home and the ground reference := ``pos`` (the vehicle stands there)."""
        self.home = pos
        self.ground_z = pos[2]
        self.home_set = True
        self.home_changes += 1

    def set_home(self, pos: tuple[float, float, float] | None) -> Outcome:
        """MAV_CMD_DO_SET_HOME: home := ``pos`` (local NED, m), or the current position when None.

        The ground reference of takeoff and landing stays where it is: only the
        point reported as home and the geofence move."""
        if pos is None:
            if not self.have_state or not self.state_finite:
                return Outcome(TEMPORARILY_REJECTED, "set home refused: no finite position yet")
            pos = self.pos
        if not _finite(*pos):
            return Outcome(DENIED, "set home refused: position not finite")
        self.home = (float(pos[0]), float(pos[1]), float(pos[2]))
        self.home_set = True
        self.home_changes += 1
        return Outcome(ACCEPTED)

    def fence_healthy(self) -> bool:
        """True unless the vehicle itself stands outside the geofence (a target outside is refused instead)."""
        if not self.have_state or not self.state_finite:
            return True
        # radius and ceiling only: standing lower than home is the ground (or a home taken in the air), no breach
        x, y, z = self.pos
        return (math.hypot(x - self.home[0], y - self.home[1]) <= self.values["GF_RADIUS"]
                and self.home[2] - z <= self.values["GF_ALT_MAX"])

    def arm_ready(self) -> bool:
        """The pre-arm check: True when an arm request would be accepted now (or the vehicle is armed)."""
        return self.armed or (self.have_state and self.state_finite and self.on_ground())

    def position_setpoint(self, x: float, y: float, z: float, yaw: float, use: tuple[bool, bool, bool, bool]) -> Outcome:
        """An offboard position/yaw target; ``use`` says which of x, y, z, yaw the type_mask enables."""
        pos = tuple(v if u else None for v, u in zip((x, y, z), use[:3]))
        return self.offboard_setpoint(pos, (None, None, None), yaw if use[3] else None, None, self.time_us)

    def offboard_setpoint(self, pos, vel, yaw: float | None, yaw_rate: float | None, now_us: int) -> Outcome:
        """An offboard target, local NED: per axis a position (m), else a velocity (m/s), else None (kept).

        ``yaw`` (rad) or ``yaw_rate`` (rad/s) likewise.  Accepted in the modes :func:`modes.setpoint_mode`
        allows (selecting OFFBOARD); velocities move the position target every tick (:meth:`_velocity_step`)."""
        if not self.armed:
            return Outcome(TEMPORARILY_REJECTED, "setpoint ignored: disarmed")
        pos, vel = tuple(pos), tuple(vel)
        uses_vel = any(v is not None for v, p in zip(vel, pos) if p is None) or (yaw is None and yaw_rate is not None)
        if all(p is None for p in pos) and yaw is None and not uses_vel:
            return Outcome(UNSUPPORTED, "setpoint ignored: only position, velocity and yaw targets are supported")
        given = [v for v in (*pos, *vel, yaw, yaw_rate) if v is not None]
        if not _finite(*given):
            return Outcome(DENIED, "setpoint rejected: non-finite field")
        new_mode, why = M.setpoint_mode(self.mode, "position")
        if new_mode is None:
            return Outcome(TEMPORARILY_REJECTED, why)
        if uses_vel and new_mode != MODE_OFFBOARD:
            return Outcome(TEMPORARILY_REJECTED, f"velocity setpoint ignored in {M.name(self.mode)}")
        tx, ty, tz = self.target_pos
        nx = tx if pos[0] is None else pos[0]
        ny = ty if pos[1] is None else pos[1]
        nz = tz if pos[2] is None else pos[2]
        nyaw = self.target_yaw if yaw is None else math.remainder(yaw, 2 * math.pi)
        fence = self.fence_check(nx, ny, nz)
        if fence:
            return Outcome(DENIED, "setpoint rejected: " + fence)
        self.target_pos = (nx, ny, nz)
        self.target_yaw = nyaw
        self.core.set_position_target(nx, ny, nz, nyaw)
        # a velocity on the axes without a position; an axis given as a position holds it
        self.target_vel = tuple(v if p is None else None for v, p in zip(vel, pos))
        self.target_yaw_rate = yaw_rate if yaw is None else None
        if uses_vel:
            self._vel_sp_us = now_us
            self._vel_last_us = max(self._vel_last_us, self.time_us)
        self.mode = new_mode
        return Outcome(ACCEPTED)

    def fence_check(self, x: float, y: float, z: float) -> str:
        """'' when (x, y, z) is inside the geofence, else the reason."""
        dx, dy = x - self.home[0], y - self.home[1]
        r = math.hypot(dx, dy)
        if r > self.values["GF_RADIUS"]:
            return f"{r:.1f} m from home beyond GF_RADIUS={self.values['GF_RADIUS']:g} m"
        h = self.home[2] - z
        if h < -HOME_FLOOR_TOL_M:
            return f"{-h:.2f} m below home"
        if h > self.values["GF_ALT_MAX"]:
            return f"height {h:.1f} m beyond GF_ALT_MAX={self.values['GF_ALT_MAX']:g} m"
        return ""

    def attitude_setpoint(self, q, thrust: float, tilt_max: float, now_us: int) -> Outcome:
        """An offboard attitude target at firmware time ``now_us``: quaternion [w, x, y, z], thrust 0..1 of full."""
        if not self.armed:
            return Outcome(TEMPORARILY_REJECTED, "attitude target ignored: disarmed")
        w, x, y, z = (float(v) for v in q)
        if not _finite(w, x, y, z, thrust):
            return Outcome(DENIED, "attitude target rejected: non-finite field")
        n = math.sqrt(w * w + x * x + y * y + z * z)
        if not (0.9 <= n <= 1.1):
            return Outcome(DENIED, f"attitude target rejected: quaternion norm {n:.3f} is not 1")
        if not (0.0 <= thrust <= 1.0):
            return Outcome(DENIED, f"attitude target rejected: thrust {thrust:g} outside [0, 1]")
        roll, pitch, yaw = euler_from_quaternion((w / n, x / n, y / n, z / n))
        if abs(roll) > tilt_max or abs(pitch) > tilt_max:
            return Outcome(DENIED, f"attitude target rejected: tilt beyond FC_TILT_MAX={math.degrees(tilt_max):.0f} deg")
        new_mode, why = M.setpoint_mode(self.mode, "attitude")
        if new_mode is None:
            return Outcome(TEMPORARILY_REJECTED, why)
        thrust_n = thrust * self.max_thrust()
        self.target_att = (roll, pitch, yaw, thrust_n)
        self.core.set_attitude_target(roll, pitch, yaw, thrust_n)
        self.att_sp_us = now_us
        self._stop_velocity()
        self.mode = new_mode
        return Outcome(ACCEPTED)

    def max_thrust(self) -> float:
        """Total thrust with every rotor at ``speed_max`` (what thrust = 1 means), newtons."""
        af = self.airframe
        return 4.0 * af.kf * af.speed_max ** 2

    def hover_thrust_fraction(self) -> float:
        """The thrust fraction that carries the vehicle's weight (used when a target ignores thrust)."""
        af = self.airframe
        return min(1.0, af.total_mass * af.g / self.max_thrust())

    def deform(self, arm: float, length: float, fold_deg: float) -> Outcome:
        """MAV_CMD_PRUNEFC_DEFORM: arm 0 (all) or 1..4, length m and fold deg, NaN = unchanged."""
        out = self._deform(arm, length, fold_deg)
        self.deform_refused = not out.ok
        return out

    def _deform(self, arm: float, length: float, fold_deg: float) -> Outcome:
        af = self.airframe
        if not math.isfinite(arm) or arm != round(arm) or not (0 <= arm <= 4):
            return Outcome(DENIED, f"deform refused: arm {arm:g} is not 0 (all) or 1..4")
        if math.isinf(length) or math.isinf(fold_deg):
            return Outcome(DENIED, "deform refused: infinite length or fold")
        if math.isnan(length) and math.isnan(fold_deg):
            return Outcome(DENIED, "deform refused: neither length nor fold given")
        if not math.isnan(length) and not (af.arm_length_min - _WIRE_TOL <= length <= af.arm_length_max + _WIRE_TOL):
            return Outcome(DENIED, f"deform refused: length {length:g} m outside "
                                   f"[{af.arm_length_min:g}, {af.arm_length_max:g}]")
        if not math.isnan(fold_deg) and not (af.fold_min_deg - _WIRE_TOL <= fold_deg <= af.fold_max_deg + _WIRE_TOL):
            return Outcome(DENIED, f"deform refused: fold {fold_deg:g} deg outside "
                                   f"[{af.fold_min_deg:g}, {af.fold_max_deg:g}]")
        if not math.isnan(length):
            length = min(max(length, af.arm_length_min), af.arm_length_max)
        fold = math.nan if math.isnan(fold_deg) else min(max(math.radians(fold_deg), af.fold_min), af.fold_max)
        lc, fc = self.core.deform_command()
        # NaN = unchanged, per arm: resolve against the arms' current commands
        lengths = [float(lc[i]) if math.isnan(length) else length for i in range(4)]
        folds = [float(fc[i]) if math.isnan(fold) else fold for i in range(4)]
        if arm == 0 and len(set(lengths)) == 1 and len(set(folds)) == 1:
            ok, reason = self.core.set_deform(None, lengths[0], folds[0])
        elif arm == 0:
            ok, reason = self._deform_each(0b1111, lengths, folds)
        else:
            i = int(arm) - 1
            ok, reason = self.core.set_deform(i, lengths[i], folds[i])
        if not ok:
            return Outcome(DENIED, f"deform refused: {reason}")
        return Outcome(ACCEPTED)

    def deform_setpoint(self, arm_mask: int, lengths, folds) -> Outcome:
        """PRUNEFC_DEFORM_SETPOINT: the arms in ``arm_mask`` to the given length (m) and fold (rad)."""
        out = self._deform_setpoint(arm_mask, lengths, folds)
        self.deform_refused = not out.ok
        return out

    def _deform_setpoint(self, arm_mask: int, lengths, folds) -> Outcome:
        if not 0 < arm_mask < 16:
            return Outcome(DENIED, f"deform setpoint refused: arm_mask {arm_mask} selects no arm 1..4")
        af = self.airframe
        lengths = [float(v) for v in lengths]
        folds = [float(v) for v in folds]
        for i in range(4):
            if not arm_mask & (1 << i):
                continue
            length, fold = lengths[i], folds[i]
            if not _finite(length, fold):
                return Outcome(DENIED, f"deform setpoint refused: arm {i + 1} value not finite")
            if not (af.arm_length_min - _WIRE_TOL <= length <= af.arm_length_max + _WIRE_TOL):
                return Outcome(DENIED, f"deform setpoint refused: arm {i + 1} length {length:g} m outside "
                                       f"[{af.arm_length_min:g}, {af.arm_length_max:g}]")
            if not (af.fold_min - _WIRE_TOL <= fold <= af.fold_max + _WIRE_TOL):
                return Outcome(DENIED, f"deform setpoint refused: arm {i + 1} fold {math.degrees(fold):g} deg outside "
                                       f"[{af.fold_min_deg:g}, {af.fold_max_deg:g}]")
            # a float32 limit on the wire may sit a rounding step outside the float64 range
            lengths[i] = min(max(length, af.arm_length_min), af.arm_length_max)
            folds[i] = min(max(fold, af.fold_min), af.fold_max)
        if arm_mask == 0b1111 and len(set(lengths)) == 1 and len(set(folds)) == 1:
            ok, reason = self.core.set_deform(None, lengths[0], folds[0])
        else:
            ok, reason = self._deform_each(arm_mask, lengths, folds)
        if not ok:
            return Outcome(DENIED, f"deform setpoint refused: {reason}")
        return Outcome(ACCEPTED)

    def _deform_each(self, arm_mask: int, lengths, folds) -> tuple[bool, str]:
        """Apply arm by arm; on a refusal restore the arms already changed (state unchanged)."""
        before_l, before_f = self.core.deform_command()
        changed = []
        for i in range(4):
            if arm_mask & (1 << i):
                ok, reason = self.core.set_deform(i, float(lengths[i]), float(folds[i]))
                if not ok:
                    for j in reversed(changed):
                        self.core.set_deform(j, float(before_l[j]), float(before_f[j]))
                    return False, f"arm {i + 1}: {reason}"
                changed.append(i)
        return True, ""
