"""Seeded sensor models: IMU, magnetometer, barometer, GNSS and arm encoders (docs/sensors.md).

The plant gives the true state; :class:`SensorSuite` turns it, once per plant tick,
into what a flight controller's sensors would report: white noise, turn-on biases,
bias random walks, range saturation, quantisation, output rates and (for GNSS)
latency.  Every number is a field of a frozen ``*Spec`` dataclass with a documented,
sourced default (docs/sensors.md); :meth:`SensorSpec.from_mapping` applies the
``[sensors]`` table of an airframe or scenario file on top.

Randomness: one :class:`numpy.random.Generator` per sensor, spawned from
``numpy.random.SeedSequence(seed)`` in the order IMU, magnetometer, barometer,
GNSS, encoders, so changing one sensor's rate or noise leaves the other sensors'
streams alone.  Normals are drawn in blocks and indexed per sample, so the
per-tick path is plain Python floats.  :meth:`SensorSuite.reset` re-seeds: the
same seed and the same plant trajectory give the same readings, bit for bit.

``noise_scale`` (K) multiplies every random term (white noise, turn-on biases,
random walks, the hard-iron residual, the GNSS errors); rates, latency,
quantisation, ranges and the user-set raw hard-iron offset are not scaled.
K = 0 gives ideal sensors that are still quantised, saturated, and delayed.

Speed: :meth:`SensorSuite.sample` runs every plant tick, so its per-tick work (the IMU
with its lever-arm, moving-CoG and touchdown terms, the quantisers, the magnetometer and
barometer at their rates, the scheduling and the readings object) is done in C by
``sim_bridge._csensors`` when that is built.  :meth:`SensorSuite.sample_python` (a suite
built with ``use_c=False``) is the definition it repeats, bit for bit; the numpy draws,
the GNSS and anything unusual stay in Python and are called from the C.
"""
from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any, ClassVar

import numpy as np

from prunefc.massprops import mass_properties

from .sensors import HOME_ALT_M, MAG_NED, geodetic, pressure_hpa

try:                             # the per-tick path in C (sim_bridge/_csensors.pyx); the Python below defines it
    from ._csensors import SampleCore as _SampleCore
except ImportError:              # not built: the Python path alone
    _SampleCore = None
#: True when the C per-tick path is built (then it is every suite's default)
HAVE_C = _SampleCore is not None

G0 = 9.80665                   #: standard gravity, m/s^2 (converts datasheet g and ug)
ISA_T0_C = 15.0                #: ISA sea-level temperature, deg C
ISA_LAPSE_K_PER_M = 0.0065     #: ISA tropospheric lapse rate, K/m
_DEG = math.pi / 180.0
_BLOCK = 1000                  #: IMU (and encoder) samples of noise drawn per generator call
_BLOCK_SLOW = 128              #: magnetometer, barometer and GNSS samples per generator call
_FIRST = 8                     #: the first block of each run is this much smaller (short runs stay cheap)
#: SeedSequence.spawn order; a new stream is appended, so the others' draws stay the same
_SENSORS = ("imu", "mag", "baro", "gnss", "encoders", "gnss_heading")


# --------------------------------------------------------------------------- validation
def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _check(where: str, kind: str, value: Any) -> Any:
    """``value`` checked against ``kind``; returns it normalised (floats, tuples) or raises ValueError."""
    if kind in ("vec3", "vec3_nonneg"):
        if _is_number(value) and kind == "vec3_nonneg":
            value = (value, value, value)          # one number: the same on every axis
        if not isinstance(value, (list, tuple)) or len(value) != 3 or not all(_is_number(v) for v in value):
            raise ValueError(f"{where}: expected a list of 3 numbers, got {value!r}")
        out = tuple(float(v) for v in value)
        if not all(math.isfinite(v) for v in out):
            raise ValueError(f"{where}: must be finite, got {value!r}")
        if kind == "vec3_nonneg" and any(v < 0.0 for v in out):
            raise ValueError(f"{where}: must be >= 0 on every axis, got {value!r}")
        return out
    if kind == "str":
        if not isinstance(value, str) or not value:
            raise ValueError(f"{where}: expected a non-empty string, got {value!r}")
        return value
    if kind.startswith("int"):
        lo, hi = (int(b) for b in kind[4:].split(":"))
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{where}: expected an integer, got {value!r}")
        if not lo <= value <= hi:
            raise ValueError(f"{where}: {value} is outside [{lo}, {hi}]")
        return value
    if not _is_number(value):
        raise ValueError(f"{where}: expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{where}: must be finite, got {value!r}")
    if kind == "nonneg" and v < 0.0:
        raise ValueError(f"{where}: must be >= 0, got {value!r}")
    if kind == "pos" and v <= 0.0:
        raise ValueError(f"{where}: must be > 0, got {value!r}")
    return v


class _Spec:
    """Validation shared by the per-sensor specs: each field's kind is in ``_KINDS``."""

    _SECTION: ClassVar[str] = ""
    _KINDS: ClassVar[dict[str, str]] = {}

    def __post_init__(self) -> None:
        for f in fields(self):           # type: ignore[arg-type]
            value = _check(f"sensors.{self._SECTION}.{f.name}", self._KINDS[f.name], getattr(self, f.name))
            object.__setattr__(self, f.name, value)

    def overridden(self, table: Any):
        """A copy with the keys of ``table`` (a mapping such as ``[sensors.imu]``) replaced; ValueError on a bad key."""
        if table is None:
            return self
        if not isinstance(table, Mapping):
            raise ValueError(f"sensors.{self._SECTION}: expected a table, got {table!r}")
        known = [f.name for f in fields(self)]   # type: ignore[arg-type]
        unknown = [k for k in table if k not in known]
        if unknown:
            raise ValueError(f"sensors.{self._SECTION}: unknown key {unknown[0]!r} (known: {', '.join(known)})")
        return replace(self, **dict(table))      # type: ignore[type-var]


#: m/s^2: the largest deceleration the touchdown is given to the accelerometer with (10 g)
IMPACT_MAX = 10.0 * 9.80665


# --------------------------------------------------------------------------- specs
@dataclass(frozen=True)
class ImuSpec(_Spec):
    """3-axis gyro and accelerometer, sampled every plant tick (ICM-42688-P class; docs/sensors.md).

    Units: ``gyro_*`` rad/s (densities rad/s/sqrt(Hz), random walk rad/s/sqrt(s));
    ``accel_*`` m/s^2 (densities m/s^2/sqrt(Hz), random walk m/s^2/sqrt(s)).
    ``*_bias_turn_on`` is the 1-sigma per axis of the bias drawn once at reset;
    ``*_range`` the full scale (readings saturate there); ``*_lsb`` the output step
    (0 = not quantised).  ``imu_position`` (m, body FRD) is where the IMU is mounted.
    """

    gyro_noise_density: float = 2.8e-3 * _DEG                 # 2.8 mdps/sqrt(Hz)
    gyro_bias_turn_on: float = 0.5 * _DEG                     # 0.5 dps
    gyro_bias_random_walk: float = 2.0 * 4.0 / 3600.0 * _DEG  # 3.88e-5 rad/s/sqrt(s)
    gyro_range: float = 2000.0 * _DEG                         # +/-2000 dps
    gyro_lsb: float = 2000.0 * _DEG / 32768.0                 # 16-bit at +/-2000 dps
    accel_noise_density: float = 70e-6 * G0                   # 70 ug/sqrt(Hz)
    accel_bias_turn_on: float = 2e-3 * G0                     # 2 mg: what a six-position calibration leaves
    accel_bias_random_walk: float = 6.0e-3                    # m/s^2/sqrt(s)
    accel_range: float = 16.0 * G0                            # +/-16 g
    accel_lsb: float = 16.0 * G0 / 32768.0                    # 16-bit at +/-16 g
    imu_position: tuple[float, float, float] = (0.0, 0.0, 0.0)

    _SECTION: ClassVar[str] = "imu"
    _KINDS: ClassVar[dict[str, str]] = {
        "gyro_noise_density": "nonneg", "gyro_bias_turn_on": "nonneg", "gyro_bias_random_walk": "nonneg",
        "gyro_range": "pos", "gyro_lsb": "nonneg",
        "accel_noise_density": "nonneg", "accel_bias_turn_on": "nonneg", "accel_bias_random_walk": "nonneg",
        "accel_range": "pos", "accel_lsb": "nonneg", "imu_position": "vec3"}


@dataclass(frozen=True)
class MagSpec(_Spec):
    """3-axis magnetometer (LIS3MDL class), gauss.

    ``noise`` is the white-noise 1-sigma per axis; ``hard_iron_residual`` the 1-sigma
    per axis of the offset left after calibration, drawn once at reset (scaled by
    ``noise_scale``); ``hard_iron`` a fixed raw offset the user may set (not scaled).
    """

    rate_hz: float = 100.0
    noise: tuple[float, float, float] = (3.2e-3, 3.2e-3, 4.1e-3)
    hard_iron_residual: float = 3.0e-3
    hard_iron: tuple[float, float, float] = (0.0, 0.0, 0.0)
    range: float = 4.0
    lsb: float = 1.0 / 6842.0

    _SECTION: ClassVar[str] = "mag"
    _KINDS: ClassVar[dict[str, str]] = {
        "rate_hz": "pos", "noise": "vec3_nonneg", "hard_iron_residual": "nonneg", "hard_iron": "vec3",
        "range": "pos", "lsb": "nonneg"}


@dataclass(frozen=True)
class BaroSpec(_Spec):
    """Barometer (MS5611 class at OSR 4096): static pressure (hPa) and temperature (deg C).

    ``pressure_noise_hpa`` white 1-sigma; ``pressure_random_walk`` (hPa/sqrt(s)) the slow
    drift; ``temperature_offset_c`` the board's offset from the ISA air temperature;
    ``*_lsb_*`` output steps (0 = not quantised).
    """

    rate_hz: float = 50.0
    pressure_noise_hpa: float = 0.012
    pressure_random_walk: float = 1.0e-3
    pressure_lsb_hpa: float = 0.0
    temperature_noise_c: float = 0.002
    temperature_offset_c: float = 0.0
    temperature_lsb_c: float = 0.0

    _SECTION: ClassVar[str] = "baro"
    _KINDS: ClassVar[dict[str, str]] = {
        "rate_hz": "pos", "pressure_noise_hpa": "nonneg", "pressure_random_walk": "nonneg",
        "pressure_lsb_hpa": "nonneg", "temperature_noise_c": "nonneg", "temperature_offset_c": "number",
        "temperature_lsb_c": "nonneg"}


@dataclass(frozen=True)
class GnssSpec(_Spec):
    """GNSS receiver: fixes at ``rate_hz`` describing the state ``latency_s`` earlier.

    Position error per axis (m) = white ``pos_noise_*`` + a first-order Gauss-Markov
    term of stationary 1-sigma ``pos_gm_*`` and correlation time ``pos_gm_tau_s``
    (``_h`` each horizontal axis, ``_v`` down); velocity error white ``vel_noise_*`` (m/s).
    ``eph_m``/``epv_m`` (the reported accuracies) are the preset's total 1-sigma.
    ``heading`` 1: a dual-antenna (moving-base) receiver that also reports the heading of
    its antenna baseline, mounted along the body x axis, with white ``heading_noise_deg``.
    """

    name: str = "rtk"
    rate_hz: float = 10.0
    latency_s: float = 0.08
    pos_noise_h_m: float = 0.005
    pos_noise_v_m: float = 0.008
    pos_gm_h_m: float = 0.008
    pos_gm_v_m: float = 0.014
    pos_gm_tau_s: float = 60.0
    vel_noise_h_mps: float = 0.02
    vel_noise_v_mps: float = 0.03
    fix_type: int = 6
    satellites: int = 24
    heading: int = 1
    heading_noise_deg: float = 0.8

    _SECTION: ClassVar[str] = "gnss"
    _KINDS: ClassVar[dict[str, str]] = {
        "name": "str", "rate_hz": "pos", "latency_s": "nonneg",
        "pos_noise_h_m": "nonneg", "pos_noise_v_m": "nonneg", "pos_gm_h_m": "nonneg", "pos_gm_v_m": "nonneg",
        "pos_gm_tau_s": "pos", "vel_noise_h_mps": "nonneg", "vel_noise_v_mps": "nonneg",
        "fix_type": "int 0:8", "satellites": "int 0:255", "heading": "int 0:1", "heading_noise_deg": "nonneg"}

    @property
    def eph_m(self) -> float:
        """Horizontal position 1-sigma (m, each of north and east): white and Gauss-Markov together."""
        return math.hypot(self.pos_noise_h_m, self.pos_gm_h_m)

    @property
    def epv_m(self) -> float:
        """Vertical position 1-sigma (m)."""
        return math.hypot(self.pos_noise_v_m, self.pos_gm_v_m)


#: the receiver presets (docs/sensors.md): ``rtk`` (a u-blox ZED-F9P class moving-base pair, RTK
#: fixed, with heading), ``rtk-single`` (one such receiver: no heading, the magnetometer's is
#: flown) and ``standard`` (u-blox M9N class, single-point with a slowly correlated error)
GNSS_PRESETS: dict[str, GnssSpec] = {
    "rtk": GnssSpec(),
    "rtk-single": GnssSpec(name="rtk-single", heading=0),
    "standard": GnssSpec(name="standard", rate_hz=10.0, latency_s=0.12,
                         pos_noise_h_m=0.3, pos_noise_v_m=0.5, pos_gm_h_m=1.24, pos_gm_v_m=2.45,
                         pos_gm_tau_s=60.0, vel_noise_h_mps=0.05, vel_noise_v_mps=0.08,
                         fix_type=3, satellites=16, heading=0),
}


@dataclass(frozen=True)
class EncoderSpec(_Spec):
    """The arm servos' position feedback, every tick: telescoping length (m) and fold (rad).

    ``*_lsb_*`` the encoder step (0 = not quantised); ``*_noise_*`` optional white 1-sigma.
    """

    length_lsb_m: float = 1.0e-5                 # 0.01 mm linear encoder
    fold_lsb_rad: float = 2.0 * math.pi / 4096   # 12-bit magnetic encoder: 360/4096 deg
    length_noise_m: float = 0.0
    fold_noise_rad: float = 0.0

    _SECTION: ClassVar[str] = "encoders"
    _KINDS: ClassVar[dict[str, str]] = {
        "length_lsb_m": "nonneg", "fold_lsb_rad": "nonneg", "length_noise_m": "nonneg", "fold_noise_rad": "nonneg"}


_TOP_KEYS = ("imu", "mag", "baro", "gnss", "encoders", "noise_scale")


@dataclass(frozen=True)
class SensorSpec:
    """Every sensor's parameters plus the global ``noise_scale`` K (multiplies every random term)."""

    imu: ImuSpec = field(default_factory=ImuSpec)
    mag: MagSpec = field(default_factory=MagSpec)
    baro: BaroSpec = field(default_factory=BaroSpec)
    gnss: GnssSpec = field(default_factory=lambda: GNSS_PRESETS["rtk"])
    encoders: EncoderSpec = field(default_factory=EncoderSpec)
    noise_scale: float = 1.0

    def __post_init__(self) -> None:
        for name, cls in (("imu", ImuSpec), ("mag", MagSpec), ("baro", BaroSpec), ("gnss", GnssSpec),
                          ("encoders", EncoderSpec)):
            if not isinstance(getattr(self, name), cls):
                raise ValueError(f"sensors.{name}: expected a {cls.__name__}, got {getattr(self, name)!r}")
        object.__setattr__(self, "noise_scale", _check("sensors.noise_scale", "nonneg", self.noise_scale))

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any] | None, base: "SensorSpec | None" = None) -> "SensorSpec":
        """``base`` (default: every default) with the overrides of a ``[sensors]`` table applied.

        ``gnss`` is a preset name (``"rtk"``, ``"standard"``) or a table whose optional
        ``preset`` key picks the starting preset and whose other keys override it; the
        other sensors are tables of field overrides; ``noise_scale`` a number >= 0.
        Unknown keys and bad values raise ``ValueError`` naming the key.
        """
        spec = cls() if base is None else base
        if mapping is None:
            return spec
        if not isinstance(mapping, Mapping):
            raise ValueError(f"sensors: expected a table, got {mapping!r}")
        unknown = [k for k in mapping if k not in _TOP_KEYS]
        if unknown:
            raise ValueError(f"sensors: unknown key {unknown[0]!r} (known: {', '.join(_TOP_KEYS)})")
        changes: dict[str, Any] = {}
        for name in ("imu", "mag", "baro", "encoders"):
            if name in mapping:
                changes[name] = getattr(spec, name).overridden(mapping[name])
        if "gnss" in mapping:
            changes["gnss"] = _gnss_from(mapping["gnss"], spec.gnss)
        if "noise_scale" in mapping:
            changes["noise_scale"] = _check("sensors.noise_scale", "nonneg", mapping["noise_scale"])
        return replace(spec, **changes)


def _gnss_from(value: Any, current: GnssSpec) -> GnssSpec:
    def preset(name: Any, where: str) -> GnssSpec:
        if not isinstance(name, str) or name not in GNSS_PRESETS:
            raise ValueError(f"{where}: unknown GNSS preset {name!r} (known: {', '.join(GNSS_PRESETS)})")
        return GNSS_PRESETS[name]

    if isinstance(value, str):
        return preset(value, "sensors.gnss")
    if not isinstance(value, Mapping):
        raise ValueError(f"sensors.gnss: expected a preset name or a table, got {value!r}")
    table = dict(value)
    start = preset(table.pop("preset"), "sensors.gnss.preset") if "preset" in table else current
    return start.overridden(table)


# --------------------------------------------------------------------------- readings
@dataclass(slots=True)
class GpsFix:
    """One GNSS fix.  ``time_usec`` is when the described state was true (delivery time minus latency)."""

    time_usec: int
    lat_deg: float
    lon_deg: float
    alt_m: float                                   # above mean sea level
    vel_ned: tuple[float, float, float]            # m/s
    eph_m: float
    epv_m: float
    fix_type: int
    satellites: int
    yaw_deg: float | None = None                   # heading of the antenna baseline (body x) from true north


@dataclass(slots=True)
class SensorReadings:
    """What the sensors report at one tick (sim side, float64).  ``None``: no new sample this tick.

    gyro rad/s and accel m/s^2 (body FRD, at the IMU), mag gauss (body), pressure hPa,
    temperature deg C, enc_lengths m, enc_folds rad (arms 1-4).
    """

    time_usec: int
    gyro: tuple[float, float, float]
    accel: tuple[float, float, float]
    mag: tuple[float, float, float] | None
    pressure_hpa: float | None
    temperature_c: float | None
    gps: GpsFix | None
    enc_lengths: tuple[float, float, float, float]
    enc_folds: tuple[float, float, float, float]


# --------------------------------------------------------------------------- helpers
def _codes(full_range: float, lsb: float) -> tuple[float, int, int]:
    """``(1/lsb, lowest code, highest code)`` of a signed 16-bit output with this range and step."""
    if lsb <= 0.0:
        return 0.0, 0, 0
    n = math.floor(full_range / lsb + 1e-9)
    return 1.0 / lsb, -min(32768, n), min(32767, n)


def _quantiser(full_range: float, lsb: float):
    """A function: saturate at the range and round to the LSB (the 16-bit code range when quantised)."""
    inv, lo, hi = _codes(full_range, lsb)
    if inv == 0.0:
        return lambda x: -full_range if x < -full_range else (full_range if x > full_range else x)

    def q(x: float, _inv=inv, _lo=lo, _hi=hi, _lsb=lsb, _floor=math.floor) -> float:
        c = _floor(x * _inv + 0.5)
        return (_lo if c < _lo else (_hi if c > _hi else c)) * _lsb
    return q


def _imu_quantiser(imu: ImuSpec):
    """``f(gx, gy, gz, ax, ay, az) -> (gyro, accel)``: saturated and quantised, inlined for the 1 kHz path."""
    gi, glo, ghi = _codes(imu.gyro_range, imu.gyro_lsb)
    ai, alo, ahi = _codes(imu.accel_range, imu.accel_lsb)
    if gi == 0.0 or ai == 0.0:       # a part not quantised: the general (slower) path
        qg, qa = _quantiser(imu.gyro_range, imu.gyro_lsb), _quantiser(imu.accel_range, imu.accel_lsb)
        return lambda gx, gy, gz, ax, ay, az: ((qg(gx), qg(gy), qg(gz)), (qa(ax), qa(ay), qa(az)))
    gl, al = imu.gyro_lsb, imu.accel_lsb

    def out(gx, gy, gz, ax, ay, az, _f=math.floor):
        a = _f(gx * gi + 0.5)
        b = _f(gy * gi + 0.5)
        c = _f(gz * gi + 0.5)
        d = _f(ax * ai + 0.5)
        e = _f(ay * ai + 0.5)
        f = _f(az * ai + 0.5)
        return (((glo if a < glo else ghi if a > ghi else a) * gl,
                 (glo if b < glo else ghi if b > ghi else b) * gl,
                 (glo if c < glo else ghi if c > ghi else c) * gl),
                ((alo if d < alo else ahi if d > ahi else d) * al,
                 (alo if e < alo else ahi if e > ahi else e) * al,
                 (alo if f < alo else ahi if f > ahi else f) * al))
    return out


def _rounder(lsb: float):
    """Round to ``lsb`` with no range (encoders, baro); identity when ``lsb`` is 0."""
    if lsb <= 0.0:
        return lambda x: x
    inv = 1.0 / lsb
    return lambda x, _f=math.floor: _f(x * inv + 0.5) * lsb


def _rounder4(lsb: float):
    """Four values rounded to ``lsb`` at once (the encoders), as a tuple."""
    if lsb <= 0.0:
        return tuple
    inv = 1.0 / lsb
    return lambda v, _f=math.floor: (_f(v[0] * inv + 0.5) * lsb, _f(v[1] * inv + 0.5) * lsb,
                                     _f(v[2] * inv + 0.5) * lsb, _f(v[3] * inv + 0.5) * lsb)


def _period_usec(rate_hz: float) -> int:
    return max(1, round(1e6 / rate_hz))


def _engine_of(plant, state: list, lengths: list, folds: list):
    """``plant._engine`` when it holds exactly what the public properties return (read without their copies), else None.

    :class:`sim_bridge.plant.Plant` keeps its state in an engine (Python or C) whose
    ``x``, ``accel_body``, ``arm_lengths`` and ``fold_angles`` the properties copy;
    reading them directly saves a copy per value per tick.  Anything else (a fake
    plant, an engine that changed shape) is read through the public properties.
    """
    eng = getattr(plant, "_engine", None)
    if eng is None:
        return None
    try:
        same = (eng.x.tolist() == state and eng.accel_body.tolist() == plant.accel_body.tolist()
                and eng.arm_lengths.tolist() == lengths and eng.fold_angles.tolist() == folds)
    except AttributeError:
        return None
    return eng if same else None


class _CogModel:
    """``r_CoG`` (body) of the plant's arm state: the eq. 6 sum in closed form, checked against massprops.

    Falls back to ``plant.mass_properties()`` (cached per arm state) when the plant
    has no airframe or the closed form disagrees with it.
    """

    def __init__(self, plant) -> None:
        self.plant = plant
        self.fast = False
        self._fold_key: tuple | None = None
        self._dirs: tuple = ()
        af = getattr(plant, "airframe", None)
        if af is not None:
            try:
                self.m_tip = af.arm_mass / 2.0 + af.motor_mass + af.rotor_mass
                self.m_root = af.elo_mass * af.elo_offset
                self.m_total = af.body_mass + 4.0 * (af.arm_mass + af.motor_mass + af.rotor_mass + af.elo_mass)
                self.body = tuple(af.body_mass * c for c in af.body_cog)
                self.fast = True
                for lengths, folds in ((list(plant.arm_lengths), list(plant.fold_angles)),
                                       ([0.16, 0.24, 0.2, 0.21], [0.3, -0.2, 0.1, -0.6])):
                    ref = mass_properties(af, lengths, folds)[1]
                    mine = self._closed_form(lengths, folds)
                    if max(abs(a - b) for a, b in zip(mine, ref)) > 1e-12:
                        self.fast = False
            except (AttributeError, TypeError, ValueError):
                self.fast = False

    def _directions(self, folds) -> tuple[float, ...]:
        """Unit vectors of the four arms (x, y each; eq. 13, as ``geometry.arm_azimuths``), cached per fold state."""
        key = tuple(folds)
        if key != self._fold_key:
            c = [math.cos(0.7853981633974483 - d) for d in key]       # alpha_i = pi/4 - delta_i
            s = [math.sin(0.7853981633974483 - d) for d in key]
            self._fold_key = key
            self._dirs = (-c[0], s[0], -s[1], -c[1], c[2], -s[2], s[3], c[3])
        return self._dirs

    def _closed_form(self, lengths, folds) -> tuple[float, float, float]:
        x0, y0, x1, y1, x2, y2, x3, y3 = self._directions(folds)
        m_tip, m_root, m = self.m_tip, self.m_root, self.m_total
        w0, w1, w2, w3 = (m_tip * lengths[0] + m_root, m_tip * lengths[1] + m_root,
                          m_tip * lengths[2] + m_root, m_tip * lengths[3] + m_root)
        bx, by, bz = self.body
        return ((bx + w0 * x0 + w1 * x1 + w2 * x2 + w3 * x3) / m,
                (by + w0 * y0 + w1 * y1 + w2 * y2 + w3 * y3) / m, bz / m)

    def __call__(self, lengths, folds) -> tuple[float, float, float]:
        if self.fast:
            return self._closed_form(lengths, folds)
        return tuple(float(c) for c in self.plant.mass_properties()[1])


# --------------------------------------------------------------------------- the suite
class SensorSuite:
    """All sensors of one vehicle.

    ``reset(plant)`` after ``plant.reset``; ``sample(plant)`` once per tick, before ``plant.step``.

    ``use_c`` picks the per-tick path: the C one (``sim_bridge._csensors``, the default when
    it is built) or :meth:`sample_python`, which defines it; the two give the same readings
    bit for bit.  ``use_c=True`` without the extension raises ImportError.
    """

    def __init__(self, spec: SensorSpec, seed: int, dt: float = 0.001, use_c: bool | None = None) -> None:
        if use_c is None:
            use_c = _SampleCore is not None
        elif use_c and _SampleCore is None:
            raise ImportError("sim_bridge._csensors is not built (python setup.py build_ext --inplace)")
        self.use_c = bool(use_c)
        self._core = None
        if not isinstance(spec, SensorSpec):
            raise TypeError(f"spec must be a SensorSpec, got {type(spec).__name__}")
        dt_usec = round(dt * 1e6)
        if dt_usec <= 0 or abs(dt_usec - dt * 1e6) > 1e-6:
            raise ValueError(f"dt must be a positive whole number of microseconds, got {dt}")
        self.spec = spec
        self.seed = int(seed)
        self.dt = dt
        self._dt_usec = dt_usec
        imu, k = spec.imu, spec.noise_scale
        # IMU (every tick): white std = density * sqrt(rate); bias random walk per tick = q * sqrt(dt)
        rate = 1.0 / dt
        self._imu_white = (k * imu.gyro_noise_density * math.sqrt(rate), k * imu.accel_noise_density * math.sqrt(rate))
        self._imu_walk = (k * imu.gyro_bias_random_walk * math.sqrt(dt), k * imu.accel_bias_random_walk * math.sqrt(dt))
        self._imu_out = _imu_quantiser(imu)
        self._r_imu = imu.imu_position
        self._q_mag = _quantiser(spec.mag.range, spec.mag.lsb)
        self._q_pressure = _rounder(spec.baro.pressure_lsb_hpa)
        self._q_temp = _rounder(spec.baro.temperature_lsb_c)
        self._q_len = _rounder(spec.encoders.length_lsb_m)
        self._q_fold = _rounder(spec.encoders.fold_lsb_rad)
        self._q_lengths = _rounder4(spec.encoders.length_lsb_m)
        self._q_folds = _rounder4(spec.encoders.fold_lsb_rad)
        self._mag_period = _period_usec(spec.mag.rate_hz)
        self._baro_period = _period_usec(spec.baro.rate_hz)
        self._gnss_period = _period_usec(spec.gnss.rate_hz)
        self._gnss_lag_usec = round(spec.gnss.latency_s * 1e6)
        g = spec.gnss
        self._gnss_sigma = (k * g.pos_gm_h_m, k * g.pos_gm_v_m, k * g.pos_noise_h_m, k * g.pos_noise_v_m,
                            k * g.vel_noise_h_mps, k * g.vel_noise_v_mps)
        self._gm_a = math.exp(-self._gnss_period * 1e-6 / g.pos_gm_tau_s)
        self._enc_noise = (k * spec.encoders.length_noise_m, k * spec.encoders.fold_noise_rad)
        self._enc_noisy = self._enc_noise != (0.0, 0.0)
        self._ready = False
        self._plant = self._engine = None

    # ------------------------------------------------------------------ setup
    def reset(self, plant) -> None:
        """Re-seed every stream, draw the turn-on biases and fill the GNSS history with the plant's reset state."""
        plant_dt = getattr(plant, "dt", self.dt)
        if round(plant_dt * 1e6) != self._dt_usec:
            raise ValueError(f"the plant steps dt = {plant_dt} s but the sensors were built for dt = {self.dt} s")
        spec, k = self.spec, self.spec.noise_scale
        self._rng = dict(zip(_SENSORS, (np.random.Generator(np.random.PCG64(s))
                                         for s in np.random.SeedSequence(self.seed).spawn(len(_SENSORS)))))
        t0 = int(plant.time_usec)
        s = plant.state.tolist()
        lengths = plant.arm_lengths.tolist()
        folds = plant.fold_angles.tolist()
        self._plant, self._engine = plant, _engine_of(plant, s, lengths, folds)
        # the C engine's state read in place (no array per value per tick)
        views = getattr(self._engine, "views", None)
        self._views = views()[:4] if views is not None else None
        # IMU: turn-on biases first, then the noise blocks
        imu = spec.imu
        b = self._rng["imu"].standard_normal(6)
        self._gyro_bias = b[0:3] * (k * imu.gyro_bias_turn_on)
        self._accel_bias = b[3:6] * (k * imu.accel_bias_turn_on)
        self._imu_rows: list = []
        self._imu_i = self._imu_n = 0    # the first sample draws the first block
        self._omega_prev = tuple(s[10:13])
        self._t_prev = t0 - self._dt_usec
        self._vel_prev = tuple(s[3:6])
        self._grounded = bool(getattr(plant, "on_ground", False))
        self._impact = (0.0, 0.0, 0.0)
        self._omega_dot = (0.0, 0.0, 0.0)
        self._cog = _CogModel(plant)
        rc = self._cog(lengths, folds)
        self._rc, self._rc1, self._rc2 = rc, rc, rc      # r_CoG now, one and two samples ago
        self._rc_new = None                              # r_CoG of a new arm state, entering the history
        self._cog_rate = None                            # (rc_dot, rc_ddot) while the CoG moves
        self._set_offset(rc)
        # encoders (the arm state is also the CoG's cache key)
        self._enc_rows: list = []
        self._enc_i = 0
        self._arm_key = (*lengths, *folds)
        self._enc_out = (self._q_lengths(lengths), self._q_folds(folds))
        # magnetometer: hard-iron residual, then the noise blocks
        self._hard_iron = tuple((self._rng["mag"].standard_normal(3) * (k * spec.mag.hard_iron_residual)
                                 + np.asarray(spec.mag.hard_iron)).tolist())
        self._mag_rows: list = []
        self._mag_i = 0
        self._mag_drawn = False
        self._mag_due = t0
        # barometer: drift starts at 0 (the field calibration); drift path and noise in blocks
        self._baro_drift = 0.0
        self._baro_rows: list = []
        self._baro_i = 0
        self._baro_drawn = False
        self._baro_due = t0
        # GNSS: stationary Gauss-Markov start; fixes at t0 + j P describe the truth at t0 + j P - L.
        # Before t0 the vehicle rested at its reset state, so the fixes whose truth time is
        # before t0 (the first one, at t0, among them) describe the reset state.
        self._gm = tuple(self._rng["gnss"].standard_normal(3).tolist())
        self._gnss_rows: list = []
        self._gnss_i = 0
        self._hdg_rows: list = []
        self._hdg_i = 0
        self._gnss_due = t0
        period, lag = self._gnss_period, self._gnss_lag_usec
        self._history: deque = deque()
        j = 0
        while t0 + j * period - lag < t0:
            self._history.append((t0 + j * period - lag, s))
            j += 1
        self._store_due = t0 + j * period - lag
        self._next_event = t0
        self._ready = True
        if self.use_c:
            self._start_core()

    def _start_core(self) -> None:
        """Hand the per-tick state just reset to the C path; ``sample`` is then the core's (no Python frame)."""
        from .plant import Plant           # here, so that importing the sensor models does not import the plant
        imu, enc, mag, baro = self.spec.imu, self.spec.encoders, self.spec.mag, self.spec.baro

        def rounder(lsb: float) -> tuple[float, float]:       # the constants of _rounder and _rounder4
            return (1.0 / lsb if lsb > 0.0 else 0.0, lsb)

        self._core = core = _SampleCore(
            self, SensorReadings,
            (*_codes(imu.gyro_range, imu.gyro_lsb), imu.gyro_lsb),
            (*_codes(imu.accel_range, imu.accel_lsb), imu.accel_lsb), imu.gyro_range, imu.accel_range,
            rounder(enc.length_lsb_m), rounder(enc.fold_lsb_rad), IMPACT_MAX,
            (*_codes(mag.range, mag.lsb), mag.lsb), mag.range,
            rounder(baro.pressure_lsb_hpa), rounder(baro.temperature_lsb_c),
            MAG_NED, HOME_ALT_M, ISA_T0_C, ISA_LAPSE_K_PER_M, baro.temperature_offset_c, pressure_hpa,
            getattr(type(self._plant), "on_ground", None) is Plant.on_ground)
        self.sample = core.sample

    # ------------------------------------------------------------------ noise blocks
    def _imu_block(self) -> list:
        return self._imu_block_array().tolist()

    def _imu_normals(self) -> np.ndarray:
        """The standard normals of the next IMU block, shape (n, 12): gyro and accel white, gyro and accel walk."""
        n = _BLOCK if self._imu_n else max(1, _BLOCK // _FIRST)
        self._imu_n = n
        return self._rng["imu"].standard_normal((n, 12))

    def _imu_block_array(self) -> np.ndarray:
        """The next block of IMU noise rows ``(gyro white + bias, accel white + bias)``, shape (n, 6)."""
        z = self._imu_normals()
        n = len(z)
        out = np.empty((n, 6))
        for col, bias, white, walk in ((0, "_gyro_bias", self._imu_white[0], self._imu_walk[0]),
                                       (3, "_accel_bias", self._imu_white[1], self._imu_walk[1])):
            start = getattr(self, bias)
            inc = z[:, 6 + col:9 + col] * walk
            path = np.cumsum(inc, axis=0)
            out[0, col:col + 3] = start
            out[1:, col:col + 3] = start + path[:-1]        # bias at row i: start + sum of increments before i
            setattr(self, bias, start + path[-1])
            out[:, col:col + 3] += z[:, col:col + 3] * white
        self._imu_i = 0
        return out

    def _mag_block(self) -> list:
        return self._mag_block_array().tolist()

    def _mag_block_array(self) -> np.ndarray:
        """The next block of magnetometer white noise, shape (n, 3)."""
        z = self._rng["mag"].standard_normal((_BLOCK_SLOW if self._mag_drawn else max(1, _BLOCK_SLOW // _FIRST), 3))
        self._mag_drawn = True
        self._mag_i = 0
        return z * (self.spec.noise_scale * np.asarray(self.spec.mag.noise))

    def _baro_block(self) -> list:
        return self._baro_block_array().tolist()

    def _baro_block_array(self) -> np.ndarray:
        """The next block of barometer rows ``(pressure drift + white, temperature white)``, shape (n, 2)."""
        b, k = self.spec.baro, self.spec.noise_scale
        n = _BLOCK_SLOW if self._baro_drawn else max(1, _BLOCK_SLOW // _FIRST)
        self._baro_drawn = True
        z = self._rng["baro"].standard_normal((n, 3))
        inc = z[:, 1] * (k * b.pressure_random_walk * math.sqrt(self._baro_period * 1e-6))
        path = np.cumsum(inc)
        drift = np.empty(n)
        drift[0] = self._baro_drift
        drift[1:] = self._baro_drift + path[:-1]
        self._baro_drift = self._baro_drift + path[-1]
        out = np.empty((n, 2))
        out[:, 0] = drift + z[:, 0] * (k * b.pressure_noise_hpa)
        out[:, 1] = z[:, 2] * (k * b.temperature_noise_c)
        self._baro_i = 0
        return out

    def _gnss_block(self) -> list:
        n = _BLOCK_SLOW if self._gnss_rows else max(1, _BLOCK_SLOW // _FIRST)
        z = self._rng["gnss"].standard_normal((n, 9))
        a = self._gm_a
        b = math.sqrt(1.0 - a * a)
        gm = np.empty((n, 3))
        ex, ey, ez = self._gm
        drive = (z[:, 0:3] * b).tolist()
        for i in range(n):               # exact first-order Gauss-Markov recursion, unit variance
            gm[i, 0], gm[i, 1], gm[i, 2] = ex, ey, ez
            dx, dy, dz = drive[i]
            ex, ey, ez = a * ex + dx, a * ey + dy, a * ez + dz
        self._gm = (ex, ey, ez)
        s_gh, s_gv, s_wh, s_wv, s_vh, s_vv = self._gnss_sigma
        out = np.empty((n, 6))
        out[:, 0:3] = gm * (s_gh, s_gh, s_gv) + z[:, 3:6] * (s_wh, s_wh, s_wv)
        out[:, 3:6] = z[:, 6:9] * (s_vh, s_vh, s_vv)
        self._gnss_i = 0
        return out.tolist()

    def _enc_block(self) -> list:
        z = self._rng["encoders"].standard_normal((_BLOCK if self._enc_rows else max(1, _BLOCK // _FIRST), 8))
        self._enc_i = 0
        sl, sf = self._enc_noise
        return (z * ([sl] * 4 + [sf] * 4)).tolist()

    def _arms_moved(self, key: tuple, lengths: list, folds: list) -> None:
        """The arm state changed: new r_CoG (used from the next tick's history shift) and encoder readings."""
        old = self._arm_key
        self._arm_key = key
        self._rc_new = self._cog(lengths, folds)
        if not self._enc_noisy:
            enc_l, enc_f = self._enc_out
            if key[0:4] != old[0:4]:
                enc_l = self._q_lengths(lengths)
            if key[4:8] != old[4:8]:
                enc_f = self._q_folds(folds)
            self._enc_out = (enc_l, enc_f)

    def _shift_cog(self, inv_step: float) -> None:
        """Advance the r_CoG history one sample; keep its backward-difference rate and acceleration."""
        rc = self._rc if self._rc_new is None else self._rc_new
        self._rc_new = None
        c1, c2 = self._rc, self._rc1
        self._rc2, self._rc1, self._rc = c2, c1, rc
        if rc is c1 and c1 is c2:        # still for two samples: the history is one object again
            self._cog_rate = None
        else:
            self._cog_rate = ((rc[0] - c1[0]) * inv_step, (rc[1] - c1[1]) * inv_step, (rc[2] - c1[2]) * inv_step,
                              (rc[0] - 2.0 * c1[0] + c2[0]) * inv_step * inv_step,
                              (rc[1] - 2.0 * c1[1] + c2[1]) * inv_step * inv_step,
                              (rc[2] - 2.0 * c1[2] + c2[2]) * inv_step * inv_step)
        self._set_offset(rc)

    def _set_offset(self, rc) -> None:
        rx, ry, rz = self._r_imu
        self._d_imu = d = (rx - rc[0], ry - rc[1], rz - rc[2])
        # below a picometre the rotational terms are < 1e-10 m/s^2 at 10 rad/s: skip them
        self._d_zero = abs(d[0]) < 1e-12 and abs(d[1]) < 1e-12 and abs(d[2]) < 1e-12

    def _slow(self, t: int, s: list):
        """The magnetometer, barometer and GNSS at a tick where one of them (or the GNSS history) is due."""
        mag = pressure = temperature = None
        if t >= self._mag_due:
            self._mag_due += self._mag_period * ((t - self._mag_due) // self._mag_period + 1)
            if self._mag_i >= len(self._mag_rows):
                self._mag_rows = self._mag_block()
            n = self._mag_rows[self._mag_i]
            self._mag_i += 1
            qw, qx, qy, qz = s[6], s[7], s[8], s[9]
            mn, me, md = MAG_NED
            hx, hy, hz = self._hard_iron
            qm = self._q_mag
            mag = (qm((1 - 2 * (qy * qy + qz * qz)) * mn + 2 * (qx * qy + qw * qz) * me
                      + 2 * (qx * qz - qw * qy) * md + hx + n[0]),
                   qm(2 * (qx * qy - qw * qz) * mn + (1 - 2 * (qx * qx + qz * qz)) * me
                      + 2 * (qy * qz + qw * qx) * md + hy + n[1]),
                   qm(2 * (qx * qz + qw * qy) * mn + 2 * (qy * qz - qw * qx) * me
                      + (1 - 2 * (qx * qx + qy * qy)) * md + hz + n[2]))
        if t >= self._baro_due:
            self._baro_due += self._baro_period * ((t - self._baro_due) // self._baro_period + 1)
            if self._baro_i >= len(self._baro_rows):
                self._baro_rows = self._baro_block()
            n = self._baro_rows[self._baro_i]
            self._baro_i += 1
            alt = HOME_ALT_M - s[2]
            pressure = self._q_pressure(pressure_hpa(alt) + n[0])
            temperature = self._q_temp(ISA_T0_C - ISA_LAPSE_K_PER_M * alt + self.spec.baro.temperature_offset_c + n[1])
        gps = self._gnss_sample(t, s)
        self._next_event = min(self._mag_due, self._baro_due, self._gnss_due, self._store_due)
        return mag, pressure, temperature, gps

    def _gnss_sample(self, t: int, s: list) -> GpsFix | None:
        """Keep the truth a future fix describes and deliver the fix due (None if none is, this tick)."""
        gps = None
        if t >= self._store_due:         # the truth a future fix will describe
            self._history.append((t, s))
            self._store_due += self._gnss_period * ((t - self._store_due) // self._gnss_period + 1)
        if t >= self._gnss_due:
            self._gnss_due += self._gnss_period * ((t - self._gnss_due) // self._gnss_period + 1)
            if self._gnss_i >= len(self._gnss_rows):
                self._gnss_rows = self._gnss_block()
            e = self._gnss_rows[self._gnss_i]
            self._gnss_i += 1
            t_meas, past = self._history.popleft()
            lat, lon, alt = geodetic(past[0] + e[0], past[1] + e[1], past[2] + e[2])
            g = self.spec.gnss
            gps = GpsFix(t_meas, lat, lon, alt, (past[3] + e[3], past[4] + e[4], past[5] + e[5]),
                         g.eph_m, g.epv_m, g.fix_type, g.satellites, self._heading(past) if g.heading else None)
        return gps

    def _heading(self, past: list) -> float:
        """The baseline's heading (deg, [0, 360)) at the state a fix describes, with its noise."""
        if self._hdg_i >= len(self._hdg_rows):
            n = _BLOCK_SLOW if self._hdg_rows else max(1, _BLOCK_SLOW // _FIRST)
            self._hdg_rows = (self._rng["gnss_heading"].standard_normal(n)
                              * (self.spec.noise_scale * self.spec.gnss.heading_noise_deg)).tolist()
            self._hdg_i = 0
        n = self._hdg_rows[self._hdg_i]
        self._hdg_i += 1
        qw, qx, qy, qz = past[6], past[7], past[8], past[9]
        yaw = math.degrees(math.atan2(2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qy * qy + qz * qz)))
        return (yaw + n) % 360.0

    def _encoders(self, lengths: list, folds: list):
        """Encoder readings with their optional white noise (drawn in blocks)."""
        if self._enc_i >= len(self._enc_rows):
            self._enc_rows = self._enc_block()
        n = self._enc_rows[self._enc_i]
        self._enc_i += 1
        ql, qf = self._q_len, self._q_fold
        return ((ql(lengths[0] + n[0]), ql(lengths[1] + n[1]), ql(lengths[2] + n[2]), ql(lengths[3] + n[3])),
                (qf(folds[0] + n[4]), qf(folds[1] + n[5]), qf(folds[2] + n[6]), qf(folds[3] + n[7])))

    # ------------------------------------------------------------------ one tick
    def _impact_force(self, s: list, gx: float, gy: float, gz: float, step: int) -> tuple[float, float, float]:
        """Add the pending touchdown velocity change to the specific force (body), at most IMPACT_MAX.

        A real landing gear stops the vehicle over some milliseconds, which the accelerometer
        sees; the plant's contact does it in one step.  Spreading the stop over as many ticks
        as ``IMPACT_MAX`` needs (10 g: under the 16 g range) keeps the velocity change the
        accelerometer integrates equal to the true one, so an estimator is not left with the
        descent speed it never saw end.
        """
        ix, iy, iz = self._impact
        if step <= 0:
            return gx, gy, gz
        dt = step * 1e-6
        ax, ay, az = ix / dt, iy / dt, iz / dt
        mag = math.sqrt(ax * ax + ay * ay + az * az)
        if mag > IMPACT_MAX:
            k = IMPACT_MAX / mag
            ax, ay, az = ax * k, ay * k, az * k
        self._impact = (ix - ax * dt, iy - ay * dt, iz - az * dt) if mag > IMPACT_MAX else (0.0, 0.0, 0.0)
        qw, qx, qy, qz = s[6], s[7], s[8], s[9]
        # R^T a: the NED acceleration in body axes
        bx = (1 - 2 * (qy * qy + qz * qz)) * ax + 2 * (qx * qy + qw * qz) * ay + 2 * (qx * qz - qw * qy) * az
        by = 2 * (qx * qy - qw * qz) * ax + (1 - 2 * (qx * qx + qz * qz)) * ay + 2 * (qy * qz + qw * qx) * az
        bz = 2 * (qx * qz + qw * qy) * ax + 2 * (qy * qz - qw * qx) * ay + (1 - 2 * (qx * qx + qy * qy)) * az
        return gx + bx, gy + by, gz + bz

    def sample(self, plant) -> SensorReadings:
        """The readings at ``plant.time_usec`` (call once per tick, before ``plant.step``).

        After ``reset`` with ``use_c`` this name is bound to the C core's ``sample`` on the
        instance; this method is what a call through the class (or before ``reset``) reaches.
        """
        if self._core is not None:
            return self._core.sample(plant)
        return self.sample_python(plant)

    def sample_python(self, plant) -> SensorReadings:
        """The Python definition of :meth:`sample` (the C path repeats its arithmetic, operation by operation).

        Only for a suite built with ``use_c=False``: with the C path the per-tick state lives in the core.
        """
        if self._core is not None:
            raise RuntimeError("sample_python on a suite whose per-tick state is in C (build it with use_c=False)")
        t = plant.time_usec
        eng = self._engine
        if eng is not None and plant is self._plant:     # the same values without the public copies
            views = self._views
            if views is not None:
                x, ln, fd, acc = views
                s, f, lengths, folds = x.tolist(), acc.tolist(), ln.tolist(), fd.tolist()
            else:
                s = eng.x.tolist()
                f = eng.accel_body.tolist()
                lengths = eng.arm_lengths.tolist()
                folds = eng.fold_angles.tolist()
        else:
            if not self._ready:
                raise RuntimeError("SensorSuite.sample before reset(plant)")
            s = plant.state.tolist()
            f = plant.accel_body.tolist()
            lengths = plant.arm_lengths.tolist()
            folds = plant.fold_angles.tolist()
        key = (*lengths, *folds)
        if key != self._arm_key:
            self._arms_moved(key, lengths, folds)

        # --- IMU -------------------------------------------------------------
        i = self._imu_i
        if i >= self._imu_n:
            self._imu_rows = self._imu_block()
            i = 0
        row = self._imu_rows[i]
        self._imu_i = i + 1
        wx, wy, wz = s[10], s[11], s[12]
        step = t - self._t_prev
        if step > 0:                     # a new tick (a repeated call at the same time changes nothing)
            inv = 1e6 / step
            ox, oy, oz = self._omega_prev
            self._omega_dot = ((wx - ox) * inv, (wy - oy) * inv, (wz - oz) * inv)   # backward difference
            self._omega_prev = (wx, wy, wz)
            self._t_prev = t
            grounded = bool(getattr(plant, "on_ground", False))
            if grounded and not self._grounded:
                # touchdown: the plant stops the vehicle within one step, which no force in accel_body
                # shows; the accelerometer is given that stop as a deceleration (below)
                ix, iy, iz = self._impact
                vx0, vy0, vz0 = self._vel_prev
                self._impact = (ix - vx0, iy - vy0, iz - vz0)
            self._grounded = grounded
            self._vel_prev = (s[3], s[4], s[5])
            if self._rc_new is not None or self._cog_rate is not None:
                self._shift_cog(inv)
        rate = self._cog_rate
        if self._d_zero and rate is None:
            gx, gy, gz = f                # IMU at the CoG, CoG still in the body: the plant's specific force
        else:
            ax, ay, az = self._omega_dot
            dx, dy, dz = self._d_imu                            # IMU relative to the CoG, body
            # omega_dot x d + omega x (omega x d)
            px, py, pz = wy * dz - wz * dy, wz * dx - wx * dz, wx * dy - wy * dx
            ex = wy * pz - wz * py + ay * dz - az * dy
            ey = wz * px - wx * pz + az * dx - ax * dz
            ez = wx * py - wy * px + ax * dy - ay * dx
            if rate is not None:         # the CoG moves in the body: - 2 omega x rc_dot - rc_ddot
                vx, vy, vz, jx, jy, jz = rate
                ex -= 2.0 * (wy * vz - wz * vy) + jx
                ey -= 2.0 * (wz * vx - wx * vz) + jy
                ez -= 2.0 * (wx * vy - wy * vx) + jz
            if wx == 0.0 and wy == 0.0 and wz == 0.0 and getattr(plant, "on_ground", False):
                gx, gy, gz = f           # held by the ground (the plant zeroes omega there): the reaction alone
            else:
                gx, gy, gz = f[0] + ex, f[1] + ey, f[2] + ez
        if self._impact != (0.0, 0.0, 0.0):
            gx, gy, gz = self._impact_force(s, gx, gy, gz, step)
        gyro, accel = self._imu_out(wx + row[0], wy + row[1], wz + row[2], gx + row[3], gy + row[4], gz + row[5])

        mag = pressure = temperature = gps = None
        if t >= self._next_event:
            mag, pressure, temperature, gps = self._slow(t, s)
        if self._enc_noisy:
            enc_l, enc_f = self._encoders(lengths, folds)
        else:
            enc_l, enc_f = self._enc_out
        return SensorReadings(t, gyro, accel, mag, pressure, temperature, gps, enc_l, enc_f)
