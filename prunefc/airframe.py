"""The airframe as data: one TOML file read by both the plant and the firmware.

This module is side-effect free and imports nothing from ``sim_bridge`` or
``firmware_py``: both of them read the same file through it, so the model the
firmware carries and the truth the plant simulates start from one source.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import tomllib

AIRFRAME_DIR = Path(__file__).with_name("airframes")


class AirframeError(ValueError):
    """A missing, mistyped or out-of-range airframe value; names the key and file."""


# (section, key, attribute, lower bound, upper bound, length if a vector else 0)
_SCHEMA: tuple[tuple[str, str, str, float, float, int], ...] = (
    ("environment", "g", "g", 0.1, 100.0, 0),
    ("environment", "rho", "rho", 0.01, 10.0, 0),
    ("body", "mass", "body_mass", 1e-3, 1e4, 0),
    ("body", "size", "body_size", 0.0, 100.0, 3),
    ("body", "cog", "body_cog", -10.0, 10.0, 3),
    ("body", "nominal_inertia", "nominal_inertia", 1e-6, 1e5, 3),
    ("arm", "mass", "arm_mass", 0.0, 1e3, 0),
    ("arm", "width", "arm_width", 0.0, 10.0, 0),
    ("arm", "height", "arm_height", 0.0, 10.0, 0),
    ("arm", "length_min", "arm_length_min", 1e-3, 10.0, 0),
    ("arm", "length_max", "arm_length_max", 1e-3, 10.0, 0),
    ("arm", "length_nominal", "arm_length_nominal", 1e-3, 10.0, 0),
    ("arm", "fold_min_deg", "fold_min_deg", -45.0, 45.0, 0),
    ("arm", "fold_max_deg", "fold_max_deg", -45.0, 45.0, 0),
    ("arm", "length_rate", "arm_length_rate", 1e-6, 100.0, 0),
    ("arm", "fold_rate_deg", "arm_fold_rate_deg", 1e-6, 1e4, 0),
    ("motor", "mass", "motor_mass", 0.0, 1e3, 0),
    ("motor", "radius", "motor_radius", 0.0, 10.0, 0),
    ("motor", "height", "motor_height", 0.0, 10.0, 0),
    ("rotor", "mass", "rotor_mass", 0.0, 1e3, 0),
    ("rotor", "radius", "rotor_radius", 1e-3, 10.0, 0),
    ("rotor", "height", "rotor_height", 0.0, 10.0, 0),
    ("rotor", "kf", "kf", 1e-12, 1.0, 0),
    ("rotor", "km", "km", 1e-14, 1.0, 0),
    ("rotor", "jp", "jp", 0.0, 10.0, 0),
    ("rotor", "speed_min", "speed_min", 0.0, 1e5, 0),
    ("rotor", "speed_max", "speed_max", 1.0, 1e5, 0),
    ("rotor", "time_constant", "motor_time_constant", 1e-5, 10.0, 0),
    ("telescopic_servo", "mass", "elo_mass", 0.0, 1e3, 0),
    ("telescopic_servo", "size", "elo_size", 0.0, 10.0, 3),
    ("telescopic_servo", "offset", "elo_offset", 0.0, 10.0, 0),
    ("drag", "cd", "drag_cd", 0.0, 100.0, 0),
    ("drag", "area", "drag_area", 0.0, 100.0, 0),
)


@dataclass(frozen=True)
class Airframe:
    """Every physical constant of one vehicle, SI units, angles in degrees where named ``_deg``.

    Vectors are tuples of three floats in the body frame (FRD).  ``source`` is the
    file it was read from, for error messages.
    """

    name: str
    source: str
    g: float
    rho: float
    body_mass: float
    body_size: tuple[float, float, float]
    body_cog: tuple[float, float, float]
    nominal_inertia: tuple[float, float, float]
    arm_mass: float
    arm_width: float
    arm_height: float
    arm_length_min: float
    arm_length_max: float
    arm_length_nominal: float
    fold_min_deg: float
    fold_max_deg: float
    arm_length_rate: float
    arm_fold_rate_deg: float
    motor_mass: float
    motor_radius: float
    motor_height: float
    rotor_mass: float
    rotor_radius: float
    rotor_height: float
    kf: float
    km: float
    jp: float
    speed_min: float
    speed_max: float
    motor_time_constant: float
    elo_mass: float
    elo_size: tuple[float, float, float]
    elo_offset: float
    drag_cd: float
    drag_area: float
    extra: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)

    @property
    def total_mass(self) -> float:
        """Vehicle mass: fuselage plus four arms with motor, rotor and telescopic servo (eq. 6)."""
        return self.body_mass + 4.0 * (self.arm_mass + self.motor_mass + self.rotor_mass + self.elo_mass)

    @property
    def fold_min(self) -> float:
        """Lowest fold angle delta_i, radians."""
        return math.radians(self.fold_min_deg)

    @property
    def fold_max(self) -> float:
        """Highest fold angle delta_i, radians."""
        return math.radians(self.fold_max_deg)

    @property
    def arm_fold_rate(self) -> float:
        """Fold servo rate limit, rad/s."""
        return math.radians(self.arm_fold_rate_deg)

    @property
    def hover_speed(self) -> float:
        """Rotor speed (rad/s) at which four equal rotors carry the vehicle's weight."""
        return math.sqrt(self.total_mass * self.g / (4.0 * self.kf))


def _resolve(name_or_path: str | Path) -> Path:
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.is_file():
        return path
    candidate = AIRFRAME_DIR / f"{name_or_path}.toml"
    if not candidate.exists():
        known = ", ".join(sorted(p.stem for p in AIRFRAME_DIR.glob("*.toml")))
        raise AirframeError(f"unknown airframe '{name_or_path}' (known: {known}; or give a path to a .toml file)")
    return candidate


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise AirframeError(f"{where}: expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise AirframeError(f"{where}: must be finite, got {value!r}")
    return v


def load_airframe(name_or_path: str | Path = "paper") -> Airframe:
    """Read and validate an airframe by name (``"paper"``) or by path to a TOML file.

    Raises :class:`AirframeError` naming the file and the ``section.key`` for a
    missing key, a wrong type, an out-of-range value or an inconsistent range.
    """
    path = _resolve(name_or_path)
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise AirframeError(f"{path}: no such airframe file") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise AirframeError(f"{path}: not valid TOML: {exc}") from None
    values: dict[str, Any] = {"name": str(raw.get("name", path.stem)), "source": str(path)}
    for section, key, attr, lo, hi, n in _SCHEMA:
        where = f"{path}: [{section}] {key}"
        table = raw.get(section)
        if not isinstance(table, dict):
            raise AirframeError(f"{path}: missing section [{section}] (needed for '{key}')")
        if key not in table:
            raise AirframeError(f"{where}: missing key")
        value = table[key]
        if n:
            if not isinstance(value, list) or len(value) != n:
                raise AirframeError(f"{where}: expected a list of {n} numbers, got {value!r}")
            nums = tuple(_number(v, where) for v in value)
            bad = [v for v in nums if not lo <= v <= hi]
            if bad:
                raise AirframeError(f"{where}: {bad[0]} is outside [{lo}, {hi}]")
            values[attr] = nums
        else:
            num = _number(value, where)
            if not lo <= num <= hi:
                raise AirframeError(f"{where}: {num} is outside [{lo}, {hi}]")
            values[attr] = num
    known_sections = {s for s, *_ in _SCHEMA} | {"name"}
    values["extra"] = {k: v for k, v in raw.items() if k not in known_sections}
    af = Airframe(**values)
    _check_consistency(af, path)
    # the fuselage inertia is back-solved from nominal_inertia: refuse a file that makes it
    # non-positive now, at load, rather than at the first mass-property evaluation
    from .massprops import body_inertia
    body_inertia(af)
    return af


def _check_consistency(af: Airframe, path: Path) -> None:
    if not af.arm_length_min <= af.arm_length_nominal <= af.arm_length_max:
        raise AirframeError(f"{path}: [arm] length_nominal {af.arm_length_nominal} is outside "
                            f"[length_min, length_max] = [{af.arm_length_min}, {af.arm_length_max}]")
    if af.arm_length_min >= af.arm_length_max:
        raise AirframeError(f"{path}: [arm] length_min must be below length_max")
    if af.fold_min_deg > 0.0 or af.fold_max_deg < 0.0 or af.fold_min_deg >= af.fold_max_deg:
        raise AirframeError(f"{path}: [arm] fold range [{af.fold_min_deg}, {af.fold_max_deg}] deg must contain 0")
    if af.speed_min >= af.speed_max:
        raise AirframeError(f"{path}: [rotor] speed_min must be below speed_max")
    if af.hover_speed >= af.speed_max:
        raise AirframeError(f"{path}: [rotor] speed_max {af.speed_max} rad/s cannot lift the vehicle "
                            f"(hover needs {af.hover_speed:.0f} rad/s)")


def airframe_fields() -> list[str]:
    """Names of the numeric attributes of :class:`Airframe` (for tables and C structs)."""
    return [f.name for f in fields(Airframe) if f.name not in ("name", "source", "extra")]
