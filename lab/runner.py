"""Run a :class:`~prunefc.scenario.Scenario` and score it.

Two transports give the same :class:`RunResult`:

- ``inprocess``: :func:`lab.loop.run` (FlightCore + Plant in one process,
  through :mod:`prunefc.hilcodec`, no sockets);
- ``mavlink``: the real firmware and sim processes in lockstep, the gcs
  library issuing the scenario's setpoints and deform commands over MAVLink
  (:mod:`lab.runner_mavlink`, when the processes and the sim's
  hold-at-event mechanism are available).

A scenario that flies a **mission** (its ``mission`` key) runs only through
MAVLink: the modes and the mission logic live in the firmware process and the
in-process loop has none, so ``inprocess`` refuses it
(:class:`MissionScenarioError`) rather than fly something else.

Either way the metrics are computed here, from the recorded trajectory
(telemetry plus the plant's ground truth), by the pure functions of
:mod:`lab.metrics`.  How each metric is defined for a scenario is written
next to its computation below and in docs/results.md.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from prunefc.airframe import Airframe, load_airframe
from prunefc.conventions import SETPOINT_POSITION
from prunefc.scenario import Scenario, ScenarioError, load_scenario
from prunefc.wallclock import SYSTEM, WallClock

from . import metrics as M
from .schedule import hover_thrust, loop_schedule
from .sensing import STATE_SOURCES, SensingOptions  # noqa: F401 - hover_thrust: still runner's public name
from .transport import TransportUnavailable

CONTROLLERS = ("adrc", "pid", "lqr")
KERNELS = ("float32", "fixed")
#: kernels names of the processor in the loop: the cross-built image in the emulated MCU
MCU_PREFIX = "mcu:"
TRANSPORTS = ("inprocess", "mavlink")

#: tolerance of the pruning-force recovery: pitch back within this of its reference
PITCH_RECOVERY_TOL_DEG = 0.5
#: settling band, fraction of the step size (the usual 2 % criterion)
SETTLING_BAND = 0.02
#: smallest std of the true z disturbance (m/s^2) for which an ESO correlation is meaningful
ESO_MIN_STD = 0.01
#: length of the quiet window before an event whose mean attitude is the "undisturbed" attitude
PRE_EVENT_WINDOW_S = 1.0


class MissionScenarioError(ValueError):
    """A mission scenario asked of a transport that cannot fly it (the in-process loop has no vehicle logic)."""


def check_transport(scn: Scenario, transport: str) -> None:
    """:class:`MissionScenarioError` when ``scn`` flies a mission and ``transport`` is not ``mavlink``;
    :class:`~prunefc.scenario.ScenarioError` when its mission file cannot be read."""
    if not scn.is_mission:
        return
    if transport != "mavlink":
        raise MissionScenarioError(
            f"scenario {scn.name} flies a mission ({Path(scn.mission).name}): the firmware's modes and mission "
            f"logic run only in the firmware process, so it runs only through MAVLink (transport 'mavlink', "
            f"not {transport!r})")
    # a malformed mission file is the scenario's error, said before any process starts
    from gcs.plan import read_mission
    from gcs.waypoints import WaypointFileError
    try:
        read_mission(scn.mission)
    except WaypointFileError as exc:
        raise ScenarioError(f"{scn.source}: its mission cannot be read: {exc}") from None


@dataclass
class RunResult:
    """One scenario run: identification, run statistics, metrics and the recorded trajectory."""

    scenario: str
    controller: str
    kernels: str
    transport: str
    sim_time_s: float
    wall_time_s: float
    ticks: int
    deadline_misses: int
    metrics: dict[str, float | None]
    trajectory: Any = field(default=None, repr=False)     # lab.loop.Trajectory
    quick: bool = False
    notes: list[str] = field(default_factory=list)
    state_source: str = "estimated"
    #: a mission scenario's item-by-item record (lab.runner_mavlink.mission_record); None otherwise
    mission: dict | None = None

    def to_json(self, extra: bool = False) -> dict[str, Any]:
        """The JSON record of ``prunefc scenario --json``: exactly the documented keys (docs/results.md; non-finite numbers
        become null); ``extra`` adds ``quick`` and ``notes`` (reproduce's results.json)."""
        doc = {
            "scenario": self.scenario, "controller": self.controller, "kernels": self.kernels,
            "transport": self.transport, "state_source": self.state_source, "sim_time_s": round(self.sim_time_s, 6),
            "wall_time_s": round(self.wall_time_s, 4), "ticks": int(self.ticks),
            "deadline_misses": int(self.deadline_misses),
            "metrics": {k: _finite_or_none(v) for k, v in self.metrics.items()},
        }
        if self.mission is not None:
            doc["mission"] = self.mission
        if extra:
            doc.update(quick=self.quick, notes=list(self.notes))
        return doc


def _finite_or_none(v):
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


# ---------------------------------------------------------------- scenario -> loop schedule
# hover_thrust and loop_schedule live in lab.schedule (the MAVLink transport flies the same
# schedule without importing this module); they stay importable from here.

def kernel_choices() -> list[str]:
    """Every kernels name a run accepts: the host builds and ``mcu:TARGET`` for each bundled profile."""
    from .mcu.targets import target_names
    return list(KERNELS) + [MCU_PREFIX + t for t in target_names()]


def check_kernels(kernels: str) -> None:
    """ValueError unless ``kernels`` is a host build or ``mcu:`` a bundled target profile."""
    if kernels not in KERNELS and kernels not in kernel_choices():
        raise ValueError(f"kernels must be one of {kernel_choices()}, got {kernels!r}")


def mcu_metrics(traj) -> dict[str, float | None]:
    """The processor-in-the-loop figures of a run flown with ``mcu:TARGET`` kernels (empty otherwise):
    the worst, 99th-percentile and mean cycles per tick (estimator + controller) on the target's
    clock, and the largest share of the control period one tick used."""
    cycles = getattr(traj, "mcu_cycles", None)
    if cycles is None or len(cycles) == 0:
        # through MAVLink: the worst tick of the firmware's reports (no per-tick record crosses the link)
        worst = getattr(traj, "mcu_cycles_max_reported", None)
        if worst is None:
            return {}
        return {"mcu_cycles_per_tick_max": float(worst), "mcu_load_max": float(worst) / float(traj.mcu_budget_cycles)}
    from .mcu.pil import tick_stats      # loaded already: the run flew on it
    s = tick_stats(cycles, traj.mcu_budget_cycles)
    return {"mcu_cycles_per_tick_max": float(s["cycles_max"]), "mcu_cycles_per_tick_p99": s["cycles_p99"],
            "mcu_cycles_per_tick_mean": s["cycles_mean"], "mcu_load_max": s["load_max"]}


def mcu_deadline_misses(traj) -> int:
    """Ticks whose cycles exceed the target's control period (0 without the processor in the loop)."""
    cycles = getattr(traj, "mcu_cycles", None)
    if cycles is None:
        return 0
    from .mcu.pil import tick_stats
    return tick_stats(cycles, traj.mcu_budget_cycles)["deadline_misses"]


def duration_of(scn: Scenario, quick: bool) -> float:
    """Run length: the scenario's ``quick_duration_s`` under ``--quick``, else ``duration_s``."""
    return scn.quick_duration_s if quick else scn.duration_s


# ---------------------------------------------------------------- running
def run_scenario(scenario: Scenario | str, controller: str | None = None, kernels: str = "float32",
                 transport: str = "inprocess", quick: bool = False, airframe: Airframe | None = None,
                 params=None, state_source: str | None = None, sensor_noise_scale: float | None = None,
                 plant_airframe: Airframe | None = None, **transport_options) -> RunResult:
    """Run ``scenario`` (object, name or file) and return its :class:`RunResult` with metrics.

    ``controller`` defaults to the scenario's own; ``kernels`` is ``float32`` or
    ``fixed`` (ADRC only: the baselines run in float), or ``mcu:TARGET``: the
    estimator and the ADRC tick run in the emulated microcontroller (docs/pil.md)
    and the metrics gain ``mcu_cycles_per_tick_*`` (in process).  ``state_source``
    (``estimated``: the onboard estimator on the sensor models, or ``truth``)
    defaults to the scenario's own, else ``estimated``; ``sensor_noise_scale``
    multiplies every sensor noise (default the scenario's, else 1).
    ``plant_airframe`` (in process only) flies a plant of another airframe than
    the one the controller is built for: mass and inertia errors.

    In process, the run is the MAVLink run's bit-identical twin
    (:func:`lab.runner_mavlink.inprocess_equivalent`): the same metrics either way.
    """
    scn = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    controller = controller or scn.controller
    if controller not in CONTROLLERS:
        raise ValueError(f"controller must be one of {CONTROLLERS}, got {controller!r}")
    check_kernels(kernels)
    if transport not in TRANSPORTS:
        raise ValueError(f"transport must be one of {TRANSPORTS}, got {transport!r}")
    check_transport(scn, transport)
    state_source = state_source or getattr(scn, "state_source", None) or "estimated"
    if state_source not in STATE_SOURCES:
        raise ValueError(f"state_source must be one of {STATE_SOURCES}, got {state_source!r}")
    if sensor_noise_scale is not None and not (sensor_noise_scale >= 0 and math.isfinite(sensor_noise_scale)):
        raise ValueError(f"sensor noise scale must be a finite number >= 0, got {sensor_noise_scale}")
    sensing = SensingOptions(state_source, sensor_noise_scale)
    af = airframe or load_airframe(scn.airframe)
    duration = duration_of(scn, quick)
    if transport == "inprocess":
        traj, wall, misses, notes = _run_inprocess(scn, af, controller, kernels, duration, params, sensing,
                                                   plant_airframe)
    else:
        if plant_airframe is not None:
            raise ValueError("plant_airframe (a model error) is in process only: the sim process flies its airframe")
        try:
            from . import runner_mavlink
        except ImportError as exc:
            raise TransportUnavailable(f"lab.runner_mavlink cannot be imported: {exc}") from exc
        traj, wall, misses, notes = runner_mavlink.run(scn, af, controller, kernels, duration,
                                                       params=params, sensing=sensing, **transport_options)
        if "recover_from_t" in scn.metrics:
            _attitude_reference_from_twin(scn, af, controller, kernels, duration, params, traj, notes, sensing)
    # in process, the metrics are computed on what the MAVLink link would have carried of the run (float32
    # state, telemetry samples every 10 ms), so that both transports give the same metrics to the bit;
    # the result keeps the full-precision trajectory for plots
    scored = traj
    extra: dict[str, float | None] = {}
    if transport == "inprocess":
        from .runner_mavlink import as_carried
        scored = as_carried(traj)
    elif scn.is_mission:
        extra = runner_mavlink.mission_metrics(traj)
    result = RunResult(scenario=scn.name, controller=controller, kernels=kernels, transport=transport,
                       sim_time_s=float(len(traj.time)) * 0.001, wall_time_s=wall, ticks=len(traj.time),
                       deadline_misses=misses,
                       metrics=compute_metrics(scn, scored, af) | mcu_metrics(traj) | extra,
                       trajectory=traj,
                       quick=quick, notes=notes, state_source=state_source,
                       mission=getattr(traj, "mission", None))
    return result


def _attitude_reference_from_twin(scn, af, controller, kernels, duration, params, traj, notes, sensing) -> None:
    """The position loop's attitude reference is not on the MAVLink wire; take it from the in-process
    run of the same schedule, *if* that run is the same trajectory (plant positions equal as float32
    and rotor commands equal), so ``pitch_recovery_s`` is measured on the MAVLink trajectory itself."""
    from . import runner_mavlink
    twin = runner_mavlink.inprocess_equivalent(scn, af, controller, kernels, duration, params, sensing)
    if np.array_equal(traj.position, twin.position.astype(np.float32)) and \
            np.array_equal(traj.rotor_cmd, twin.rotor_cmd):
        traj.att_ref = twin.att_ref
        notes.append("attitude reference taken from the bit-identical in-process twin of this run")
    else:
        notes.append("in-process twin differs from this MAVLink run: pitch_recovery_s not measured")


def _run_inprocess(scn: Scenario, af: Airframe, controller: str, kernels: str, duration: float, params,
                   sensing: "SensingOptions", plant_airframe: Airframe | None = None, wall: WallClock = SYSTEM):
    # the MAVLink run's bit-identical twin (disarmed tick 0, commands from 1 ms, setpoints through float32),
    # so that a scenario's metrics do not depend on the transport that flew it
    from . import runner_mavlink
    options = {}
    if plant_airframe is not None:
        from sim_bridge.plant import Plant
        options["plant"] = Plant(plant_airframe, dt=0.001, seed=scn.seed)
    t0 = wall.perf_counter()
    traj = runner_mavlink.inprocess_equivalent(scn, af, controller, kernels, duration, params, sensing, **options)
    elapsed = wall.perf_counter() - t0
    refused = [f"t={t:g} s {kind} {args} refused: {res}" for t, kind, args, res in traj.events
               if res is False or (isinstance(res, tuple) and res and res[0] is False)]
    # in process there is no scheduler and no wall-clock deadline: only a tick in the emulated MCU
    # whose cycles exceed the target's period misses its deadline
    return traj, elapsed, mcu_deadline_misses(traj), refused


# ---------------------------------------------------------------- metrics
def _angle_diff(a: np.ndarray, b) -> np.ndarray:
    """a - b wrapped to (-pi, pi] (yaw crosses +-180 deg)."""
    return (np.asarray(a) - np.asarray(b) + math.pi) % (2.0 * math.pi) - math.pi


def true_disturbance_accel(traj, af: Airframe) -> np.ndarray:
    """The plant's true external force per unit mass, NED m/s^2, (N, 3).

    This is the quantity the translational ESO channels estimate in their own
    units (z3 is an acceleration: the plant is x'' = f + b u with u the virtual
    acceleration): rotor-wind extra lift, aerodynamic drag and contact forces,
    divided by the vehicle's (constant) mass.  Model errors the ESO also
    absorbs (e.g. thrust lag) are not in it, which is why the comparison is a
    correlation and not a difference.
    """
    return np.asarray(traj.dist_force) / af.total_mass


def compute_metrics(scn: Scenario, traj, af: Airframe) -> dict[str, float | None]:
    """Every metric of :data:`prunefc.scenario.METRICS` that is defined for this scenario (None if not).

    Definitions (t_e = ``[metrics] event_t``):

    - ``pos_err_final_m``: distance of the last sample from the last position setpoint.
    - ``pos_dev_max_m``: largest distance from the position setpoint at or after
      t_e; only for a hold (the setpoint was set before t_e and does not
      change from t_e on; for a step commanded at t_e it would be the step).
    - ``z_rmse_m``: RMS altitude error against the z setpoint from ``settle_t``
      on (or from t_e on for a hold).
    - ``att_dev_max_deg``: in position mode, the largest change of roll, pitch
      or yaw at or after t_e from the mean attitude over the second before t_e
      (the undisturbed hover attitude, tilted into a steady wind); for a climb
      from rest (t_e = 0) that is the largest tilt.  In attitude mode, the
      largest tracking error against the commanded attitude over the last
      second of each step.
    - ``overshoot_pct`` / ``settling_time_s`` (2 % band): the position step
      from the initial position to the target, or the attitude steps
      (worst axis, window from each step to ``step_end_t``), timed from the
      step's own event.
    - ``eso_corr``: Pearson correlation of the z-channel ESO estimate z3 with
      :func:`true_disturbance_accel` (z), from t_e on; ADRC only, and only
      where the true disturbance varies (std > 0.01 m/s^2).
    - ``pitch_recovery_s``: time after ``recover_from_t`` from which pitch stays
      within 0.5 deg of the inner loop's pitch reference to the end.
    - ``est_pos_rmse_m``, ``est_vel_rmse_mps``, ``est_att_rmse_deg``: RMS over
      the run of the distance between the state the controller flew on (the
      onboard estimate) and the truth: position, velocity, and the largest of
      the roll, pitch, yaw differences per sample; only on the estimated state
      source (over MAVLink: at the ticks the firmware's telemetry sampled).
    - ``rotor_jitter_rad_s``: RMS tick-to-tick change of the four rotor speed
      commands from t_e on (what sensor noise costs the motors).
    - ``rotor_sat_frac``: fraction of the rotor commands from t_e on at the
      airframe's speed limits (an allocation out of authority).
    """
    t = traj.time
    mcfg = scn.metrics
    t_e = float(mcfg.get("event_t", 0.0))
    out: dict[str, float | None] = {k: None for k in
                                    ("pos_err_final_m", "pos_dev_max_m", "z_rmse_m", "att_dev_max_deg",
                                     "overshoot_pct", "settling_time_s", "eso_corr", "pitch_recovery_s",
                                     "est_pos_rmse_m", "est_vel_rmse_mps", "est_att_rmse_deg",
                                     "rotor_jitter_rad_s", "rotor_sat_frac")}
    if t[-1] < t_e:
        return out
    out["rotor_jitter_rad_s"] = M.command_jitter(t, traj.rotor_cmd, t_e)
    out["rotor_sat_frac"] = M.saturated_fraction(t, traj.rotor_cmd, af.speed_min, af.speed_max, t_e)
    pos = traj.position
    posmode = traj.mode == SETPOINT_POSITION
    after = t >= t_e - 1e-9
    attitude_scenario = any(e.kind == "attitude" for e in scn.events)

    if posmode[-1]:
        out["pos_err_final_m"] = M.final_error(pos, scn.target)
    sp = traj.setpoint[:, :3]
    k_e = int(np.argmax(after))
    # a hold: the setpoint was already active before t_e and does not change from t_e on
    hold = k_e > 0 and bool(np.all(posmode[k_e - 1:])) and bool(np.all(sp[k_e - 1:] == sp[k_e]))
    if hold:
        out["pos_dev_max_m"] = M.max_deviation(t, pos, sp, t_e)
    t_z = float(mcfg.get("settle_t", t_e))
    if np.all(posmode) and t[-1] >= t_z and ("settle_t" in mcfg or hold):
        out["z_rmse_m"] = M.rmse(t, pos[:, 2], sp[:, 2], t_z)

    if attitude_scenario:
        _attitude_step_metrics(scn, traj, out)
    else:
        pre = (t >= t_e - PRE_EVENT_WINDOW_S) & (t < t_e - 1e-9)
        ref = traj.euler[pre].mean(axis=0) if pre.any() else traj.euler[np.argmax(after)]
        out["att_dev_max_deg"] = float(np.degrees(np.max(np.abs(_angle_diff(traj.euler[after], ref)))))
        start = np.asarray(scn.initial_position_ned)
        target = np.asarray(scn.target)
        steps = [e for e in scn.events if e.kind == "position"]
        if len(steps) == 1 and np.linalg.norm(target - start) > 0.1:
            t_s = steps[0].t
            out["overshoot_pct"] = M.overshoot_pct(t, pos, start, target, t_s)
            out["settling_time_s"] = M.settling_time(t, pos, start, target, t_s, SETTLING_BAND)

    if traj.controller == "adrc" and t[-1] > t_e:
        true_z = true_disturbance_accel(traj, af)[after, 2]
        # a correlation with a (nearly) constant disturbance measures only noise
        # over MAVLink the ESO is sampled (telemetry rate): correlate at the sample ticks only
        valid = getattr(traj, "eso_valid", None)
        sel = np.ones(int(after.sum()), dtype=bool) if valid is None or len(valid) == 0 else valid[after]
        if sel.sum() > 10 and float(np.std(true_z[sel])) > ESO_MIN_STD:
            out["eso_corr"] = M.correlation(traj.eso_z3[after, 2][sel], true_z[sel])

    if getattr(traj, "state_source", "truth") == "estimated" and getattr(traj, "est_position", None) is not None:
        _estimate_metrics(traj, out)

    if "recover_from_t" in mcfg and t[-1] >= float(mcfg["recover_from_t"]) \
            and not np.isnan(traj.att_ref[t >= float(mcfg["recover_from_t"]), 1]).any():
        out["pitch_recovery_s"] = M.recovery_time(t, traj.euler[:, 1], traj.att_ref[:, 1],
                                                  float(mcfg["recover_from_t"]),
                                                  math.radians(PITCH_RECOVERY_TOL_DEG))
    return out


def _estimate_metrics(traj, out: dict) -> None:
    """Estimate-vs-truth RMS errors (see :func:`compute_metrics`); at the sampled ticks when only some are known."""
    valid = getattr(traj, "est_valid", None)
    sel = slice(None) if valid is None or len(valid) == 0 else valid
    dp = traj.est_position[sel] - traj.position[sel]
    if len(dp) == 0:
        return
    dv = traj.est_velocity[sel] - traj.velocity[sel]
    da = _angle_diff(traj.est_euler[sel], traj.euler[sel])
    out["est_pos_rmse_m"] = float(np.sqrt(np.mean(np.sum(dp * dp, axis=1))))
    out["est_vel_rmse_mps"] = float(np.sqrt(np.mean(np.sum(dv * dv, axis=1))))
    out["est_att_rmse_deg"] = float(np.degrees(np.sqrt(np.mean(np.max(da * da, axis=1)))))


def _attitude_step_metrics(scn: Scenario, traj, out: dict) -> None:
    """Overshoot, settling and end-of-step tracking error of the attitude steps (worst axis)."""
    t = traj.time
    att_events = [e for e in scn.events if e.kind == "attitude"]
    overs, settles, errs = [], [], []
    for i, e in enumerate(att_events):
        t0 = e.t
        t1 = att_events[i + 1].t if i + 1 < len(att_events) else float(scn.metrics.get("step_end_t", t[-1]))
        t1 = min(t1, float(t[-1]))
        win = (t >= t0 - 1e-9) & (t < t1 - 1e-9)
        if not win.any():
            continue
        k0 = int(np.argmax(t >= t0 - 1e-9))
        start = traj.euler[max(k0 - 1, 0)]
        cmd = np.array([e.roll, e.pitch, e.yaw])
        tw, ew = t[win], traj.euler[win]
        for ax in range(3):
            if abs(_angle_diff(cmd[ax], start[ax])) < math.radians(0.5):
                continue
            y = start[ax] + _angle_diff(ew[:, ax], start[ax])
            y = y.reshape(-1, 1)
            overs.append(M.overshoot_pct(tw, y, [start[ax]], [cmd[ax]], t0))
            settles.append(M.settling_time(tw, y, [start[ax]], [cmd[ax]], t0, SETTLING_BAND))
        last = tw >= tw[-1] - 1.0
        errs.append(float(np.degrees(np.max(np.abs(_angle_diff(ew[last], cmd))))))
    if overs:
        out["overshoot_pct"] = max(overs)
        out["settling_time_s"] = max(settles)
    if errs:
        out["att_dev_max_deg"] = max(errs)


# ---------------------------------------------------------------- floors
#: acceptance floors for ADRC (docs/results.md): (scenario prefix or name, metric, bound, "<" or ">=")
FLOORS: tuple[tuple[str, str, float, str], ...] = (
    ("position-step", "pos_err_final_m", 0.02, "<"),
    ("position-step", "overshoot_pct", 5.0, "<"),
    ("deform-single-extend", "pos_dev_max_m", 0.05, "<"),
    ("deform-single-fold", "pos_dev_max_m", 0.05, "<"),
    ("deform-double-extend", "pos_dev_max_m", 0.05, "<"),
    ("deform-double-fold", "pos_dev_max_m", 0.05, "<"),
    ("deform-quad-fold", "pos_dev_max_m", 0.01, "<"),
    ("deform-single-extend", "att_dev_max_deg", 2.0, "<"),
    ("deform-single-fold", "att_dev_max_deg", 2.0, "<"),
    ("deform-double-extend", "att_dev_max_deg", 2.0, "<"),
    ("deform-double-fold", "att_dev_max_deg", 2.0, "<"),
    ("deform-quad-fold", "att_dev_max_deg", 2.0, "<"),
    ("wind-4", "z_rmse_m", 0.05, "<"),
    ("eso-disturbance", "eso_corr", 0.9, ">="),
    ("pruning-force", "pitch_recovery_s", 1.5, "<="),
    # the mission: every item reached, landed where it was sent (the RTK estimate's few cm plus the
    # landing's drift) and disarmed
    ("pruning-mission", "mission_items_reached", 7.0, ">="),
    ("pruning-mission", "mission_land_err_m", 0.25, "<"),
    ("pruning-mission", "mission_landed", 1.0, ">="),
    ("pruning-mission", "mission_disarmed", 1.0, ">="),
)

#: the floors on the estimated state (the default): the same experiments, bounded by what the sensors allow.
#: A position is known to the RTK receiver's ~1 cm per horizontal axis and ~1.6 cm down (docs/sensors.md),
#: so a final or held position cannot be judged at the truth's sub-centimetre; the quad fold gets the other
#: folds' 5 cm; the ESO's disturbance estimate now sees the estimate's noise too (0.8 for 0.9); and the
#: estimator itself is judged in the single fold.
FLOORS_ESTIMATED: tuple[tuple[str, str, float, str], ...] = tuple(
    (n, m, {("position-step", "pos_err_final_m"): 0.03, ("deform-quad-fold", "pos_dev_max_m"): 0.05,
            ("eso-disturbance", "eso_corr"): 0.8}.get((n, m), b), op)
    for n, m, b, op in FLOORS) + (
    ("deform-single-fold", "est_pos_rmse_m", 0.03, "<="),
    ("deform-single-fold", "est_att_rmse_deg", 1.0, "<="),
)


def floors_for(state_source: str) -> tuple[tuple[str, str, float, str], ...]:
    """The acceptance floors of runs on ``state_source`` (``estimated`` or ``truth``)."""
    return FLOORS_ESTIMATED if state_source == "estimated" else FLOORS


def floor_checks(result: RunResult) -> list[tuple[str, float, str, float | None, bool | None]]:
    """The acceptance floors that apply to ``result``: (metric, bound, op, value, passed).

    ``passed`` is None when the transport cannot measure the metric (the pitch
    reference of the position loop is not on the MAVLink wire), so "not
    measured" is never reported as a pass or a miss.
    """
    rows = []
    for name, metric, bound, op in floors_for(result.state_source):
        if name != result.scenario:
            continue
        v = result.metrics.get(metric)
        if v is None and metric in UNMEASURED.get(result.transport, ()):
            rows.append((metric, bound, op, None, None))
            continue
        ok = v is not None and math.isfinite(v) and (v < bound if op == "<" else v <= bound if op == "<=" else v >= bound)
        rows.append((metric, bound, op, v, bool(ok)))
    return rows


#: metrics a transport cannot measure
UNMEASURED = {"mavlink": ("pitch_recovery_s",)}
