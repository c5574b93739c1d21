"""The figure of docs/pil.md: cycles of every tick through a deformation and a pruning contact.

``python -m lab.mcu.pil_figure [--target stm32f405] [--out docs/figures/pil_cycles_f405.png]``
flies :data:`FLIGHT` in process with ``kernels="mcu:TARGET"`` and plots each tick's
cycles (estimator and controller) against ``prunefc mcu-budget``'s static worst-path
bound of the same target and the control period, with the fold angle and the contact
force below.
"""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

#: hover at 3 m; arm 1 folds to +30 deg at 1 s, all arms shorten to 0.15 m at 2 s, the
#: pruning-force scenario's contact (20 N up and 20 N back at 1 m ahead) from 3.0 to 3.6 s
FLIGHT: dict[str, Any] = {
    "seconds": 5.0,
    "initial_position": (0.0, 0.0, -3.0),
    "schedule": [(1.0, "deform", 0, 0.2, float(np.radians(30.0))), (2.0, "deform", None, 0.15, 0.0)],
    "contacts": [(3.0, 3.6, (-20.0, 0.0, -20.0), (1.0, 0.0, 0.0))],
}


def fly(target: str = "stm32f405"):
    """The :data:`FLIGHT` with the processor in the loop; returns the trajectory."""
    from lab import loop
    from prunefc.airframe import load_airframe

    from . import pil  # noqa: F401 - registers mcu:TARGET
    f = FLIGHT
    return loop.run(load_airframe("paper"), f["seconds"], kernels=f"mcu:{target}", schedule=f["schedule"],
                    contacts=f["contacts"], initial_position=f["initial_position"], on_ground=False)


def plot(traj, static: dict[str, Any], path: Path) -> Path:
    """Cycles per tick (top) and what the vehicle went through (bottom) as a PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = traj.time
    total = np.asarray(traj.mcu_cycles, float)
    est = np.asarray(traj.mcu_estimator_cycles, float)
    ctrl = total - est
    period = traj.mcu_budget_cycles
    bound = static["cycles_per_tick_worst"]
    # the EKF runs one heavy job per tick (covariance prediction every 4th), so tick-to-tick the
    # cycles alternate; the worst and the mean of every 10 ms window show the trend
    w = 10
    n = len(t) // w * w
    tw = t[:n].reshape(-1, w)[:, 0]

    def win(x, f):
        return f(x[:n].reshape(-1, w), axis=1)
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(9, 7.4), sharex=True, gridspec_kw={"height_ratios": [2.2, 1]})
    ax.step(tw, win(total, np.max), where="post", color="k", lw=1.0,
            label="tick (estimator + controller), worst per 10 ms")
    ax.step(tw, win(total, np.mean), where="post", color="0.55", lw=1.0, label="tick, mean per 10 ms")
    ax.step(tw, win(ctrl, np.max), where="post", color="tab:blue", lw=1.0,
            label="controller pfc_tick, worst per 10 ms")
    ax.step(tw, win(est, np.max), where="post", color="tab:orange", lw=1.0,
            label="estimator pfc_est_step, worst per 10 ms")
    ax.axhline(bound, color="tab:red", ls="--", lw=1.3, label=f"static worst-path bound of the tick: {bound:,}")
    ax.axhline(static["controller_cycles_worst"], color="tab:blue", ls=":", lw=1.0,
               label=f"static bound, controller: {static['controller_cycles_worst']:,}")
    ax.axhline(static["estimator_cycles_worst"], color="tab:orange", ls=":", lw=1.0,
               label=f"static bound, estimator: {static['estimator_cycles_worst']:,}")
    ax.set_ylim(0, bound * 1.3)
    ax.set_ylabel(f"cycles on the {static['target']} clock")
    ax.text(0.01, 0.97, f"control period {period:,} cycles ({1e6 / static['tick_hz']:.0f} us at "
            f"{static['clock_hz'] / 1e6:.0f} MHz) = {period / bound:.1f}x the bound: off this scale\n"
            f"observed over {len(t):,} ticks: max {int(total.max()):,}, p99 {np.percentile(total, 99):,.0f}, "
            f"mean {total.mean():,.0f}; deadline misses {int(np.count_nonzero(total > period))}",
            transform=ax.transAxes, va="top", fontsize=8)
    sec = ax.secondary_yaxis("right", functions=(lambda c: 100 * c / period, lambda p: p * period / 100))
    sec.set_ylabel("% of the period")
    handles, labels = ax.get_legend_handles_labels()
    ax.set_title(f"Processor in the loop: the cycles of every tick in the emulated {static['target']}")
    bx.plot(t, np.degrees(traj.fold_angles[:, 0]), color="tab:green", label="arm 1 fold (deg)")
    bx.plot(t, 100 * traj.arm_lengths[:, 0], color="tab:purple", label="arm length (cm)")
    force = np.linalg.norm(traj.dist_force, axis=1)
    bx.plot(t, force, color="tab:brown", lw=0.8, label="external force |F| (N)")
    bx.set_xlabel("time (s)")
    bx.legend(loc="upper right", fontsize=8)
    fig.tight_layout(rect=(0, 0.13, 1, 1))
    fig.legend(handles, labels, loc="lower center", ncol=2, fontsize=8, frameon=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    """Fly, measure the static bound, plot."""
    ap = argparse.ArgumentParser(prog="python -m lab.mcu.pil_figure", description=__doc__.splitlines()[0])
    ap.add_argument("--target", default="stm32f405")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    from .budget import measure
    out = args.out or Path("docs/figures") / f"pil_cycles_{args.target.replace('stm32', '')}.png"
    traj = fly(args.target)
    static = measure(args.target)
    plot(traj, static, out)
    print(f"{out}: max {int(traj.mcu_cycles.max())}, p99 {np.percentile(traj.mcu_cycles, 99):.0f}, "
          f"mean {traj.mcu_cycles.mean():.0f}, bound {static['cycles_per_tick_worst']}, "
          f"period {traj.mcu_budget_cycles}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
