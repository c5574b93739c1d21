"""Figures of the scenario runs, in the paper's arrangement (matplotlib, Agg backend, PNG).

Every plotting function takes :class:`lab.runner.RunResult` objects (one
per controller where the paper compares controllers) and writes one PNG.
Altitude is plotted as ``-z`` (up), as in the paper; angles in degrees,
lengths in metres or centimetres as labelled.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from prunefc.conventions import SETPOINT_ATTITUDE, SETPOINT_POSITION  # noqa: E402
from prunefc.scenario import Scenario  # noqa: E402

#: one colour and line style per controller, the same in every figure
STYLE = {"adrc": dict(color="tab:blue", ls="-"), "pid": dict(color="tab:orange", ls="--"),
         "lqr": dict(color="tab:green", ls="-.")}
AXES = ("x", "y", "altitude (-z)")
ANGLES = ("roll", "pitch", "yaw")


def _up(pos: np.ndarray) -> np.ndarray:
    """NED position with z flipped to altitude (up) for plotting."""
    out = np.array(pos, dtype=float, copy=True)
    out[..., 2] *= -1.0
    return out


def save_figure(fig, path, dpi: int = 110) -> Path:
    """Lay ``fig`` out, write it to ``path`` (folders made as needed) and close it; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def _label(result) -> str:
    k = "" if result.kernels == "float32" else f" ({result.kernels})"
    return result.controller.upper() + k


def _mark_event(ax, t_event: float | None) -> None:
    if t_event is not None and t_event > 0:
        ax.axvline(t_event, color="0.5", lw=0.8, ls=":")


def _label_panels(axs, ylabels: Sequence[str], t_event: float | None = None) -> None:
    """Label a column of time panels sharing x: a y label and grid each, the event marked,
    the legend in the top panel, the time axis under the bottom one."""
    for ax, ylabel in zip(axs, ylabels):
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        _mark_event(ax, t_event)
    axs[0].legend(fontsize=8)
    axs[-1].set_xlabel("time (s)")


def plot_run(result, scn: Scenario, path, mass: float | None = None) -> Path:
    """One run on one page: position vs setpoint, attitude, arm state, ESO z3 vs true disturbance.

    ``mass`` (kg) scales the true disturbance force to an acceleration; default: the scenario's airframe.
    """
    if mass is None:
        from prunefc.airframe import load_airframe
        mass = load_airframe(scn.airframe).total_mass
    tr = result.trajectory
    t = tr.time
    fig, axs = plt.subplots(4, 1, figsize=(8, 10), sharex=True)
    pos, sp = _up(tr.position), _up(tr.setpoint[:, :3])
    posmode = tr.mode == SETPOINT_POSITION
    for i in range(3):
        line, = axs[0].plot(t, pos[:, i], label=AXES[i])
        axs[0].plot(t[posmode], sp[posmode, i], color=line.get_color(), ls=":", lw=0.8)
    axs[0].set_ylabel("position (m)")
    axs[0].legend(loc="best", fontsize=8)
    for i in range(3):
        line, = axs[1].plot(t, np.degrees(tr.euler[:, i]), label=ANGLES[i])
        axs[1].plot(t, np.degrees(tr.att_ref[:, i]), color=line.get_color(), ls=":", lw=0.8)
    axs[1].set_ylabel("attitude (deg)\n(dotted: reference)")
    axs[1].legend(loc="best", fontsize=8)
    for i in range(4):
        axs[2].plot(t, np.degrees(tr.fold_angles[:, i]), label=f"fold arm {i + 1}")
    axs[2].set_ylabel("fold angle (deg)")
    ax2 = axs[2].twinx()
    for i in range(4):
        ax2.plot(t, tr.arm_lengths[:, i] * 100.0, ls="--", lw=0.8)
    ax2.set_ylabel("arm length (cm, dashed)")
    axs[2].legend(loc="best", fontsize=7)
    if result.controller == "adrc":
        axs[3].plot(t, tr.eso_z3[:, 2], label="ESO z3 (z channel)")
    axs[3].plot(t, tr.dist_force[:, 2] / mass, label="true disturbance / m (z)", lw=0.8)
    axs[3].set_ylabel("z disturbance (m/s$^2$, NED)")
    axs[3].set_xlabel("time (s)")
    axs[3].legend(loc="best", fontsize=8)
    for ax in axs:
        _mark_event(ax, scn.metrics.get("event_t"))
        ax.grid(alpha=0.3)
    fig.suptitle(f"{scn.name} ({scn.figure}): {_label(result)} via {result.transport}")
    return save_figure(fig, path)


def fig_attitude_step(results: Sequence, scn: Scenario, path) -> Path:
    """Fig. 3: roll, pitch, yaw against their commanded steps."""
    fig, axs = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    for r in results:
        tr = r.trajectory
        for i in range(3):
            axs[i].plot(tr.time, np.degrees(tr.euler[:, i]), label=_label(r), **STYLE[r.controller])
    tr = results[0].trajectory
    att = tr.mode == SETPOINT_ATTITUDE
    for i in range(3):
        cmd = np.where(att, tr.setpoint[:, i], np.nan)
        axs[i].plot(tr.time, np.degrees(cmd), color="k", lw=0.8, ls=":", label="command")
    _label_panels(axs, [f"{a} (deg)" for a in ANGLES])
    fig.suptitle(f"{scn.figure}: attitude step response")
    return save_figure(fig, path)


def fig_position(results: Sequence, scn: Scenario, path, title: str) -> Path:
    """Position (x, y, altitude) against the setpoint, one panel per axis (Figs. 4, 12)."""
    fig, axs = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    for r in results:
        pos = _up(r.trajectory.position)
        for i in range(3):
            axs[i].plot(r.trajectory.time, pos[:, i], label=_label(r), **STYLE[r.controller])
    tr = results[0].trajectory
    sp = _up(tr.setpoint[:, :3])
    for i in range(3):
        axs[i].plot(tr.time, sp[:, i], color="k", lw=0.8, ls=":", label="setpoint")
    _label_panels(axs, [f"{a} (m)" for a in AXES], scn.metrics.get("event_t"))
    fig.suptitle(title)
    return save_figure(fig, path)


def fig_deform(results: Sequence, scn: Scenario, path) -> Path:
    """Figs. 5-9: position error (cm), attitude (deg) and arm state through the deformation."""
    fig, axs = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    for r in results:
        tr = r.trajectory
        err = np.linalg.norm(tr.position - tr.setpoint[:, :3], axis=1) * 100.0
        axs[0].plot(tr.time, err, label=_label(r), **STYLE[r.controller])
    axs[0].set_ylabel("position error |p - p_ref| (cm)")
    tr = results[0].trajectory
    for i in range(3):
        axs[1].plot(tr.time, np.degrees(tr.euler[:, i]), label=f"{ANGLES[i]} ({_label(results[0])})")
    axs[1].set_ylabel("attitude (deg)")
    for i in range(4):
        axs[2].plot(tr.time, np.degrees(tr.fold_angles[:, i]), label=f"fold {i + 1}")
    axs[2].set_ylabel("fold angle (deg)")
    ax2 = axs[2].twinx()
    for i in range(4):
        ax2.plot(tr.time, tr.arm_lengths[:, i] * 100.0, ls="--", lw=0.9, label=f"length {i + 1}")
    ax2.set_ylabel("arm length (cm, dashed)")
    for ax in axs:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
        _mark_event(ax, scn.metrics.get("event_t"))
    axs[-1].set_xlabel("time (s)")
    fig.suptitle(f"{scn.figure}: {scn.description}", fontsize=9)
    return save_figure(fig, path)


def fig_trajectory(results: Sequence, scn: Scenario, path) -> Path:
    """Fig. 11: the flown path seen from above, with the waypoints."""
    fig, ax = plt.subplots(figsize=(6, 6))
    for r in results:
        p = r.trajectory.position
        ax.plot(p[:, 1], p[:, 0], label=_label(r), **STYLE[r.controller])
    wps = np.array([e.position_ned for e in scn.events if e.kind == "position"])
    ax.plot(wps[:, 1], wps[:, 0], "ks", ms=5, mfc="none", label="waypoints")
    tr = results[0].trajectory
    k = int(np.argmax(tr.time >= scn.metrics.get("event_t", 0.0)))
    ax.plot(tr.position[k, 1], tr.position[k, 0], "r*", ms=10, label="arm 1 deforms")
    ax.set_xlabel("east y (m)")
    ax.set_ylabel("north x (m)")
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Fig. 11: trajectory tracking, path at 6 m altitude (top view)")
    return save_figure(fig, path)


def fig_arms(results: Sequence, scn: Scenario, path, title: str) -> Path:
    """Fig. 10: commanded and measured arm length and fold angle over time."""
    tr = results[0].trajectory
    fig, axs = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
    for i in range(4):
        line, = axs[0].plot(tr.time, tr.arm_lengths[:, i] * 100.0, label=f"arm {i + 1}")
        axs[0].plot(tr.time, tr.arm_length_cmd[:, i] * 100.0, color=line.get_color(), ls=":", lw=0.8)
        line, = axs[1].plot(tr.time, np.degrees(tr.fold_angles[:, i]), label=f"arm {i + 1}")
        axs[1].plot(tr.time, np.degrees(tr.fold_cmd[:, i]), color=line.get_color(), ls=":", lw=0.8)
    axs[0].set_ylabel("arm length (cm)\n(dotted: command)")
    axs[1].set_ylabel("fold angle delta (deg)\n(dotted: command)")
    axs[1].set_xlabel("time (s)")
    for ax in axs:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        _mark_event(ax, scn.metrics.get("event_t"))
    fig.suptitle(title)
    return save_figure(fig, path)


def fig_attitude(results: Sequence, scn: Scenario, path, title: str) -> Path:
    """Roll, pitch, yaw over time, controllers overlaid."""
    fig, axs = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    for r in results:
        for i in range(3):
            axs[i].plot(r.trajectory.time, np.degrees(r.trajectory.euler[:, i]), label=_label(r),
                        **STYLE[r.controller])
    _label_panels(axs, [f"{a} (deg)" for a in ANGLES], scn.metrics.get("event_t"))
    fig.suptitle(title)
    return save_figure(fig, path)


def fig_wind(by_condition: Mapping[str, Sequence], scenarios: Mapping[str, Scenario], path) -> Path:
    """Fig. 14: altitude and horizontal error under the four wind conditions, ADRC / PID / LQR overlaid."""
    names = list(by_condition)
    fig, axs = plt.subplots(2, len(names), figsize=(4 * len(names), 6.5), sharex=True, squeeze=False)
    for j, name in enumerate(names):
        scn = scenarios[name]
        for r in by_condition[name]:
            tr = r.trajectory
            axs[0, j].plot(tr.time, -tr.position[:, 2], label=_label(r), lw=0.9, **STYLE[r.controller])
            horiz = np.linalg.norm(tr.position[:, :2] - tr.setpoint[:, :2], axis=1) * 100.0
            axs[1, j].plot(tr.time, horiz, lw=0.9, label=_label(r), **STYLE[r.controller])
        w = scn.wind_steady_ned
        axs[0, j].set_title(f"{name}: steady [{w[0]:g}, {w[1]:g}, {w[2]:g}] m/s, W20 {scn.wind_w20:g} m/s",
                            fontsize=8)
        top = max(-r.trajectory.position[r.trajectory.time >= 3.0, 2].max() for r in by_condition[name])
        axs[0, j].set_ylim(2.5, max(3.5, top + 0.1))
        axs[1, j].set_xlabel("time (s)")
        for i in range(2):
            axs[i, j].grid(alpha=0.3)
            _mark_event(axs[i, j], scn.metrics.get("event_t"))
    axs[0, 0].set_ylabel("altitude -z (m)")
    axs[1, 0].set_ylabel("horizontal error (cm)")
    axs[0, 0].legend(fontsize=8)
    fig.suptitle("Fig. 14: hover at 3 m, arm 1 folds at 10 s, four wind conditions")
    return save_figure(fig, path)


def fig_eso(result, scn: Scenario, path, mass: float) -> Path:
    """Fig. 15: the z-channel ESO estimate z3 against the plant's true disturbance acceleration."""
    tr = result.trajectory
    fig, axs = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    true = tr.dist_force[:, 2] / mass
    axs[0].plot(tr.time, true, color="k", lw=0.8, label="true: plant disturbance force / m (z, NED)")
    axs[0].plot(tr.time, tr.eso_z3[:, 2], color="tab:blue", lw=0.9, label="ESO z3 (z channel)")
    axs[0].set_ylabel("disturbance (m/s$^2$)")
    axs[0].legend(fontsize=8)
    axs[1].plot(tr.time, tr.eso_z3[:, 2] - true, color="tab:red", lw=0.8)
    axs[1].set_ylabel("z3 - true (m/s$^2$)")
    axs[1].set_xlabel("time (s)")
    corr = result.metrics.get("eso_corr")
    for ax in axs:
        ax.grid(alpha=0.3)
        _mark_event(ax, scn.metrics.get("event_t"))
    fig.suptitle(f"{scn.figure}: ESO disturbance estimate, wind condition 4"
                 + (f" (correlation {corr:.3f})" if corr is not None else ""))
    return save_figure(fig, path)


def fig_pruning(results: Sequence, scn: Scenario, path) -> Path:
    """Fig. 16: pitch (and its reference) and position error through the pruning contact."""
    fig, axs = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for r in results:
        tr = r.trajectory
        axs[0].plot(tr.time, np.degrees(tr.euler[:, 1]), label=f"pitch {_label(r)}", **STYLE[r.controller])
        err = np.linalg.norm(tr.position - tr.setpoint[:, :3], axis=1) * 100.0
        axs[1].plot(tr.time, err, label=_label(r), **STYLE[r.controller])
    tr = results[0].trajectory
    axs[0].plot(tr.time, np.degrees(tr.att_ref[:, 1]), color="k", lw=0.8, ls=":",
                label=f"pitch reference ({_label(results[0])})")
    for c in scn.contacts:
        for ax in axs:
            ax.axvspan(c.t_start, c.t_end, color="0.85", zorder=0)
    axs[0].set_ylabel("pitch (deg)")
    axs[1].set_ylabel("position error (cm)")
    axs[1].set_xlabel("time (s)")
    for ax in axs:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"{scn.figure}: pruning contact force (shaded: contact)")
    return save_figure(fig, path)


def fig_mission(results: Sequence, scn: Scenario, path) -> Path:
    """A mission flight: the flown path from above with the mission's points (numbered by item), the
    altitude over time with the times the firmware reported each item reached, and arm 1's fold."""
    fig = plt.figure(figsize=(11, 6.5))
    top = fig.add_subplot(1, 2, 1)
    alt = fig.add_subplot(2, 2, 2)
    arms = fig.add_subplot(2, 2, 4, sharex=alt)
    for r in results:
        tr = r.trajectory
        style = STYLE.get(r.controller, {})
        top.plot(tr.position[:, 1], tr.position[:, 0], label=_label(r), **style)
        alt.plot(tr.time, -tr.position[:, 2], label=_label(r), **style)
        arms.plot(tr.time, np.degrees(tr.fold_angles[:, 0]), label=f"{_label(r)} fold arm 1", **style)
    rows = (results[0].mission or {}).get("items", []) if results else []
    # items at the same point (a waypoint, then the loiter that cuts there) share one label: "1, 3"
    at: dict[tuple, list[int]] = {}
    for r in rows:
        if r["point_ned"] is not None:
            at.setdefault(tuple(round(v, 3) for v in r["point_ned"]), []).append(r["seq"])
    if at:
        xy = np.array(list(at))
        top.plot(xy[:, 1], xy[:, 0], "ks", ms=7, mfc="none", label="mission points (item numbers)")
        for p, seqs in at.items():
            top.annotate(", ".join(map(str, seqs)), (p[1], p[0]), textcoords="offset points", xytext=(6, 4),
                         fontsize=8)
    for r in rows:
        if r["reached_t_s"] is not None:
            alt.axvline(r["reached_t_s"], color="0.6", lw=0.6, ls=":")
            alt.annotate(str(r["seq"]), (r["reached_t_s"], 0.0), textcoords="offset points", xytext=(2, 2),
                         fontsize=7, color="0.4")
    top.set_xlabel("east y (m)")
    top.set_ylabel("north x (m)")
    top.set_aspect("equal", adjustable="datalim")
    top.set_title("path from above")
    alt.set_ylabel(f"altitude (m)\n(dotted: item reached, {_label(results[0]) if results else ''})")
    arms.set_ylabel("fold angle (deg)")
    arms.set_xlabel("time (s)")
    for ax in (top, alt, arms):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    fig.suptitle(f"{scn.name}: {Path(scn.mission).name if scn.mission else ''} flown through MAVLink")
    return save_figure(fig, path)
