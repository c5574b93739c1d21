"""Scenario metrics computed from recorded traces (pure numpy; no knowledge of how the run was made).

Every function takes plain arrays — time ``t`` (N,), signals (N,) or (N, k) — so
the same code scores an in-process run and a MAVLink run, and is tested against
hand-made traces with closed-form answers (tests/lab/test_metrics.py).
"""
from __future__ import annotations

import numpy as np


def _after(t: np.ndarray, t_from: float) -> np.ndarray:
    mask = np.asarray(t) >= t_from
    if not mask.any():
        raise ValueError(f"no samples at or after t = {t_from} s (trace ends at {float(np.max(t)):.3f} s)")
    return mask


def final_error(pos: np.ndarray, target) -> float:
    """Euclidean distance between the last sample and ``target`` (m)."""
    return float(np.linalg.norm(np.asarray(pos)[-1] - np.asarray(target, dtype=float)))


def max_deviation(t: np.ndarray, pos: np.ndarray, ref: np.ndarray, t_from: float) -> float:
    """Largest Euclidean distance between ``pos`` and ``ref`` (same shape, or one reference row) from ``t_from`` on."""
    mask = _after(t, t_from)
    pos = np.asarray(pos, dtype=float)
    ref = np.broadcast_to(np.asarray(ref, dtype=float), pos.shape)
    err = pos[mask] - ref[mask]
    return float(np.max(np.linalg.norm(err.reshape(err.shape[0], -1), axis=1)))


def rmse(t: np.ndarray, x: np.ndarray, ref, t_from: float) -> float:
    """Root-mean-square of ``x - ref`` from ``t_from`` on (scalar signals)."""
    mask = _after(t, t_from)
    x = np.asarray(x, dtype=float)
    ref = np.broadcast_to(np.asarray(ref, dtype=float), x.shape)
    return float(np.sqrt(np.mean((x[mask] - ref[mask]) ** 2)))


def max_abs_deviation(t: np.ndarray, x: np.ndarray, ref, t_from: float) -> float:
    """Largest ``|x - ref|`` over all components from ``t_from`` on."""
    mask = _after(t, t_from)
    x = np.asarray(x, dtype=float)
    ref = np.broadcast_to(np.asarray(ref, dtype=float), x.shape)
    return float(np.max(np.abs(x[mask] - ref[mask])))


def step_progress(pos: np.ndarray, start, target) -> np.ndarray:
    """Fraction of the step covered, projected on the step direction (0 at ``start``, 1 at ``target``)."""
    start = np.asarray(start, dtype=float)
    d = np.asarray(target, dtype=float) - start
    size = float(np.linalg.norm(d))
    if size == 0.0:
        raise ValueError("a step needs target != start")
    pos = np.asarray(pos, dtype=float).reshape(len(pos), -1)
    return (pos - start) @ (d / size) / size


def overshoot_pct(t: np.ndarray, pos: np.ndarray, start, target, t_step: float = 0.0) -> float:
    """Peak overshoot past the target along the step direction, percent of the step size (0 if none)."""
    mask = _after(t, t_step)
    progress = step_progress(np.asarray(pos)[mask], start, target)
    return float(max(0.0, (np.max(progress) - 1.0) * 100.0))


def settling_time(t: np.ndarray, pos: np.ndarray, start, target, t_step: float = 0.0,
                  band: float = 0.02) -> float:
    """Time after ``t_step`` from which the distance to ``target`` stays within ``band`` x step size.

    Returns ``inf`` when the trace never settles (still outside at its last sample).
    """
    mask = _after(t, t_step)
    tt = np.asarray(t, dtype=float)[mask]
    pos = np.asarray(pos, dtype=float).reshape(len(pos), -1)[mask]
    start = np.asarray(start, dtype=float).reshape(-1)
    target = np.asarray(target, dtype=float).reshape(-1)
    size = float(np.linalg.norm(target - start))
    outside = np.linalg.norm(pos - target, axis=1) > band * size
    if outside[-1]:
        return float("inf")
    if not outside.any():
        return 0.0
    last_out = int(np.nonzero(outside)[0][-1])
    return float(tt[last_out + 1] - t_step)


def correlation(a: np.ndarray, b: np.ndarray) -> float:
    """Pearson correlation of two equally long signals (nan if either is constant)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.shape != b.shape:
        raise ValueError(f"signals differ in shape: {a.shape} vs {b.shape}")
    sa, sb = a.std(), b.std()
    if sa == 0.0 or sb == 0.0:
        return float("nan")
    return float(np.mean((a - a.mean()) * (b - b.mean())) / (sa * sb))


def recovery_time(t: np.ndarray, x: np.ndarray, ref, t_from: float, tol: float) -> float:
    """Time after ``t_from`` from which ``|x - ref| <= tol`` holds to the end (inf if never)."""
    mask = _after(t, t_from)
    tt = np.asarray(t, dtype=float)[mask]
    x = np.asarray(x, dtype=float)
    err = np.abs(x - np.broadcast_to(np.asarray(ref, dtype=float), x.shape))[mask]
    if err.ndim > 1:
        err = err.max(axis=1)
    outside = err > tol
    if outside[-1]:
        return float("inf")
    if not outside.any():
        return 0.0
    return float(tt[int(np.nonzero(outside)[0][-1]) + 1] - t_from)


def command_jitter(t: np.ndarray, cmd: np.ndarray, t_from: float) -> float:
    """RMS tick-to-tick change of every channel of ``cmd`` (N, k) from ``t_from`` on: the control effort that
    noise costs (a smooth command has none; one alternating by +-a every tick has a * 2)."""
    mask = _after(t, t_from)
    c = np.asarray(cmd, dtype=float)[mask]
    if len(c) < 2:
        return 0.0
    d = np.diff(c, axis=0)
    return float(np.sqrt(np.mean(d * d)))


def saturated_fraction(t: np.ndarray, cmd: np.ndarray, low: float, high: float, t_from: float) -> float:
    """Fraction of the entries of ``cmd`` (N, k) from ``t_from`` on at or beyond ``low`` or ``high``."""
    mask = _after(t, t_from)
    c = np.asarray(cmd, dtype=float)[mask]
    return float(np.mean((c <= low) | (c >= high)))
