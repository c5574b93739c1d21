"""The flight controller's parameter table and its gain presets.

Every tunable of the controllers is one row here: a name of at most 16
characters (the MAVLink ``param_id`` limit), a default, a closed range, a unit,
a one-line description and the field of the controller state it feeds.  The
MAVLink parameter protocol (firmware_py links), the ``.param`` files of the gcs
and :class:`firmware_py.core.FlightCore` all read this one table.

Presets:

- ``paper``: Table 3 of the paper exactly as printed (the ADRC gains), with
  the fields Table 3 leaves blank filled by the ``tuned`` values.
- ``tuned``: the default.  Table 3 was tuned for the paper's Simulink model;
  on the reconciled airframe (docs/model.md) its attitude NLSEF has a
  closed-loop pole at 0.07 rad/s and its z TD asks for 21 m/s^2, so it is
  retuned by bandwidth parameterisation.  docs/controller.md gives the reason
  for each changed value.
- ``hand``: every row as set by hand, before ``prunefc tune`` (the same seeded
  optimizer, budget, training seeds and objective for ADRC, PID and LQR;
  records in prunefc/studies/).  A study's best trial became the default only
  where it beat its start on the held-out seeds: the PID's did, so the PID rows
  of ``tuned`` are the optimizer's and ``hand`` keeps the old ones; the LQR's and
  the ADRC's did not, so their rows are the same in both (docs/controller.md,
  "Equal tuning").

ADRC channel names: ``X Y Z`` (NED position), ``ROLL PTCH YAW`` (ZYX Euler).
Per-channel fields (``ADRC_<CH>_<F>``): ``TDR`` TD speed factor r, ``TDH``
TD filter factor h0, ``DEL`` ESO fal linear-zone half width delta, ``B01``
``B02`` ``B03`` ESO gains, ``B0`` ESO input gain b, ``NLH`` ``NLC`` ``NLR``
NLSEF precision factor h1, damping c, speed r; ``ADRC_Z_K1``/``ADRC_Z_K2`` the
PD of eq. 35.

Onboard estimator (``EST_*``, ``EKF_*``, ``CF_*``): the rows of ``EST_DEFAULTS``,
fields ``est.<pfc_est_params_t field>`` (docs/estimator.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

MAX_NAME = 16


@dataclass(frozen=True)
class Param:
    """One row of the parameter table."""

    name: str
    default: float
    min: float
    max: float
    unit: str
    description: str
    field: str            # where it goes: "<ch>.<pfc_chan_params_t field>" (C struct), "pid.<key>", "lqr.<key>", "fc.<key>",
    #                       "est.<pfc_est_params_t field>" (the onboard estimator, firmware_py.estimator)
    integer: bool = False

    def valid(self, value: float) -> bool:
        """True when ``value`` is finite, inside [min, max] and integral if required."""
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            return False
        v = float(value)
        if not math.isfinite(v) or v < self.min or v > self.max:
            return False
        return not self.integer or v == round(v)


#: ADRC channel order everywhere (C arrays, ESO state, telemetry): x, y, z, roll, pitch, yaw.
CHANNELS = ("X", "Y", "Z", "ROLL", "PTCH", "YAW")

#: Table 3 as printed, per channel (x/y share a column, phi/theta share one).
#: NLSEF h/c/r are blank for z (it uses the PD of eq. 35), k1/k2 exist only for z.
PAPER_TABLE3: dict[str, dict[str, float]] = {
    "X":    dict(TDR=0.98, TDH=0.001, DEL=0.002, B01=100.0, B02=120.0, B03=400.0, B0=1.4,
                 NLH=1.0, NLC=1.128, NLR=2.11),
    "Y":    dict(TDR=0.98, TDH=0.001, DEL=0.002, B01=100.0, B02=120.0, B03=400.0, B0=1.4,
                 NLH=1.0, NLC=1.128, NLR=2.11),
    "Z":    dict(TDR=21.0, TDH=0.001, DEL=0.004, B01=1000.0, B02=17380.0, B03=133820.0, B0=0.98,
                 K1=45.9, K2=25.0),
    "ROLL": dict(TDR=5.81, TDH=0.001, DEL=0.004, B01=1000.0, B02=17380.0, B03=133820.0, B0=1.84,
                 NLH=1.0, NLC=7.0, NLR=4.0),
    "PTCH": dict(TDR=5.81, TDH=0.001, DEL=0.004, B01=1000.0, B02=17380.0, B03=133820.0, B0=1.84,
                 NLH=1.0, NLC=7.0, NLR=4.0),
    "YAW":  dict(TDR=0.42, TDH=5.1, DEL=0.002, B01=100.0, B02=350.0, B03=710.0, B0=0.98,
                 NLH=1.0, NLC=7.0, NLR=4.0),
}


def _eso_from_bandwidth(wo: float, delta: float) -> dict[str, float]:
    """ESO gains whose *effective* linear gains inside |e| <= delta are (3 wo, 3 wo^2, wo^3).

    Inside the linear zone fal(e, a, d) = e / d^(1-a), so the printed beta02
    (alpha 0.5) and beta03 (alpha 0.25) are multiplied by d^-0.5 and d^-0.75;
    dividing them out here makes the observer's poles all sit at -wo for small
    errors (Gao's bandwidth parameterisation).
    """
    return dict(DEL=delta, B01=3.0 * wo, B02=3.0 * wo**2 * math.sqrt(delta), B03=wo**3 * delta**0.75)


def _nlsef_from_bandwidth(wc: float, c: float, r: float) -> dict[str, float]:
    """NLSEF fhan(e1, c e2, r, h1) parameters whose linear zone is the PD wc^2 e1 + 2 c wc e2.

    In fhan's linear zone u0 = e1 / h1^2 + 2 c e2 / h1, so h1 = 1 / wc places a
    double pole at -wc for c = 1; r is the acceleration the NLSEF may ask for.
    """
    return dict(NLH=1.0 / wc, NLC=c, NLR=r)


# The tuned preset (docs/controller.md, "Presets"): bandwidth parameterisation on the
# reconciled airframe, checked on a discrete linear model of each channel with the
# 30 ms motor lag, then flown in the closed loop:
# - roll/pitch: NLSEF wc = 8 rad/s, ESO wo = 40 rad/s (wo h = 0.04; stable for a
#   plant gain 0.5..1.25 x the model's);
# - x/y: wc = 0.7 rad/s with c = 1.5 (step overshoot < 5 %, < 7 % per axis), ESO wo = 3 rad/s (the
#   attitude loop is their actuator, so they must stay slow).  The attitude loop is only
#   ~2/8 s of lag while it is linear: when the rotors run below hover speed (the
#   wind-4 lift) its authority falls under the NLSEF r of 3 rad/s^2, the fhan
#   bang-bang saturates the rotors and the attitude lags its reference by ~0.5 s.  On
#   the estimate, the GNSS-driven position/velocity corrections push it there, and
#   with wc = 1.25, wo = 4 (the truth's tuning) the x/y loop then had no phase margin
#   left: a growing 1.5-2 s horizontal oscillation in strong wind on 8 of 20 training
#   seeds.  wc = 0.7 keeps the loop's crossover below the saturated attitude lag (no
#   training seed diverges); wo = 3 rather than 2 keeps the ESO's disturbance rejection
#   (a steady 40 N push: 0.70 m at most, against 1.11 m with wo = 2; 0.32 m on the old
#   tuning); c = 1.5 damps the slower loop's per-axis overshoot of the climb (7.9 % at 1.3)
#   (docs/controller.md, "Tuning for the sensors");
# - z: PD wc = 3 rad/s (k1 = 9, k2 = 6), ESO wo = 70 rad/s (thrust acts directly; a
#   fast z ESO follows the gusts, the wind scenarios' eso_corr >= 0.9);
# - yaw: wc = 2 rad/s, r = 0.3 rad/s^2 (km/kf = 9.6 mm of lever: weak authority);
# - roll/pitch TD filter factor h0 = 10 h: with h0 = h the fhan tracking differentiator
#   chatters at the tick rate on a reference that moves (the position loop's attitude
#   reference), a period-2 limit cycle of +-20 rad/s in the rotor commands on the true
#   state and +-250 rad/s on the estimate; 10 h removes it (tick-to-tick rotor command
#   jitter 400 -> 15 rad/s on sensors) at 10 ms of reference smoothing.
TUNED: dict[str, dict[str, float]] = {
    "X": dict(TDR=0.5, TDH=0.001, B0=1.0, **_eso_from_bandwidth(3.0, 0.05), **_nlsef_from_bandwidth(0.7, 1.5, 2.0)),
    "Y": dict(TDR=0.5, TDH=0.001, B0=1.0, **_eso_from_bandwidth(3.0, 0.05), **_nlsef_from_bandwidth(0.7, 1.5, 2.0)),
    "Z": dict(TDR=1.5, TDH=0.001, B0=1.0, **_eso_from_bandwidth(70.0, 0.05), K1=3.0**2, K2=2 * 3.0,
              **_nlsef_from_bandwidth(3.0, 1.0, 5.0)),
    "ROLL": dict(TDR=100.0, TDH=0.01, B0=1.0, **_eso_from_bandwidth(40.0, 0.02), **_nlsef_from_bandwidth(8.0, 1.0, 3.0)),
    "PTCH": dict(TDR=100.0, TDH=0.01, B0=1.0, **_eso_from_bandwidth(40.0, 0.02), **_nlsef_from_bandwidth(8.0, 1.0, 3.0)),
    "YAW": dict(TDR=2.0, TDH=0.001, B0=1.0, **_eso_from_bandwidth(15.0, 0.02), **_nlsef_from_bandwidth(2.0, 1.0, 0.3)),
}

_ADRC_FIELDS: dict[str, tuple[float, float, str, str]] = {
    # field: (min, max, unit template, description)
    "TDR": (1e-3, 1e4, "{a}/s^2", "TD speed factor r (reference acceleration limit)"),
    "TDH": (1e-4, 10.0, "s", "TD filter factor h0 of fhan"),
    "DEL": (1e-5, 10.0, "{u}", "ESO fal linear-zone half width delta"),
    "B01": (0.0, 1e5, "1/s", "ESO gain beta01 (on e)"),
    "B02": (0.0, 1e7, "1/s^2", "ESO gain beta02 (on fal(e, 0.5))"),
    "B03": (0.0, 1e9, "1/s^3", "ESO gain beta03 (on fal(e, 0.25))"),
    "B0": (0.05, 20.0, "-", "ESO input gain b (virtual accel -> accel)"),
    "NLH": (1e-3, 100.0, "s", "NLSEF precision factor h1 of fhan"),
    "NLC": (0.0, 100.0, "-", "NLSEF damping c on e2"),
    "NLR": (1e-3, 1e4, "{a}/s^2", "NLSEF speed factor r (accel limit)"),
    "K1": (0.0, 1e4, "1/s^2", "z NLSEF proportional gain k1 (eq. 35)"),
    "K2": (0.0, 1e3, "1/s", "z NLSEF derivative gain k2 (eq. 35)"),
}


#: table channel -> cext channel name, table field -> pfc_chan_params_t field (cext/_kernels.pyx PARAM_NAMES)
KERNEL_CHANNEL = {"X": "x", "Y": "y", "Z": "z", "ROLL": "roll", "PTCH": "pitch", "YAW": "yaw"}
KERNEL_FIELD = {"TDR": "td_r", "TDH": "td_h", "DEL": "delta", "B01": "beta01", "B02": "beta02", "B03": "beta03",
                "B0": "b", "NLH": "nl_h", "NLC": "nl_c", "NLR": "nl_r", "K1": "k1", "K2": "k2"}


def _adrc_rows() -> list[Param]:
    rows = []
    for ch in CHANNELS:
        angular = ch in ("ROLL", "PTCH", "YAW")
        unit, accel = ("rad", "rad") if angular else ("m", "m")
        for f, (lo, hi, ut, desc) in _ADRC_FIELDS.items():
            if f in ("K1", "K2") and ch != "Z":
                continue
            rows.append(Param(f"ADRC_{ch}_{f}", TUNED[ch][f], lo, hi, ut.format(a=accel, u=unit),
                              f"{ch.lower()}: {desc}", f"{KERNEL_CHANNEL[ch]}.{KERNEL_FIELD[f]}"))
    return rows


#: PID baseline (firmware_py.pid): cascaded position P -> velocity PI(D) -> attitude P -> rate PID.
#: The eight gains of the tuning space (lab/tune.py) are `prunefc tune --controller pid`'s best trial
#: (prunefc/studies/tuned-pid.json, docs/controller.md "Equal tuning"); their hand values are HAND_PID.
PID_DEFAULTS: dict[str, tuple[float, float, float, str, str]] = {
    # name: (default, min, max, unit, description)
    "PID_XY_P": (0.3978646231257773, 0.0, 20.0, "1/s", "horizontal position P -> velocity setpoint"),
    "PID_Z_P": (2.4469339445606906, 0.0, 20.0, "1/s", "vertical position P -> velocity setpoint"),
    "PID_VXY_P": (2.281468701322465, 0.0, 50.0, "1/s", "horizontal velocity P -> acceleration"),
    "PID_VXY_I": (0.4864264572209154, 0.0, 50.0, "1/s^2", "horizontal velocity I"),
    "PID_VZ_P": (10.032331449945936, 0.0, 50.0, "1/s", "vertical velocity P -> acceleration"),
    "PID_VZ_I": (8.569305246854817, 0.0, 50.0, "1/s^2", "vertical velocity I"),
    "PID_VEL_MAX": (3.0, 0.1, 20.0, "m/s", "velocity setpoint limit"),
    "PID_ACC_IMAX": (6.0, 0.0, 20.0, "m/s^2", "velocity integral limit (anti-windup clamp)"),
    "PID_ATT_P": (2.171891763417877, 0.0, 50.0, "1/s", "roll/pitch angle P -> rate setpoint"),
    "PID_YAW_P": (1.0, 0.0, 50.0, "1/s", "yaw angle P -> rate setpoint"),
    "PID_RATE_P": (11.15222546528168, 0.0, 200.0, "1/s", "roll/pitch rate P -> angular acceleration"),
    "PID_RATE_I": (8.0, 0.0, 200.0, "1/s^2", "roll/pitch rate I"),
    "PID_RATE_D": (0.0, 0.0, 10.0, "-", "roll/pitch rate D"),
    "PID_YRATE_P": (2.0, 0.0, 200.0, "1/s", "yaw rate P -> angular acceleration"),
    "PID_YRATE_I": (0.5, 0.0, 200.0, "1/s^2", "yaw rate I"),
    "PID_RATE_MAX": (1.0, 0.05, 10.0, "rad/s", "roll/pitch/yaw rate setpoint limit"),
    "PID_AACC_IMAX": (2.0, 0.0, 20.0, "rad/s^2", "rate integral limit (anti-windup clamp)"),
}

#: The PID gains as set by hand (bandwidth separation 1 : 2 : 4 : 16 rad/s), before the tuning.
HAND_PID: dict[str, float] = {"PID_XY_P": 1.0, "PID_Z_P": 1.5, "PID_VXY_P": 2.0, "PID_VXY_I": 0.6, "PID_VZ_P": 4.0,
                              "PID_VZ_I": 3.0, "PID_ATT_P": 4.0, "PID_RATE_P": 16.0}

#: LQR baseline (firmware_py.lqr): diagonal weights of a 12-state hover LQR.
LQR_DEFAULTS: dict[str, tuple[float, float, float, str, str]] = {
    "LQR_Q_XY": (100.0, 0.0, 1e6, "1/m^2", "state weight on x, y"),
    "LQR_Q_Z": (4.0, 0.0, 1e6, "1/m^2", "state weight on z"),
    "LQR_Q_VXY": (1.0, 0.0, 1e6, "s^2/m^2", "state weight on vx, vy"),
    "LQR_Q_VZ": (1.0, 0.0, 1e6, "s^2/m^2", "state weight on vz"),
    "LQR_Q_ATT": (50.0, 0.0, 1e6, "1/rad^2", "state weight on roll, pitch"),
    "LQR_Q_YAW": (10.0, 0.0, 1e6, "1/rad^2", "state weight on yaw"),
    "LQR_Q_RATE": (5.0, 0.0, 1e6, "s^2/rad^2", "state weight on p, q"),
    "LQR_Q_YRATE": (5.0, 0.0, 1e6, "s^2/rad^2", "state weight on r"),
    "LQR_R_T": (1e-4, 1e-9, 1e3, "1/N^2", "input weight on thrust deviation"),
    "LQR_R_M": (1e-2, 1e-9, 1e3, "1/(N m)^2", "input weight on roll/pitch moments"),
    "LQR_R_MZ": (1e-1, 1e-9, 1e3, "1/(N m)^2", "input weight on yaw moment"),
    "LQR_T_I": (2.0, 0.0, 100.0, "s", "integral time of the position integrals (LQI); 0: the plain 12-state LQR"),
}

#: Flight-core settings shared by every controller.
FC_DEFAULTS: dict[str, tuple[float, float, float, str, str, bool]] = {
    "FC_CONTROLLER": (0, 0, 2, "-", "controller: 0 ADRC, 1 PID, 2 LQR", True),
    "FC_KERNELS": (0, 0, 1, "-", "ADRC kernels: 0 float32, 1 fixed point", True),
    "FC_TILT_MAX": (0.5236, 0.05, 1.2, "rad", "tilt limit on roll/pitch references", False),
    "FC_MASS_SCALE": (1.0, 0.5, 2.0, "-", "model mass / airframe mass (robustness tests)", False),
    "FC_INERT_SCALE": (1.0, 0.5, 2.0, "-", "model inertia / airframe inertia", False),
}


# ------------------------------------------------------------------ onboard state estimator
#: The estimator (cext/include/pfc_est.h, docs/estimator.md): field "est.<pfc_est_params_t field>".
#: Defaults are the sensor classes of docs/estimator.md ("Defaults"): an ICM-42688-P class IMU
#: (2.8 mdps/sqrt(Hz), 70 ug/sqrt(Hz)), an RTK GNSS (1.5 cm + the 0.3 cm lat/lon quantisation,
#: 2 cm/s, 0.08 s late), an MS5611 class baro (0.1 m), a magnetometer at home's field
#: (sim_bridge.sensors.MAG_NED_GAUSS).  The C defaults (pfc_est_params_default) are the same
#: numbers, a test holds them together.
EST_DEFAULTS: dict[str, tuple[float, float, float, str, str, str, bool]] = {
    # name: (default, min, max, unit, description, C field, integer)
    "EST_TYPE": (0, 0, 1, "-", "estimator: 0 error-state EKF, 1 complementary filter", "type", True),
    "EST_GRAVITY": (0.0, 0.0, 10.5, "m/s^2", "gravity the accelerometer reads at rest (0: the airframe's)", "g",
                    False),
    "EKF_MAG_N": (0.216, -2.0, 2.0, "gauss", "earth magnetic field at home, north", "mag_n", False),
    "EKF_MAG_E": (0.0, -2.0, 2.0, "gauss", "earth magnetic field at home, east", "mag_e", False),
    "EKF_MAG_D": (0.424, -2.0, 2.0, "gauss", "earth magnetic field at home, down", "mag_d", False),
    "EKF_GYR_NOISE": (4.9e-5, 1e-7, 0.1, "rad/s/rtHz", "gyro white-noise density", "gyr_noise", False),
    "EKF_ACC_NOISE": (6.9e-4, 1e-6, 1.0, "m/s^2/rtHz", "accelerometer white-noise density", "acc_noise", False),
    "EKF_GYR_B_NOISE": (4.0e-5, 0.0, 0.01, "rad/s^2/rtHz", "gyro bias random walk", "gyr_b_noise", False),
    "EKF_ACC_B_NOISE": (6.0e-3, 0.0, 1.0, "m/s^3/rtHz", "accelerometer bias random walk", "acc_b_noise", False),
    "EKF_GPS_DELAY": (0.08, 0.0, 0.3, "s", "GPS measurement age (the state it describes is this old)", "gps_delay",
                      False),
    "EKF_GPS_P_NOISE": (0.016, 0.001, 10.0, "m", "GPS position 1-sigma floor (under the receiver's eph/epv)",
                        "gps_p_noise", False),
    "EKF_GPS_V_NOISE": (0.02, 0.001, 5.0, "m/s", "GPS velocity 1-sigma", "gps_v_noise", False),
    "EKF_BARO_NOISE": (0.1, 0.001, 10.0, "m", "barometric height 1-sigma", "baro_noise", False),
    "EKF_MAG_NOISE": (0.005, 1e-4, 1.0, "gauss", "magnetometer 1-sigma per axis (heading fusion)", "mag_noise",
                      False),
    "EKF_GPS_P_GATE": (5.0, 1.0, 100.0, "SD", "GPS position innovation gate", "gps_p_gate", False),
    "EKF_GPS_V_GATE": (5.0, 1.0, 100.0, "SD", "GPS velocity innovation gate", "gps_v_gate", False),
    "EKF_BARO_GATE": (5.0, 1.0, 100.0, "SD", "baro height innovation gate", "baro_gate", False),
    "EKF_MAG_GATE": (3.0, 1.0, 100.0, "SD", "heading innovation gate", "mag_gate", False),
    "EKF_GPS_TOUT": (2.0, 0.0, 60.0, "s", "GPS position rejected this long -> DIVERGED (0 off)", "gps_tout", False),
    "EKF_AID_TOUT": (1.0, 0.05, 60.0, "s", "an aiding source counts as active this long after a fusion",
                     "aid_tout", False),
    "EKF_BARO_TAU": (5.0, 0.0, 1000.0, "s", "baro offset tracking time constant (0 frozen)", "baro_tau", False),
    "EKF_BARO_FUSE": (0, 0, 1, "-", "baro: 0 fused while the GPS height is stale, 1 always", "baro_fuse", True),
    "EKF_PRED_DIV": (4, 1, 16, "-", "covariance prediction every this many IMU ticks", "pred_div", True),
    "EKF_INIT_POS": (0.03, 0.001, 100.0, "m", "initial position 1-sigma (at the origin)", "init_pos", False),
    "EKF_INIT_VEL": (0.05, 0.001, 100.0, "m/s", "initial velocity 1-sigma (at rest)", "init_vel", False),
    "EKF_INIT_TILT": (0.003, 1e-4, 1.0, "rad", "initial roll/pitch 1-sigma besides the accel bias (first accel)",
                      "init_tilt", False),
    "EKF_INIT_YAW": (0.05, 1e-4, 3.2, "rad", "initial yaw 1-sigma (from the first mag)", "init_yaw", False),
    "EKF_INIT_GB": (0.0087, 1e-5, 0.5, "rad/s", "initial gyro bias 1-sigma (and its variance cap)", "init_gb", False),
    "EKF_INIT_AB": (0.05, 1e-4, 5.0, "m/s^2", "initial accel bias 1-sigma (and its variance cap)", "init_ab", False),
    "EKF_GB_LIM": (0.3, 0.01, 2.0, "rad/s", "gyro bias estimate limit", "gb_lim", False),
    "EKF_AB_LIM": (2.0, 0.1, 10.0, "m/s^2", "accel bias estimate limit", "ab_lim", False),
    "EKF_TAU_OUT": (0.25, 0.0, 5.0, "s", "output predictor: corrections reach the flown state over this (0: at once)",
                    "out_tau", False),
    "EKF_GPSYAW_USE": (1, 0, 1, "-", "GNSS heading (dual antenna): 1 fused when present, replacing the mag's; 0 ignored",
                       "gps_yaw_use", True),
    "EKF_GPSYAW_NOISE": (0.014, 1e-4, 1.0, "rad", "GNSS heading 1-sigma", "gps_yaw_noise", False),
    "EKF_GPSYAW_GATE": (5.0, 1.0, 100.0, "SD", "GNSS heading innovation gate", "gps_yaw_gate", False),
    "CF_ATT_P": (1.0, 0.0, 20.0, "rad/s", "complementary filter: tilt gain (Mahony kP)", "cf_att_p", False),
    "CF_ATT_I": (0.2, 0.0, 10.0, "rad/s^2", "complementary filter: gyro bias integral gain (kI)", "cf_att_i", False),
    "CF_HDG_P": (1.5, 0.0, 20.0, "rad/s", "complementary filter: heading gain", "cf_hdg_p", False),
    "CF_POS_W": (1.5, 0.05, 20.0, "rad/s", "complementary filter: GPS position/velocity loop bandwidth", "cf_pos_w",
                 False),
    "CF_BARO_W": (0.1, 0.0, 10.0, "rad/s", "complementary filter: baro height loop bandwidth", "cf_baro_w", False),
}


def _table() -> dict[str, Param]:
    rows = _adrc_rows()
    for group, prefix in ((PID_DEFAULTS, "pid"), (LQR_DEFAULTS, "lqr")):
        for name, (d, lo, hi, unit, desc) in group.items():
            rows.append(Param(name, d, lo, hi, unit, desc, f"{prefix}.{name[len(prefix) + 1:].lower()}"))
    for name, (d, lo, hi, unit, desc, integer) in FC_DEFAULTS.items():
        rows.append(Param(name, float(d), float(lo), float(hi), unit, desc, f"fc.{name[3:].lower()}", integer))
    for name, (d, lo, hi, unit, desc, cfield, integer) in EST_DEFAULTS.items():
        rows.append(Param(name, float(d), float(lo), float(hi), unit, desc, f"est.{cfield}", integer))
    table = {p.name: p for p in rows}
    for p in rows:
        assert len(p.name) <= MAX_NAME, p.name
        assert p.min <= p.default <= p.max, p.name
    return table


#: name -> Param, in a stable order (ADRC channel by channel, then PID, LQR, FC, the estimator).
PARAMS: dict[str, Param] = _table()

#: The ``hand`` preset: every row as it was set by hand before ``prunefc tune`` derived the defaults
#: (prunefc/studies/, docs/controller.md "Equal tuning"), kept to compare with.  Only the rows whose
#: hand value differs from the table default are listed; every other row's hand value is its default.
HAND: dict[str, float] = {**HAND_PID}

PRESETS = ("tuned", "paper", "hand")


def preset(name: str = "tuned") -> dict[str, float]:
    """Every parameter's value under preset ``name`` (``tuned`` is the table default).

    ``paper`` overrides the ADRC rows with Table 3 as printed and keeps the
    tuned value where Table 3 is blank (z has no NLSEF h/c/r, the other
    channels have no k1/k2).  ``hand`` is the hand-set table the optimizer started
    from (:data:`HAND` over the defaults).
    """
    if name not in PRESETS:
        raise ValueError(f"unknown preset '{name}' (known: {', '.join(PRESETS)})")
    values = {p.name: p.default for p in PARAMS.values()}
    if name == "paper":
        for ch, row in PAPER_TABLE3.items():
            for f, v in row.items():
                values[f"ADRC_{ch}_{f}"] = float(v)
    elif name == "hand":
        values.update(HAND)
    return values


def validate(name: str, value: float) -> tuple[bool, str]:
    """Check a parameter assignment: (ok, reason)."""
    p = PARAMS.get(name)
    if p is None:
        return False, f"unknown parameter '{name}'"
    if not p.valid(value):
        return False, f"{name}={value!r} outside [{p.min:g}, {p.max:g}]" + (" or not an integer" if p.integer else "")
    return True, ""
