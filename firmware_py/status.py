"""What the firmware reports about itself: one typed snapshot, published by the firmware, read by telemetry.

As a uORB topic in PX4, :class:`FirmwareStatus` decouples the producer (the
firmware application) from its readers (the telemetry builders): a reader sees
only this record, never the vehicle, the core, the links or the scheduler.
The firmware owns one instance and overwrites it in place (no allocation per
tick); readers treat it as read-only: scalars and tuples are immutable, the
plant-state arrays are read-only views.

When the firmware refreshes which fields:

- **every control tick** (also when the tick had no usable state): the
  flight fields, from ``time_us`` to ``folds``;
- **before every telemetry pass that sends a stream, every wall-clock
  fallback send, and every message built on request** (``REQUEST_MESSAGE``,
  a setpoint's echo): every field.  The deform command, the estimator state and
  the counters are read only by messages of 50 Hz or less, so copying them on
  every tick would be work for nobody.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from prunefc.conventions import MODE_IDLE

from .vehicle import LANDED_UNDEFINED

#: layout of one plant state as received, float32: name -> (start, stop) in the vector
MEASURED_LAYOUT: dict[str, tuple[int, int]] = {
    "pos": (0, 3), "vel": (3, 6), "quat": (6, 10), "omega": (10, 13), "arms": (13, 17), "folds": (17, 21),
}
MEASURED_LEN = 21

_ZEROS4 = (0.0, 0.0, 0.0, 0.0)
_ZEROS6 = (0.0,) * 6


def new_measured() -> np.ndarray:
    """A plant-state vector (:data:`MEASURED_LAYOUT`) holding the identity attitude, all else zero."""
    v = np.zeros(MEASURED_LEN, dtype=np.float32)
    v[MEASURED_LAYOUT["quat"][0]] = 1.0
    return v


def measured_views(vector: np.ndarray, writeable: bool = True) -> dict[str, np.ndarray]:
    """The named parts of a plant-state vector, as views (read-only ones unless ``writeable``)."""
    views = {}
    for name, (a, b) in MEASURED_LAYOUT.items():
        v = vector[a:b]
        v.flags.writeable = writeable
        views[name] = v
    return views


@dataclass(slots=True, eq=False)
class FirmwareStatus:
    """The firmware's state as of its last publish (see the module docstring for when that is)."""

    #: total thrust at full rotor speed, newtons (what a thrust fraction of 1 means); constant
    max_thrust: float = 0.0

    # --- refreshed every control tick ---------------------------------------------------------
    time_us: int = 0                  # firmware time of the publish
    plant_alive: bool = False         # plant states arriving (the last less than 1 s of wall time ago)
    state_valid: bool = False         # a complete plant state has been received since boot
    armed: bool = False
    mode: int = MODE_IDLE             # HEARTBEAT.custom_mode
    landed_state: int = LANDED_UNDEFINED
    target_pos: tuple[float, float, float] = (0.0, 0.0, 0.0)   # NED, m
    target_yaw: float = 0.0
    target_att: tuple[float, float, float, float] = _ZEROS4      # roll, pitch, yaw rad, thrust N
    deform_refused: bool = False      # the last deform request was refused
    flags: int = 0                    # the flight core's output flags of the last tick
    #: the plant state as received (float32, :data:`MEASURED_LAYOUT`); only the publisher writes it
    measured: np.ndarray = field(default_factory=new_measured)
    pos: np.ndarray = field(init=False)      # read-only views into ``measured``
    vel: np.ndarray = field(init=False)
    quat: np.ndarray = field(init=False)
    omega: np.ndarray = field(init=False)
    arms: np.ndarray = field(init=False)     # measured arm lengths, m
    folds: np.ndarray = field(init=False)    # measured fold angles, rad

    # --- refreshed before telemetry is sent (passes with a stream due, fallback, on request) -----
    length_cmd: tuple[float, ...] = _ZEROS4  # commanded arm lengths, m
    fold_cmd: tuple[float, ...] = _ZEROS4    # commanded folds, rad
    eso_z1: tuple[float, ...] = _ZEROS6      # ESO estimates and applied virtual controls (zeros for baselines)
    eso_z2: tuple[float, ...] = _ZEROS6
    eso_z3: tuple[float, ...] = _ZEROS6
    eso_u: tuple[float, ...] = _ZEROS6
    rx_frames: int = 0                # frames received on all links since boot
    rx_dropped: int = 0               # frames dropped on all links since boot
    deadline_misses: int = 0          # control task, since boot
    overruns: int = 0                 # control task skipped periods, since boot
    signing_rejects: int = 0          # GCS frames refused for a missing, wrong or replayed signature
    hil_disconnects: int = 0          # times the HIL link was lost
    # the onboard estimator (ESTIMATOR_STATUS): flags, innovation test ratios (vel, pos horiz, pos vert, mag),
    # 1-sigma accuracies (horizontal, vertical, m); zeros on the truth state source
    est_flags: int = 0
    est_ratios: tuple[float, float, float, float] = _ZEROS4
    est_accuracy: tuple[float, float] = (0.0, 0.0)
    # where the vehicle is on the earth, and what the clients' status bits say
    plant_time_us: int = -1           # plant time of the latest complete state
    home: tuple[float, float, float] = (0.0, 0.0, 0.0)   # NED, m, about the local origin (prunefc.geodesy)
    home_set: bool = False
    #: the latest HIL_GPS wire fields as received (time, lat, lon, alt, eph, epv, vel, vn, ve, vd, cog, fix_type,
    #: satellites, id, yaw), or None before the first fix
    gps_raw: tuple | None = None
    gnss_used: bool = False           # the firmware flies on its sensors, GNSS included
    fence_ok: bool = True             # the vehicle is inside its geofence
    prearm_ok: bool = False           # an arm request would be accepted now (or it is armed)

    def __post_init__(self) -> None:
        views = measured_views(self.measured, writeable=False)
        self.pos, self.vel, self.quat = views["pos"], views["vel"], views["quat"]
        self.omega, self.arms, self.folds = views["omega"], views["arms"], views["folds"]

    def quat_list(self) -> list[float]:
        """The measured quaternion as Python floats."""
        return self.quat.tolist()
