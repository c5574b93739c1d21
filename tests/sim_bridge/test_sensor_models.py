"""The sensor models against closed forms and statistics (sim_bridge.sensor_models, docs/sensors.md).

The oracles are independent of the implementation: the datasheet formula
``std = density * sqrt(rate)`` with chi-square bounds, the random walk's linear
variance over seeds, the rigid-body kinematics of an offset mount
(``omega x (omega x r)``) and of a CoG that moves with the arms (from the part
masses, not from ``prunefc.massprops``), and a state history replayed by hand for
the GNSS latency.  Chi-square bounds are taken at a two-sided false-failure
probability of 1e-6 each.  The C per-tick path (sim_bridge._csensors) is checked
against the Python definition, ``SensorSuite(use_c=False)``, bit for bit.
"""
from __future__ import annotations

import math
import struct
from dataclasses import fields, replace
from statistics import NormalDist

import numpy as np
import pytest

from prunefc.airframe import AirframeError, load_airframe
from prunefc.massprops import mass_properties
from prunefc.scenario import ScenarioError, load_scenario, load_world
import sim_bridge.sensor_models as sm
from sim_bridge.plant import Plant
from sim_bridge.sensor_models import (
    GNSS_PRESETS, BaroSpec, EncoderSpec, GnssSpec, GpsFix, ImuSpec, MagSpec, SensorReadings, SensorSpec, SensorSuite,
    _CogModel)
from sim_bridge.sensors import HOME_ALT_M, MAG_NED, geodetic, magnetometer_body, pressure_hpa

AF = load_airframe("paper")
ALPHA = 1e-6
DT = 0.001


def chi2_bounds(n: int) -> tuple[float, float]:
    """Bounds on ``s^2 / sigma^2`` (known mean, n samples) at a two-sided probability ALPHA.

    The chi-square quantiles by the Wilson-Hilferty cube-root normal approximation,
    ``chi2_p(n) / n = (1 - 2/(9n) + z_p sqrt(2/(9n)))^3``, good to 0.15 % of the bound for
    the n >= 200 used here (and it spares the test the seconds of importing scipy.stats).
    """
    z = NormalDist().inv_cdf(1 - ALPHA / 2)
    c = 2.0 / (9.0 * n)
    return (1 - c - z * math.sqrt(c)) ** 3, (1 - c + z * math.sqrt(c)) ** 3


class FakePlant:
    """The attributes SensorSuite reads, set by the test; no dynamics (the test advances time)."""

    def __init__(self, airframe=None):
        self.dt = DT
        self.time_usec = 0
        self.p = [0.0, 0.0, 0.0]
        self.v = [0.0, 0.0, 0.0]
        self.q = [1.0, 0.0, 0.0, 0.0]
        self.w = [0.0, 0.0, 0.0]
        self.f = [0.0, 0.0, -AF.g]
        self.lengths = [0.2] * 4
        self.folds = [0.0] * 4
        self.on_ground = False
        self.cog = (0.0, 0.0, 0.0)
        if airframe is not None:
            self.airframe = airframe

    @property
    def state(self):
        return np.array(self.p + self.v + self.q + self.w + [0.0] * 4)

    @property
    def accel_body(self):
        return np.array(self.f)

    @property
    def arm_lengths(self):
        return np.array(self.lengths)

    @property
    def fold_angles(self):
        return np.array(self.folds)

    def mass_properties(self):
        if hasattr(self, "airframe"):
            return mass_properties(self.airframe, self.lengths, self.folds)
        return 37.0, np.array(self.cog), np.eye(3)

    def tick(self):
        self.time_usec += 1000


class PublicOnly:
    """A real plant seen through its public properties only (no ``_engine``)."""

    def __init__(self, plant):
        self._p = plant

    def __getattr__(self, name):
        if name == "_engine":
            raise AttributeError(name)
        return getattr(self._p, name)


def quiet(**changes) -> SensorSpec:
    """No noise anywhere (K = 0) unless ``changes`` say otherwise; keys ``imu``/``mag``/... take dicts."""
    base = SensorSpec(noise_scale=0.0)
    return SensorSpec.from_mapping(changes, base=base)


def run(suite, plant, n):
    out = []
    for _ in range(n):
        out.append(suite.sample(plant))
        plant.tick()
    return out


def q(x, lsb):
    return math.floor(x / lsb + 0.5) * lsb


# ---------------------------------------------------------------- IMU noise
WHITE_ONLY = {"gyro_bias_turn_on": 0.0, "gyro_bias_random_walk": 0.0, "gyro_lsb": 0.0,
              "accel_bias_turn_on": 0.0, "accel_bias_random_walk": 0.0, "accel_lsb": 0.0}


def test_gyro_and_accel_white_noise_std_is_density_times_sqrt_rate():
    spec = SensorSpec.from_mapping({"imu": WHITE_ONLY})
    plant = FakePlant()
    suite = SensorSuite(spec, seed=11)
    suite.reset(plant)
    n = 10000
    r = run(suite, plant, n)
    gyro = np.array([x.gyro for x in r])
    accel = np.array([x.accel for x in r]) - [0.0, 0.0, -AF.g]
    lo, hi = chi2_bounds(3 * n)
    for got, density in ((gyro, ImuSpec().gyro_noise_density), (accel, ImuSpec().accel_noise_density)):
        sigma = density * math.sqrt(1.0 / DT)          # the datasheet formula, 1 kHz
        ratio = np.mean(got ** 2) / sigma ** 2
        assert lo < ratio < hi, (ratio, lo, hi)
    # the numbers themselves: 2.8 mdps/sqrt(Hz) and 70 ug/sqrt(Hz) at 1 kHz
    assert ImuSpec().gyro_noise_density * math.sqrt(1000) == pytest.approx(math.radians(0.0028) * 31.6227766)
    assert ImuSpec().accel_noise_density * math.sqrt(1000) == pytest.approx(70e-6 * 9.80665 * 31.6227766)


def test_bias_random_walk_variance_grows_linearly_in_time():
    spec = SensorSpec.from_mapping({"imu": {"gyro_noise_density": 0.0, "accel_noise_density": 0.0,
                                            "gyro_bias_turn_on": 0.0, "accel_bias_turn_on": 0.0,
                                            "gyro_lsb": 0.0, "accel_lsb": 0.0}})
    ticks = (25, 50, 100)
    seeds = 200
    g = {k: [] for k in ticks}
    a = {k: [] for k in ticks}
    plant = FakePlant()
    for seed in range(seeds):
        plant.time_usec = 0
        suite = SensorSuite(spec, seed=seed)
        suite.reset(plant)
        r = run(suite, plant, ticks[-1] + 1)
        for k in ticks:
            g[k].extend(r[k].gyro)
            a[k].extend(np.array(r[k].accel) - [0.0, 0.0, -AF.g])
    lo, hi = chi2_bounds(3 * seeds)
    imu = ImuSpec()
    for k in ticks:        # the bias at tick k is the sum of k increments: variance q^2 k dt
        for got, walk in ((g[k], imu.gyro_bias_random_walk), (a[k], imu.accel_bias_random_walk)):
            ratio = np.mean(np.square(got)) / (walk ** 2 * k * DT)
            assert lo < ratio < hi, (k, ratio)


def test_turn_on_bias_is_drawn_once_per_seed_and_scaled():
    plant = FakePlant()
    spec = SensorSpec.from_mapping({"imu": {"gyro_noise_density": 0.0, "gyro_bias_random_walk": 0.0,
                                            "gyro_lsb": 0.0}})
    biases = []
    for seed in range(400):
        suite = SensorSuite(spec, seed=seed)
        suite.reset(plant)
        first = run(suite, plant, 3)
        assert first[0].gyro == first[1].gyro == first[2].gyro      # constant within a run
        biases.extend(first[0].gyro)
    lo, hi = chi2_bounds(len(biases))
    assert lo < np.mean(np.square(biases)) / math.radians(0.5) ** 2 < hi


# ---------------------------------------------------------------- quantisation and range
def test_readings_are_whole_multiples_of_the_lsb_and_saturate_at_the_range():
    spec = SensorSpec()                                    # default noise: values land anywhere
    plant = FakePlant()
    plant.w = [0.123, -0.456, 0.789]
    plant.f = [1.234, -2.345, -9.5]
    plant.lengths = [0.2012345, 0.1876543, 0.2333333, 0.15]
    plant.folds = [0.1234, -0.3, 0.0, 0.7]
    suite = SensorSuite(spec, seed=5)
    suite.reset(plant)
    imu, mag, enc = spec.imu, spec.mag, spec.encoders
    for r in run(suite, plant, 50):
        for values, lsb in ((r.gyro, imu.gyro_lsb), (r.accel, imu.accel_lsb), (r.mag or (), mag.lsb),
                            (r.enc_lengths, enc.length_lsb_m), (r.enc_folds, enc.fold_lsb_rad)):
            codes = np.array(values) / lsb
            assert np.all(np.abs(codes - np.round(codes)) < 1e-6), (values, lsb)
    # the LSBs are those of a 16-bit output at +/-2000 dps and +/-16 g, 6842 LSB/G, 12 bits, 0.01 mm
    assert imu.gyro_lsb == pytest.approx(math.radians(2000) / 32768)
    assert imu.accel_lsb == pytest.approx(16 * 9.80665 / 32768)
    assert mag.lsb == pytest.approx(1 / 6842)
    assert enc.fold_lsb_rad == pytest.approx(math.radians(360 / 4096)) and enc.length_lsb_m == 1e-5
    # K = 0: the reading is the truth rounded to the LSB
    plant.time_usec = 0
    ideal = SensorSuite(quiet(), seed=5)
    ideal.reset(plant)
    r = ideal.sample(plant)
    assert r.gyro == tuple(q(x, imu.gyro_lsb) for x in plant.w)
    assert r.accel == tuple(q(x, imu.accel_lsb) for x in plant.f)
    assert r.enc_lengths == tuple(q(x, 1e-5) for x in plant.lengths)
    assert r.enc_folds == tuple(q(x, 2 * math.pi / 4096) for x in plant.folds)
    assert r.gyro != tuple(plant.w) and r.enc_lengths != tuple(plant.lengths)


def test_saturation_clamps_at_the_16_bit_codes():
    plant = FakePlant()
    plant.w = [50.0, -50.0, 10.0]                          # beyond +/-2000 dps = 34.9 rad/s
    plant.f = [200.0, -200.0, -9.76]                       # beyond +/-16 g = 156.9 m/s^2
    suite = SensorSuite(quiet(mag={"hard_iron": [5.0, -5.0, 0.0]}), seed=0)
    suite.reset(plant)
    r = suite.sample(plant)
    imu = ImuSpec()
    assert r.gyro[:2] == (32767 * imu.gyro_lsb, -32768 * imu.gyro_lsb)
    assert r.gyro[2] == q(10.0, imu.gyro_lsb)
    assert r.accel[:2] == (32767 * imu.accel_lsb, -32768 * imu.accel_lsb)
    assert r.mag[:2] == pytest.approx((4.0, -4.0), abs=1e-12)   # +/-4 gauss at 6842 LSB/gauss


# ---------------------------------------------------------------- accelerometer kinematics
def test_accelerometer_at_rest_level_reads_minus_g():
    plant = Plant(AF, backend="c")
    plant.reset()                                          # on the ground, level
    ideal = SensorSuite(quiet(), seed=1)
    ideal.reset(plant)
    lsb = ImuSpec().accel_lsb
    assert ideal.sample(plant).accel == (0.0, 0.0, q(-AF.g, lsb))
    noisy = SensorSuite(SensorSpec(), seed=1)
    noisy.reset(plant)
    acc = []
    for _ in range(2000):
        acc.append(noisy.sample(plant).accel)
        plant.step([0.0] * 4, [0.2] * 4, [0.0] * 4)
    mean = np.mean(acc, axis=0)
    # the turn-on bias (its 1-sigma per axis) and averaged noise: within 6 sigma of the turn-on bias
    assert np.all(np.abs(mean - [0.0, 0.0, -AF.g]) < 6 * ImuSpec().accel_bias_turn_on)


def test_steady_spin_offset_mount_reads_the_centripetal_term():
    r_imu = (0.3, -0.2, 0.1)
    omega = 3.0
    plant = FakePlant()
    plant.w = [0.0, 0.0, omega]
    suite = SensorSuite(quiet(imu={"imu_position": list(r_imu), "accel_lsb": 0.0}), seed=0)
    suite.reset(plant)
    for r in run(suite, plant, 5):
        # omega x (omega x r) = -omega^2 (r_x, r_y, 0) for a spin about z
        assert r.accel == pytest.approx((-omega ** 2 * r_imu[0], -omega ** 2 * r_imu[1], -AF.g), abs=1e-12)


@pytest.mark.parametrize("backend", ["c", "python"])
def test_free_fall_spin_with_the_real_plant_reads_omega_squared_r(backend):
    plant = Plant(AF, backend=backend)
    omega = 2.0
    plant.reset(position_ned=(0.0, 0.0, -100.0), on_ground=False, rotor_speeds=[0.0] * 4,
                omega_body=(0.0, 0.0, omega))
    suite = SensorSuite(quiet(imu={"imu_position": [0.5, 0.0, 0.0], "accel_lsb": 0.0}), seed=0)
    suite.reset(plant)
    for _ in range(30):
        r = suite.sample(plant)
        f = plant.accel_body                               # drag only in free fall (small)
        assert r.accel[0] - f[0] == pytest.approx(-omega ** 2 * 0.5, rel=1e-6)
        assert abs(r.accel[1] - f[1]) < 1e-6
        plant.step([0.0] * 4, [0.2] * 4, [0.0] * 4)


def _cog_rate_closed_form(af, arm: int, length_rate: float) -> np.ndarray:
    """d r_CoG / dt when only arm ``arm`` (0-based, unfolded) telescopes, from the part masses (eq. 6)."""
    moving = af.arm_mass / 2 + af.motor_mass + af.rotor_mass      # the arm's centre moves at half the rate
    azimuth = (135.0, -135.0, -45.0, 45.0)[arm]                    # docs/model.md: arm 1 back-right ...
    e = np.array([math.cos(math.radians(azimuth)), math.sin(math.radians(azimuth)), 0.0])
    return moving * length_rate / af.total_mass * e


@pytest.mark.parametrize("omega", [0.0, 2.0])
def test_a_retracting_arm_moves_the_cog_and_the_accelerometer_shows_it(omega):
    rate = -0.05                                           # arm 1 retracts at the servo's 5 cm/s
    plant = FakePlant(airframe=AF)
    plant.lengths = [0.25, 0.2, 0.2, 0.2]
    plant.w = [0.0, 0.0, omega]
    suite = SensorSuite(quiet(imu={"accel_lsb": 0.0}), seed=0)
    suite.reset(plant)
    v = _cog_rate_closed_form(AF, 0, rate)
    c0 = np.array(mass_properties(AF, plant.lengths, plant.folds)[1])
    w = np.array(plant.w)
    f = np.array(plant.f)
    readings = [suite.sample(plant)]
    for k in range(1, 30):
        plant.tick()
        plant.lengths = [0.25 + rate * k * DT, 0.2, 0.2, 0.2]
        readings.append(suite.sample(plant))
        d = -(c0 + v * k * DT)                             # IMU at the body origin, relative to the CoG
        expected = f + np.cross(w, np.cross(w, d)) - 2 * np.cross(w, v)
        if k == 1:                                         # the servo's step in rate: -rc_ddot over one tick
            expected = expected - v / DT
        assert readings[-1].accel == pytest.approx(tuple(expected), abs=1e-9), k
    # the velocity the mount gains relative to the CoG is -rc_dot (omega = 0: nothing else)
    if omega == 0.0:
        dv = sum(np.array(r.accel) - f for r in readings) * DT
        assert dv == pytest.approx(tuple(-v), abs=1e-12)
    assert np.linalg.norm(v / DT) > 1.0                   # ~1.1 m/s^2: well above the accel noise


def test_the_real_plant_with_an_arm_retracting_shows_the_cog_term():
    plant = Plant(AF, backend="c")
    plant.reset(position_ned=(0.0, 0.0, -5.0), on_ground=False)
    suite = SensorSuite(quiet(imu={"accel_lsb": 0.0}), seed=0)
    suite.reset(plant)
    hover = [AF.hover_speed] * 4
    cmd = [0.15, 0.2, 0.2, 0.2]
    suite.sample(plant)
    plant.step(hover, cmd, [0.0] * 4)
    r = suite.sample(plant)                                # the tick after the servo starts
    v = _cog_rate_closed_form(AF, 0, -AF.arm_length_rate)
    extra = np.array(r.accel) - plant.accel_body
    assert extra == pytest.approx(tuple(-v / DT), rel=0.02, abs=1e-3)
    plant.step(hover, cmd, [0.0] * 4)
    r = suite.sample(plant)                                # steady retraction: the spike is gone
    assert np.linalg.norm(np.array(r.accel) - plant.accel_body) < 1e-3


def test_on_the_ground_the_imu_reads_the_reaction_while_the_arms_move():
    plant = Plant(AF, backend="c")
    plant.reset()                                          # held on the ground
    suite = SensorSuite(quiet(imu={"accel_lsb": 0.0}), seed=0)
    suite.reset(plant)
    for _ in range(20):
        r = suite.sample(plant)
        assert plant.on_ground and r.accel == tuple(plant.accel_body)
        plant.step([0.0] * 4, [0.15, 0.25, 0.2, 0.2], [0.5, 0.0, 0.0, 0.0])
    assert plant.arm_lengths[0] < 0.2                      # the arms did move


def test_cog_closed_form_matches_massprops_and_the_fallback_agrees():
    plant = FakePlant(airframe=AF)
    model = _CogModel(plant)
    assert model.fast
    rng = np.random.default_rng(3)
    for _ in range(20):
        lengths = rng.uniform(0.15, 0.25, 4).tolist()
        folds = rng.uniform(-0.7, 0.7, 4).tolist()
        assert model(lengths, folds) == pytest.approx(tuple(mass_properties(AF, lengths, folds)[1]), abs=1e-14)
    slow = FakePlant()
    slow.cog = (0.01, -0.02, 0.003)
    assert _CogModel(slow)([0.2] * 4, [0.0] * 4) == slow.cog


# ---------------------------------------------------------------- magnetometer and barometer
def test_mag_and_baro_rates_and_first_samples_on_tick_zero():
    plant = FakePlant()
    suite = SensorSuite(SensorSpec(), seed=0)
    suite.reset(plant)
    r = run(suite, plant, 1000)
    mag_ticks = [k for k, x in enumerate(r) if x.mag is not None]
    baro_ticks = [k for k, x in enumerate(r) if x.pressure_hpa is not None]
    assert mag_ticks == list(range(0, 1000, 10))          # 100 Hz
    assert baro_ticks == list(range(0, 1000, 20))         # 50 Hz
    assert all((x.temperature_c is None) == (x.pressure_hpa is None) for x in r)


def test_mag_reads_the_earth_field_in_body_axes_and_baro_the_isa_pressure():
    plant = FakePlant()
    plant.q = [math.cos(0.3), 0.1, math.sin(0.3) * 0.7, 0.2]
    norm = math.sqrt(sum(c * c for c in plant.q))
    plant.q = [c / norm for c in plant.q]
    plant.p = [3.0, -4.0, -12.0]
    suite = SensorSuite(quiet(mag={"lsb": 0.0}), seed=0)
    suite.reset(plant)
    r = suite.sample(plant)
    assert r.mag == pytest.approx(magnetometer_body(*plant.q), abs=1e-15)
    assert np.linalg.norm(r.mag) == pytest.approx(np.linalg.norm(MAG_NED))
    assert r.pressure_hpa == pressure_hpa(HOME_ALT_M + 12.0)
    assert r.temperature_c == pytest.approx(15.0 - 0.0065 * (HOME_ALT_M + 12.0))
    # the residual hard iron (3 mG 1-sigma) is drawn once per seed; a raw offset adds as set
    plant.time_usec = 0
    raw = SensorSuite(SensorSpec.from_mapping({"mag": {"lsb": 0.0, "noise": 0.0, "hard_iron": [0.1, 0.0, -0.05]}}),
                      seed=4)
    raw.reset(plant)
    got = np.array(raw.sample(plant).mag) - magnetometer_body(*plant.q) - [0.1, 0.0, -0.05]
    assert 0.0 < np.max(np.abs(got)) < 6 * 3e-3


def test_baro_noise_and_drift():
    plant = FakePlant()
    spec = SensorSpec.from_mapping({"baro": {"pressure_random_walk": 0.0, "rate_hz": 1000.0}})
    suite = SensorSuite(spec, seed=2)
    suite.reset(plant)
    p = np.array([x.pressure_hpa for x in run(suite, plant, 10_000)])
    lo, hi = chi2_bounds(len(p))
    assert lo < np.mean((p - pressure_hpa(HOME_ALT_M)) ** 2) / 0.012 ** 2 < hi
    # the drift alone: a random walk, variance q^2 t after t seconds, over seeds (at 1 kHz, t = 0.05 s)
    spec = SensorSpec.from_mapping({"baro": {"pressure_noise_hpa": 0.0, "rate_hz": 1000.0}})
    ends = []
    for seed in range(200):
        plant.time_usec = 0
        s = SensorSuite(spec, seed=seed)
        s.reset(plant)
        last = [x.pressure_hpa for x in run(s, plant, 51)]
        ends.append(last[-1] - pressure_hpa(HOME_ALT_M))
    lo, hi = chi2_bounds(len(ends))
    assert lo < np.mean(np.square(ends)) / (BaroSpec().pressure_random_walk ** 2 * 0.05) < hi


# ---------------------------------------------------------------- GNSS
def _moving(t: float):
    """A made-up trajectory and its velocity (NED)."""
    return [1.0 + 2.0 * t, -3.0 * t, -5.0 - t * t], [2.0, -3.0, -2.0 * t]


@pytest.mark.parametrize("preset", ["rtk", "standard"])
def test_gnss_fix_describes_the_state_exactly_latency_earlier(preset):
    plant = FakePlant()
    plant.p, plant.v = _moving(0.0)
    suite = SensorSuite(quiet(gnss=preset), seed=0)
    suite.reset(plant)
    spec = GNSS_PRESETS[preset]
    lag = round(spec.latency_s * 1e6)
    fixes = []
    for _ in range(2000):
        plant.p, plant.v = _moving(plant.time_usec * 1e-6)
        r = suite.sample(plant)
        if r.gps is not None:
            fixes.append((plant.time_usec // 1000, r.gps))
        plant.tick()
    assert [k for k, _ in fixes] == list(range(0, 2000, 100))   # 10 Hz, the first on tick 0
    for k, fix in fixes:
        t_meas = k * 1000 - lag
        assert fix.time_usec == t_meas
        p, v = _moving(max(t_meas, 0) * 1e-6)              # before tick 0 the vehicle sat at its reset state
        assert (fix.lat_deg, fix.lon_deg, fix.alt_m) == geodetic(*p)
        assert fix.vel_ned == tuple(v)
        assert (fix.eph_m, fix.epv_m) == (spec.eph_m, spec.epv_m)
        assert fix.fix_type == {"rtk": 6, "standard": 3}[preset]
    assert fixes[0][1].alt_m == HOME_ALT_M + 5.0


def test_gnss_presets_numbers():
    rtk, std = GNSS_PRESETS["rtk"], GNSS_PRESETS["standard"]
    assert SensorSpec().gnss == rtk
    # rtk: ~1 cm horizontal per axis (0.01 m + 1 ppm CEP = 1.18 sigma), ~1.6 cm vertical (R50 = 0.674 sigma)
    assert 0.008 < rtk.eph_m < 0.012 and 0.014 < rtk.epv_m < 0.03
    assert 0.05 <= rtk.latency_s <= 0.1 and rtk.fix_type == 6 and rtk.rate_hz == 10.0
    # standard: 1.5 m CEP -> 1.27 m per axis, correlated over 60 s; 100-200 ms late
    assert std.eph_m == pytest.approx(1.5 / 1.1774, rel=0.01)
    assert std.pos_gm_h_m > 3 * std.pos_noise_h_m and std.pos_gm_tau_s == 60.0
    assert 0.1 <= std.latency_s <= 0.2 and std.fix_type == 3


def _yaw_quat(yaw: float) -> list[float]:
    return [math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)]


def test_dual_antenna_heading_is_the_baseline_heading_latency_earlier_with_its_noise():
    """The rtk pair reports the heading of the body x axis at the fix's time: exact with K = 0
    (north as 0, never 360), and with K = 1 white noise of heading_noise_deg (chi-square on
    2,000 fixes).  One receiver (rtk-single) and the standard preset report no heading."""
    def fixes(spec, n_ticks, yaw_of_t):
        plant = FakePlant()
        suite = SensorSuite(spec, seed=11)
        plant.q = _yaw_quat(yaw_of_t(0.0))
        suite.reset(plant)
        out = []
        for _ in range(n_ticks):
            plant.q = _yaw_quat(yaw_of_t(plant.time_usec * 1e-6))
            r = suite.sample(plant)
            if r.gps is not None:
                out.append(r.gps)
            plant.tick()
        return out

    turning = lambda t: 0.7 * t - 0.2            # rad: through north and around
    for fix in fixes(quiet(), 6000, turning):
        truth = math.degrees(turning(max(fix.time_usec, 0) * 1e-6)) % 360.0
        assert 0.0 <= fix.yaw_deg < 360.0
        assert abs((fix.yaw_deg - truth + 180.0) % 360.0 - 180.0) < 1e-9
    sd = GNSS_PRESETS["rtk"].heading_noise_deg
    noisy = fixes(SensorSpec(), 200_000, lambda t: 0.5)
    err = np.array([(f.yaw_deg - math.degrees(0.5) + 180.0) % 360.0 - 180.0 for f in noisy])
    lo, hi = chi2_bounds(len(err))
    assert lo < np.mean(err ** 2) / sd ** 2 < hi
    for preset in ("rtk-single", "standard"):
        assert all(f.yaw_deg is None for f in fixes(SensorSpec.from_mapping({"gnss": preset}), 500, turning))


def test_the_heading_stream_leaves_every_other_reading_alone():
    """rtk and rtk-single differ only in the heading: the same seed gives the same IMU, mag, baro,
    encoder and GNSS position/velocity readings (the heading draws from its own stream)."""
    a = _replay(SensorSpec(), 7)
    b = _replay(SensorSpec.from_mapping({"gnss": "rtk-single"}), 7)
    strip = lambda r: replace(r, gps=None if r.gps is None else replace(r.gps, yaw_deg=None))
    assert [strip(x) for x in a] == b
    assert any(x.gps is not None and x.gps.yaw_deg is not None for x in a)


def test_standard_gnss_error_is_gauss_markov_with_its_sigma_and_correlation():
    # the standard preset's correlated part alone, sped up (1 kHz fixes, tau 0.02 s) to keep the test short:
    # the recursion only sees a = exp(-dt_fix / tau), here exp(-0.05) as for 10 Hz and tau = 2 s
    plant = FakePlant()
    spec = SensorSpec.from_mapping({"gnss": {"preset": "standard", "pos_noise_h_m": 0.0, "pos_noise_v_m": 0.0,
                                             "pos_gm_tau_s": 0.02, "rate_hz": 1000.0}})
    suite = SensorSuite(spec, seed=9)
    suite.reset(plant)
    north = []
    lat0 = geodetic(0.0, 0.0, 0.0)[0]
    for r in run(suite, plant, 10_000):                   # 10000 fixes, 500 correlation times
        if r.gps is not None:
            north.append(math.radians(r.gps.lat_deg - lat0) * 6378137.0)
    north = np.array(north)
    assert len(north) == 10000
    sigma = GNSS_PRESETS["standard"].pos_gm_h_m
    a = math.exp(-0.05)
    # the sample variance of an AR(1) has the spread of n (1 - a^2) / (1 + a^2) independent samples
    lo, hi = chi2_bounds(int(len(north) * (1 - a * a) / (1 + a * a)))
    assert lo < np.mean(north ** 2) / sigma ** 2 < hi
    # autocorrelation a at one fix (std ~ sqrt((1 - a^2) / n) = 0.003) and e^-1 at one tau (20 fixes, std ~ 0.045)
    var = np.mean(north ** 2)
    assert np.mean(north[1:] * north[:-1]) / var == pytest.approx(a, abs=0.015)
    assert np.mean(north[20:] * north[:-20]) / var == pytest.approx(math.exp(-1.0), abs=0.2)


# ---------------------------------------------------------------- determinism, streams, noise scale
def _trajectory(n=600, with_airframe=True):
    """A real-plant trajectory (arms moving, wind) recorded as fake-plant snapshots.

    Without the airframe the snapshots report a fixed CoG, so the accelerometer has no CoG-motion term.
    """
    plant = Plant(AF, backend="c", seed=3)
    plant.reset(position_ned=(0.0, 0.0, -5.0), on_ground=False)
    plant.set_wind((1.0, -2.0, 0.0), w20=3.0)
    snaps = []
    for k in range(n):
        s = FakePlant(airframe=AF if with_airframe else None)
        x = plant.state.tolist()
        s.time_usec = plant.time_usec
        s.p, s.v, s.q, s.w = x[0:3], x[3:6], x[6:10], x[10:13]
        s.f, s.lengths, s.folds = plant.accel_body.tolist(), plant.arm_lengths.tolist(), plant.fold_angles.tolist()
        snaps.append(s)
        plant.step([AF.hover_speed * 1.01] * 4, [0.15, 0.25, 0.2, 0.2], [0.3, 0.0, -0.2, 0.0])
    return snaps


TRAJ = None


def _replay(spec, seed, snaps=None):
    global TRAJ
    if snaps is None:
        TRAJ = TRAJ or _trajectory()
        snaps = TRAJ
    suite = SensorSuite(spec, seed=seed)
    suite.reset(snaps[0])
    return [suite.sample(s) for s in snaps]


def test_same_seed_same_readings_different_seed_different():
    a = _replay(SensorSpec(), 7)
    b = _replay(SensorSpec(), 7)
    c = _replay(SensorSpec(), 8)
    assert a == b
    assert sum(x.gyro != y.gyro for x, y in zip(a, c)) > 0.95 * len(a)
    assert sum(x.accel != y.accel for x, y in zip(a, c)) > 0.95 * len(a)
    # a reset suite repeats itself
    suite = SensorSuite(SensorSpec(), seed=7)
    for _ in range(2):
        suite.reset(TRAJ[0])
        assert [suite.sample(s) for s in TRAJ[:50]] == a[:50]


def test_one_sensors_rate_leaves_the_other_streams_alone():
    a = _replay(SensorSpec(), 7)
    b = _replay(SensorSpec.from_mapping({"mag": {"rate_hz": 50.0}, "gnss": {"rate_hz": 5.0}}), 7)
    assert [x.gyro for x in a] == [x.gyro for x in b] and [x.accel for x in a] == [x.accel for x in b]
    assert [x.pressure_hpa for x in a] == [x.pressure_hpa for x in b]
    assert [x.enc_lengths for x in a] == [x.enc_lengths for x in b]
    assert sum(x.mag is not None for x in b) == 30 and sum(x.gps is not None for x in b) == 3
    # long enough for every sensor to draw several blocks of noise, the magnetometer many more in b
    plant = FakePlant()
    streams = []
    for mapping in ({}, {"mag": {"rate_hz": 1000.0}, "baro": {"rate_hz": 10.0}}):
        plant.time_usec = 0
        suite = SensorSuite(SensorSpec.from_mapping(mapping), seed=7)
        suite.reset(plant)
        streams.append(run(suite, plant, 2500))
    a, b = streams
    assert [x.gyro + x.accel for x in a] == [x.gyro + x.accel for x in b]
    assert [x.gps for x in a] == [x.gps for x in b]


def test_the_noise_block_size_does_not_change_the_readings(monkeypatch):
    import sim_bridge.sensor_models as sm
    spec = SensorSpec.from_mapping({"encoders": {"fold_noise_rad": 1e-3}})
    plant = FakePlant()
    plant.w = [0.1, 0.2, -0.3]
    suite = SensorSuite(spec, seed=3)
    suite.reset(plant)
    blocked = run(suite, plant, 1500)
    monkeypatch.setattr(sm, "_BLOCK", 7)                  # odd sizes, one-sample first blocks
    monkeypatch.setattr(sm, "_BLOCK_SLOW", 3)
    monkeypatch.setattr(sm, "_FIRST", 7)
    plant.time_usec = 0
    suite = SensorSuite(spec, seed=3)
    suite.reset(plant)
    assert run(suite, plant, 1500) == blocked


def test_the_fast_engine_path_reads_what_the_public_properties_give():
    for backend in ("c", "python"):
        plant = Plant(AF, backend=backend)
        plant.reset(position_ned=(0.0, 0.0, -5.0), on_ground=False)
        fast, slow = SensorSuite(SensorSpec(), seed=1), SensorSuite(SensorSpec(), seed=1)
        fast.reset(plant)
        public = PublicOnly(plant)
        slow.reset(public)
        assert fast._engine is not None and slow._engine is None
        for _ in range(30):
            assert fast.sample(plant) == slow.sample(public)
            plant.step([AF.hover_speed] * 4, [0.16, 0.2, 0.2, 0.2], [0.0, 0.2, 0.0, 0.0])


def _values(readings) -> np.ndarray:
    """Every number of every reading, in order (the slow sensors' Nones left out)."""
    out = []
    for r in readings:
        out.extend(r.gyro + r.accel + r.enc_lengths + r.enc_folds)
        if r.mag is not None:
            out.extend(r.mag)
        if r.pressure_hpa is not None:
            out.extend([r.pressure_hpa, r.temperature_c])
        if r.gps is not None:
            out.extend([r.gps.lat_deg * 1e5, r.gps.lon_deg * 1e5, r.gps.alt_m, *r.gps.vel_ned])
    return np.array(out)


def test_noise_scale_zero_is_noise_free_and_three_triples_every_error():
    snaps = _trajectory(300, with_airframe=False)
    unquantised = SensorSpec.from_mapping({"imu": {"gyro_lsb": 0.0, "accel_lsb": 0.0}, "mag": {"lsb": 0.0},
                                           "encoders": {"length_lsb_m": 0.0, "length_noise_m": 1e-4,
                                                        "fold_lsb_rad": 0.0, "fold_noise_rad": 1e-3}})
    ideal = _replay(replace(unquantised, noise_scale=0.0), 5, snaps)
    for r, s in zip(ideal, snaps):                        # K = 0: the truth itself
        assert r.gyro == tuple(s.w) and r.accel == tuple(s.f)
        assert r.enc_lengths == tuple(s.lengths) and r.enc_folds == tuple(s.folds)
        if r.mag is not None:
            assert r.mag == pytest.approx(magnetometer_body(*s.q), abs=1e-15)
        if r.pressure_hpa is not None:
            assert r.pressure_hpa == pressure_hpa(HOME_ALT_M - s.p[2])
        if r.gps is not None:
            past = next(x for x in snaps if x.time_usec >= r.gps.time_usec)
            assert (r.gps.lat_deg, r.gps.lon_deg, r.gps.alt_m) == geodetic(*past.p)
            assert r.gps.vel_ned == tuple(past.v)
    zero = _values(ideal)
    one = _values(_replay(unquantised, 5, snaps)) - zero
    three = _values(_replay(replace(unquantised, noise_scale=3.0), 5, snaps)) - zero
    assert np.count_nonzero(one) == len(one)          # every number has its noise
    assert three == pytest.approx(3.0 * one, rel=1e-6, abs=1e-12)


# ---------------------------------------------------------------- spec overrides
def test_from_mapping_applies_overrides_and_layers_on_a_base():
    af_table = {"gnss": "standard", "noise_scale": 2, "imu": {"gyro_noise_density": 1e-4}}
    spec = SensorSpec.from_mapping(af_table)
    assert spec.gnss == GNSS_PRESETS["standard"] and spec.noise_scale == 2.0
    assert spec.imu.gyro_noise_density == 1e-4 and spec.imu.accel_noise_density == ImuSpec().accel_noise_density
    layered = SensorSpec.from_mapping({"gnss": {"latency_s": 0.15}, "mag": {"noise": 0.002}}, base=spec)
    assert layered.gnss.latency_s == 0.15 and layered.gnss.name == "standard"
    assert layered.mag.noise == (0.002, 0.002, 0.002) and layered.imu.gyro_noise_density == 1e-4
    back = SensorSpec.from_mapping({"gnss": {"preset": "rtk", "satellites": 30}}, base=layered)
    assert back.gnss == replace(GNSS_PRESETS["rtk"], satellites=30)
    assert SensorSpec.from_mapping(None) == SensorSpec() == SensorSpec.from_mapping({})
    assert SensorSpec.from_mapping({"imu": {"imu_position": [0.1, 0, -0.05]}}).imu.imu_position == (0.1, 0.0, -0.05)


@pytest.mark.parametrize("mapping, key", [
    ({"lidar": {}}, "lidar"),
    ({"imu": {"gyro_noise": 1e-4}}, "gyro_noise"),
    ({"gnss": {"preset": "rtk", "latency": 0.1}}, "latency"),
    ({"gnss": "glonass-only"}, "glonass-only"),
    ({"gnss": {"preset": "ppp"}}, "sensors.gnss.preset"),
    ({"noise_scale": -1}, "sensors.noise_scale"),
    ({"noise_scale": "loud"}, "sensors.noise_scale"),
    ({"imu": {"accel_noise_density": float("nan")}}, "sensors.imu.accel_noise_density"),
    ({"imu": {"gyro_range": 0.0}}, "sensors.imu.gyro_range"),
    ({"imu": {"imu_position": [0.1, 0.2]}}, "sensors.imu.imu_position"),
    ({"mag": {"rate_hz": True}}, "sensors.mag.rate_hz"),
    ({"mag": {"noise": [0.1, -0.1, 0.1]}}, "sensors.mag.noise"),
    ({"baro": {"pressure_noise_hpa": -0.01}}, "sensors.baro.pressure_noise_hpa"),
    ({"gnss": {"fix_type": 3.0}}, "sensors.gnss.fix_type"),
    ({"gnss": {"fix_type": 9}}, "sensors.gnss.fix_type"),
    ({"encoders": {"fold_lsb_rad": "12 bit"}}, "sensors.encoders.fold_lsb_rad"),
    ({"imu": 3}, "sensors.imu"),
])
def test_from_mapping_rejects_unknown_keys_and_bad_values_naming_them(mapping, key):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        SensorSpec.from_mapping(mapping)


def test_specs_validate_on_construction_too():
    with pytest.raises(ValueError, match="sensors.baro.rate_hz"):
        BaroSpec(rate_hz=0.0)
    with pytest.raises(ValueError, match="sensors.gnss.latency_s"):
        GnssSpec(latency_s=-0.1)
    with pytest.raises(ValueError, match="sensors.encoders.length_noise_m"):
        EncoderSpec(length_noise_m=-1.0)
    with pytest.raises(ValueError, match="sensors.mag"):
        SensorSpec(mag=ImuSpec())
    with pytest.raises(ValueError, match="dt"):
        SensorSuite(SensorSpec(), seed=0, dt=0.0015).reset(FakePlant())
    assert MagSpec().noise == (3.2e-3, 3.2e-3, 4.1e-3)


# ---------------------------------------------------------------- [sensors] in airframe and scenario files
def test_scenario_and_world_files_carry_a_raw_sensors_table(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('duration_s = 2.0\n[sensors]\ngnss = "standard"\nnoise_scale = 0.5\n'
                    '[sensors.imu]\ngyro_noise_density = 2e-5\n')
    s = load_scenario(path)
    assert s.sensors == {"gnss": "standard", "noise_scale": 0.5, "imu": {"gyro_noise_density": 2e-5}}
    assert load_world(path).sensors == s.sensors
    spec = SensorSpec.from_mapping(s.sensors)
    assert spec.gnss.name == "standard" and spec.imu.gyro_noise_density == 2e-5
    assert load_scenario("pruning-force").sensors == {}
    path.write_text('duration_s = 2.0\nsensors = 3\n')
    with pytest.raises(ScenarioError, match="'sensors' must be a table"):
        load_scenario(path)


def test_airframe_files_carry_a_raw_sensors_table(tmp_path):
    with open(AF.source) as fh:
        text = fh.read()
    path = tmp_path / "af.toml"
    path.write_text(text + '\n[sensors]\ngnss = "standard"\n[sensors.imu]\nimu_position = [0.05, 0.0, -0.02]\n')
    af = load_airframe(path)
    assert af.sensors == {"gnss": "standard", "imu": {"imu_position": [0.05, 0.0, -0.02]}}
    assert SensorSpec.from_mapping(af.sensors).imu.imu_position == (0.05, 0.0, -0.02)
    assert load_airframe("paper").sensors == {}
    path.write_text('sensors = "loud"\n' + text)
    with pytest.raises(AirframeError, match="'sensors' must be a table"):
        load_airframe(path)


def test_a_touchdown_shows_in_the_accelerometer_as_the_velocity_it_stops():
    """The plant stops a landing vehicle within one step; integrating the accelerometer (ideal sensors)
    through the touchdown must still give the true velocity change, or an estimator keeps the descent."""
    plant = Plant(AF, backend="c")
    plant.reset(position_ned=(0.0, 0.0, -0.1), on_ground=False)
    suite = SensorSuite(SensorSpec(noise_scale=0.0), seed=0)
    suite.reset(plant)
    v = np.array(plant.velocity_ned, dtype=float)
    touched = None
    for k in range(400):
        r = suite.sample(plant)
        q = plant.quaternion
        w, x, y, z = q
        rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
        if touched is None and plant.on_ground:
            touched = (k, float(np.linalg.norm(v)))
        v = v + (rot @ np.array(r.accel) + [0.0, 0.0, AF.g]) * plant.dt   # what an IMU integration gives
        plant.step([0.0] * 4, [0.2] * 4, [0.0] * 4)                       # rotors off: it falls
    assert touched is not None and touched[1] > 1.0, "it hit the ground at over 1 m/s"
    assert plant.on_ground and np.linalg.norm(plant.velocity_ned) == 0.0
    # the integrated velocity is back to rest, to within the 16-bit accelerometer steps summed
    assert np.linalg.norm(v) < 0.02, v


# ---------------------------------------------------------------- the C per-tick path against the Python definition
def _bits(value):
    """``value`` (a reading, fix, tuple or number) with every float replaced by its IEEE-754 bytes."""
    if isinstance(value, float):
        return struct.pack("<d", value)
    if isinstance(value, (tuple, list)):
        return tuple(_bits(v) for v in value)
    if isinstance(value, (SensorReadings, GpsFix)):
        return (type(value).__name__,) + tuple(_bits(getattr(value, f.name)) for f in fields(value))
    assert value is None or (isinstance(value, int) and not isinstance(value, bool)), value
    return value


def _flight_commands(k: int, hover: float):
    """A drop from 0.3 m (touchdown), arms moving on the ground, a climb with the arms and folds moving, a landing."""
    if k < 600:
        return [0.3 * hover] * 4, [0.2] * 4, [0.0] * 4
    if k < 1400:
        return [0.0] * 4, [0.15, 0.25, 0.2, 0.17], [0.3, 0.0, -0.2, 0.1]
    if k < 2800:
        return [1.12 * hover] * 4, [0.24, 0.16, 0.22, 0.2], [-0.1, 0.25, 0.0, -0.3]
    return [0.75 * hover] * 4, [0.2, 0.2, 0.18, 0.23], [0.0, 0.0, 0.2, 0.0]


SPEC_VARIANTS = {
    "default-offset": {"imu": {"imu_position": [0.03, -0.01, -0.02]}},
    "unquantised": {"imu": {"gyro_lsb": 0.0, "imu_position": [0.0, 0.02, 0.01]}, "mag": {"lsb": 0.0},
                    "baro": {"pressure_lsb_hpa": 0.01, "temperature_lsb_c": 0.01},
                    "encoders": {"length_lsb_m": 0.0, "fold_noise_rad": 2e-3}, "gnss": "standard"},
    # unquantised with a long lever arm: a rounding difference in the rotational terms reaches the reading
    "lever": {"imu": {"gyro_lsb": 0.0, "accel_lsb": 0.0, "imu_position": [0.25, -0.2, 0.1]}},
    "narrow": {"imu": {"gyro_range": 0.5, "accel_range": 15.0, "accel_lsb": 0.0},
               "mag": {"range": 0.3, "rate_hz": 1000.0}, "baro": {"rate_hz": 1000.0},
               "encoders": {"length_noise_m": 1e-4, "fold_lsb_rad": 0.0}},
}


#: (plant backend, spec variant, noise scale, seed): every variant and scale on the C plant, two on the Python one
C_PATH_CASES = ([("c", v, k, s) for v in sorted(SPEC_VARIANTS) for k, s in ((0.0, 0), (1.0, 1), (3.0, 7))]
                # the Python plant steps at ~0.5 kHz: its two cases (9 s each) run with the slow set
                + [pytest.param("python", "default-offset", 1.0, 2, marks=pytest.mark.slow),
                   pytest.param("python", "unquantised", 0.0, 3, marks=pytest.mark.slow)])


@pytest.mark.skipif(not sm.HAVE_C, reason="sim_bridge._csensors is not built")
@pytest.mark.parametrize("backend, variant, noise_scale, seed", C_PATH_CASES)
def test_the_c_path_gives_the_python_readings_bit_for_bit(backend, variant, noise_scale, seed):
    """One plant, two suites sampling it every tick (the C path and the Python definition), 4000 ticks of a
    flight that lands (the touchdown impulse), moves its arms on the ground and in the air, and lands again."""
    n = 4000 if backend == "c" else 1500
    plant = Plant(AF, backend=backend, seed=seed)
    plant.reset(position_ned=(0.0, 0.0, -0.3), on_ground=False)
    plant.set_wind((1.0, -0.5, 0.0), w20=2.0)
    spec = replace(SensorSpec.from_mapping(SPEC_VARIANTS[variant]), noise_scale=noise_scale)
    fast, slow = SensorSuite(spec, seed=seed, use_c=True), SensorSuite(spec, seed=seed, use_c=False)
    fast.reset(plant)
    slow.reset(plant)
    seen = {"impact": 0, "cog moving": 0, "ground hold": 0, "mag": 0, "baro": 0, "gps": 0}
    for k in range(n):
        a, b = fast.sample(plant), slow.sample(plant)
        assert _bits(a) == _bits(b), (k, a, b)
        seen["impact"] += slow._impact != (0.0, 0.0, 0.0)
        seen["cog moving"] += slow._cog_rate is not None
        seen["ground hold"] += plant.on_ground and not plant.omega_body.any()
        seen["mag"] += b.mag is not None
        seen["baro"] += b.pressure_hpa is not None
        seen["gps"] += b.gps is not None
        if k % 997 == 5:                  # a repeated call at the same time (no new tick) agrees too
            assert _bits(fast.sample(plant)) == _bits(slow.sample(plant))
        plant.step(*_flight_commands(k, AF.hover_speed))
    assert all(seen.values()), seen       # every branch of the per-tick path was flown


@pytest.mark.skipif(not sm.HAVE_C, reason="sim_bridge._csensors is not built")
def test_the_c_path_through_public_properties_and_a_fake_plant():
    """The paths that read no engine views: a plant seen through its properties, and a fake plant with no airframe
    (the CoG from ``plant.mass_properties``) whose CoG and mount give the lever-arm and moving-CoG terms."""
    real = Plant(AF, backend="c", seed=2)
    real.reset(position_ned=(0.0, 0.0, -0.3), on_ground=False)
    spec = SensorSpec.from_mapping({"imu": {"imu_position": [0.01, 0.02, -0.03]}})
    public = PublicOnly(real)
    fast, slow = SensorSuite(spec, seed=4, use_c=True), SensorSuite(spec, seed=4, use_c=False)
    fast.reset(public)
    slow.reset(public)
    for k in range(2000):
        assert _bits(fast.sample(public)) == _bits(slow.sample(public)), k
        real.step(*_flight_commands(k, AF.hover_speed))
    fake = FakePlant()
    fake.w = [0.4, -0.2, 0.3]
    fast, slow = SensorSuite(spec, seed=5, use_c=True), SensorSuite(spec, seed=5, use_c=False)
    fast.reset(fake)
    slow.reset(fake)
    for k in range(1500):
        fake.cog = (0.001 * math.sin(k * 0.01), 0.0, -0.002) if 300 < k < 900 else fake.cog
        fake.lengths = [0.2 + 0.01 * math.sin(k * 0.01)] * 4 if 300 < k < 900 else fake.lengths
        fake.w = [0.4 + 1e-3 * k, -0.2, 0.3]
        fake.on_ground = 1000 < k < 1200
        if k == 1000:
            fake.v = [0.0, 0.0, 2.0]                   # the drop the touchdown at 1001 stops
        assert _bits(fast.sample(fake)) == _bits(slow.sample(fake)), k
        fake.tick()


@pytest.mark.skipif(not sm.HAVE_C, reason="sim_bridge._csensors is not built")
def test_the_c_path_raises_where_the_python_does():
    for use_c in (True, False):
        suite = SensorSuite(SensorSpec(), seed=0, use_c=use_c)
        with pytest.raises(RuntimeError, match="before reset"):
            suite.sample(FakePlant())
        plant = FakePlant()
        suite.reset(plant)
        suite.sample(plant)
        plant.tick()
        plant.w = [math.nan, 0.0, 0.0]                 # math.floor(nan) in the quantiser
        with pytest.raises(ValueError):
            suite.sample(plant)
    suite = SensorSuite(SensorSpec(), seed=0)
    assert suite.use_c                                 # the C path is the default when built
    suite.reset(FakePlant())
    with pytest.raises(RuntimeError, match="use_c=False"):
        suite.sample_python(FakePlant())               # its per-tick state is in the core
