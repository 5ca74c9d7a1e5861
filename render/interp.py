"""Recorded states at any time: smooth motion at any --fps/--timelapse from a 10 Hz record.

Between two recorded frames, free-joint positions and hinge/slide joints are interpolated
linearly and orientations (free and ball joints) by slerp; discrete things (welds, robot
states, ledger status) are those of the nearest earlier frame.
"""

from __future__ import annotations

import mujoco
import numpy as np


def bracket(t: np.ndarray, tau: float) -> tuple[int, int, float]:
    """(i, j, alpha): tau lies between t[i] and t[j] = t[i + 1] at fraction alpha (clamped).

    Recorded sim times carry rounding (a sum of 2 ms steps): a tau within 1e-9 s of a record
    counts as that record, so a frame at t = 0.5 shows the record made "at 0.5".
    """
    n = len(t)
    eps = 1e-9 * max(1.0, abs(tau))
    if n == 1 or tau <= t[0] + eps:
        return 0, 0, 0.0
    i = int(np.searchsorted(t, tau + eps, side="right")) - 1
    if i >= n - 1:
        return n - 1, n - 1, 0.0
    j = i + 1
    span = t[j] - t[i]
    alpha = 0.0 if span <= 0 else float(np.clip((tau - t[i]) / span, 0.0, 1.0))
    return i, j, alpha


def slerp(q0: np.ndarray, q1: np.ndarray, alpha: float) -> np.ndarray:
    """Row-wise slerp of unit quaternions (K, 4), shortest arc, renormalised."""
    q0 = q0 / np.linalg.norm(q0, axis=1, keepdims=True)
    q1 = q1 / np.linalg.norm(q1, axis=1, keepdims=True)
    dot = np.sum(q0 * q1, axis=1)
    q1 = np.where(dot[:, None] < 0, -q1, q1)
    dot = np.abs(dot)
    out = np.empty_like(q0)
    near = dot > 0.9995
    out[near] = q0[near] + alpha * (q1[near] - q0[near])
    far = ~near
    if far.any():
        theta = np.arccos(np.clip(dot[far], -1.0, 1.0))
        s = np.sin(theta)
        w0 = np.sin((1.0 - alpha) * theta) / s
        w1 = np.sin(alpha * theta) / s
        out[far] = w0[:, None] * q0[far] + w1[:, None] * q1[far]
    return out / np.linalg.norm(out, axis=1, keepdims=True)


class QposInterpolator:
    """qpos at any time from a (T, nq) record of one model."""

    def __init__(self, model: mujoco.MjModel, t: np.ndarray, qpos: np.ndarray):
        self.t = np.asarray(t, dtype=float)
        self.qpos = qpos  # rows are converted to float64 when used (records may be float32)
        quat_starts = []
        for j in range(model.njnt):
            adr = int(model.jnt_qposadr[j])
            if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                quat_starts.append(adr + 3)
            elif model.jnt_type[j] == mujoco.mjtJoint.mjJNT_BALL:
                quat_starts.append(adr)
        starts = np.array(quat_starts, dtype=int)
        self.quat_index = (starts[:, None] + np.arange(4)[None, :]) if len(starts) else None

    def at(self, tau: float) -> np.ndarray:
        i, j, alpha = bracket(self.t, tau)
        a = np.asarray(self.qpos[i], dtype=float)
        if alpha == 0.0:
            return a.copy()
        b = np.asarray(self.qpos[j], dtype=float)
        q = a + alpha * (b - a)
        if self.quat_index is not None:
            q[self.quat_index] = slerp(a[self.quat_index], b[self.quat_index], alpha)
        return q


def lerp_rows(values: np.ndarray, t: np.ndarray, tau: float) -> np.ndarray:
    """Linear interpolation of a (T, ...) record (continuous quantities: virtual centres)."""
    i, j, alpha = bracket(t, tau)
    return values[i] + alpha * (values[j] - values[i])


def earlier_index(t: np.ndarray, tau: float) -> int:
    """Index of the nearest recorded frame at or before tau (frame 0 before the record)."""
    return bracket(t, tau)[0]
