"""What the HIL sensors read: the plant's NED state seen as GPS, magnetometer and barometer.

The plant knows only a local NED frame; the firmware's link messages also carry
a geodetic position, a magnetic field in body axes and a static pressure.  These
are synthesised here from a fixed home and a fixed earth field, in plain floats.
``sim_bridge._hilwire`` (the C state packer) does the same arithmetic in the
same order of operations, so its constants are configured from these.
"""
from __future__ import annotations

import math

import numpy as np

#: fixed home for HIL_STATE_QUATERNION's lat/lon/alt (PX4's default SITL home, so maps show it)
HOME_LAT_DEG = 47.397742
HOME_LON_DEG = 8.545594
HOME_ALT_M = 488.0
EARTH_RADIUS_M = 6378137.0
#: cos(home latitude): metres east per metre of arc along the equator, at home
COS_HOME_LAT = math.cos(math.radians(HOME_LAT_DEG))
#: earth magnetic field at home, NED, gauss (what HIL_SENSOR's magnetometer reads, rotated to body)
MAG_NED_GAUSS = np.array([0.216, 0.0, 0.424])
#: the same field as plain floats (the per-tick path does no numpy)
MAG_NED = tuple(MAG_NED_GAUSS.tolist())


def geodetic(px: float, py: float, pz: float) -> tuple[float, float, float]:
    """Latitude (deg), longitude (deg) and altitude above mean sea level (m) of NED position ``p`` from home.

    A flat-earth offset from home: good to centimetres within kilometres of it.
    """
    lat = HOME_LAT_DEG + math.degrees(px / EARTH_RADIUS_M)
    lon = HOME_LON_DEG + math.degrees(py / (EARTH_RADIUS_M * COS_HOME_LAT))
    return lat, lon, HOME_ALT_M - pz


def ground_speed_cm(vx: float, vy: float, vz: float) -> int:
    """Speed (cm/s) as HIL_STATE_QUATERNION's unsigned 16-bit speed fields carry it: rounded, capped."""
    return min(65535, int(math.sqrt(vx * vx + vy * vy + vz * vz) * 100.0 + 0.5))


def magnetometer_body(qw: float, qx: float, qy: float, qz: float) -> tuple[float, float, float]:
    """The earth field at home in body axes (gauss): ``R^T m`` with ``R`` body->NED of unit quaternion ``q``."""
    mn, me, md = MAG_NED
    return ((1 - 2 * (qy * qy + qz * qz)) * mn + 2 * (qx * qy + qw * qz) * me + 2 * (qx * qz - qw * qy) * md,
            2 * (qx * qy - qw * qz) * mn + (1 - 2 * (qx * qx + qz * qz)) * me + 2 * (qy * qz + qw * qx) * md,
            2 * (qx * qz + qw * qy) * mn + 2 * (qy * qz - qw * qx) * me + (1 - 2 * (qx * qx + qy * qy)) * md)


def pressure_hpa(alt_m: float) -> float:
    """ISA static pressure (hPa) at altitude ``alt_m`` above mean sea level (troposphere)."""
    return 1013.25 * (1.0 - 2.25577e-5 * alt_m) ** 5.25588
