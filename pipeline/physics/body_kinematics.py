"""The hull's velocity and acceleration from the motion capture's positions (docs/flow.md).

The positions are resampled onto a uniform grid at their median rate (linear interpolation)
and differentiated once and twice by a Savitzky-Golay filter of order :data:`POLYORDER` over
:data:`WINDOW_S` (``scipy.signal.savgol_filter``; order 4 keeps the second derivative of a
0.6 Hz sinusoid within 0.1 %). The position noise sigma_p is estimated from the data, from the
second differences d2 = x_{i+1} - 2 x_i + x_{i-1} (variance 6 sigma_p^2 for white noise; the
signal's own second difference is a dt^2, negligible at 120 Hz): sigma_p = 1.4826 MAD(d2) /
sqrt 6; the acceleration's standard error is then sigma_p ||c||, c the filter's second-
derivative weights [Savitzky & Golay 1964]. Motion faster than the window (a controller's
thrust steps) leaves a bias the noise does not cover: its RMS is taken as that of the difference
between the accelerations over the window and over half of it, less the difference's noise
sigma_p^2 ||c - c_half||^2, and added to the standard error in quadrature (one value per axis
and log: the half window's own bias is taken as small against the window's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

#: Savitzky-Golay window [s] and polynomial order of the derivatives.
WINDOW_S = 0.4
POLYORDER = 4


@dataclass(frozen=True)
class Kinematics:
    """The hull's motion at query times, world frame.

    Attributes:
        velocity: (T, 3) [m/s] (NaN outside the pose's span or in its gaps).
        acceleration: (T, 3) [m/s^2].
        acceleration_se: standard error per axis, (3,) [m/s^2].
        position_noise: estimated position noise sigma_p per axis, (3,) [m].
    """

    velocity: FloatArray
    acceleration: FloatArray
    acceleration_se: FloatArray
    position_noise: FloatArray


def body_kinematics(
    t_pose_s: npt.ArrayLike,
    position_m: npt.ArrayLike,
    t_query_s: npt.ArrayLike,
    max_gap_s: float = 0.25,
    window_s: float = WINDOW_S,
) -> Kinematics:
    """Velocity and acceleration of the positions at ``t_query_s`` (module docstring).

    Args:
        t_pose_s: pose times [s], (P,), increasing.
        position_m: positions (P, 3) [m] (rows with NaN are dropped).
        t_query_s: query times [s], (T,) (on the pose's clock).
        max_gap_s: a query farther than this from every pose sample gets NaN [s].
        window_s: Savitzky-Golay window [s].
    """
    from scipy import signal

    t = np.asarray(t_pose_s, dtype=np.float64)
    x = np.asarray(position_m, dtype=np.float64)
    q = np.asarray(t_query_s, dtype=np.float64)
    ok = np.isfinite(t) & np.isfinite(x).all(axis=1)
    t, x = t[ok], x[ok]
    nan3 = np.full((q.size, 3), np.nan)
    if t.size < 8:
        return Kinematics(nan3, nan3.copy(), np.full(3, np.nan), np.full(3, np.nan))
    dt = float(np.median(np.diff(t)))
    grid = np.arange(t[0], t[-1], dt)
    xg = np.stack([np.interp(grid, t, x[:, j]) for j in range(3)], axis=1)
    n = max(POLYORDER + 2, int(round(window_s / dt)) | 1)
    n = min(n, grid.size - (1 - grid.size % 2))
    vel = signal.savgol_filter(xg, n, POLYORDER, deriv=1, delta=dt, axis=0, mode="interp")
    acc = signal.savgol_filter(xg, n, POLYORDER, deriv=2, delta=dt, axis=0, mode="interp")
    d2 = np.diff(x, n=2, axis=0)
    mad = np.median(np.abs(d2 - np.median(d2, axis=0)), axis=0)
    sigma = 1.4826 * mad / math.sqrt(6.0)
    weights = signal.savgol_coeffs(n, POLYORDER, deriv=2, delta=dt)
    # the smoother's bias on motion faster than its window: against the half window
    half = max(POLYORDER + 2, (n // 2) | 1)
    acc_half = signal.savgol_filter(xg, half, POLYORDER, deriv=2, delta=dt, axis=0, mode="interp")
    w_half = signal.savgol_coeffs(half, POLYORDER, deriv=2, delta=dt)
    pad = (n - half) // 2
    w_diff = weights - np.pad(w_half, (pad, n - half - pad))
    inner = slice(n, max(n, grid.size - n))
    diff2 = np.mean((acc[inner] - acc_half[inner]) ** 2, axis=0)
    bias2 = np.maximum(0.0, diff2 - sigma**2 * float(np.sum(w_diff**2)))
    se = np.sqrt(sigma**2 * float(np.sum(weights**2)) + bias2)
    j = np.clip(np.searchsorted(t, q), 1, t.size - 1)
    near = np.minimum(np.abs(t[j] - q), np.abs(t[j - 1] - q))
    inside = (q >= t[0]) & (q <= t[-1]) & (near <= max_gap_s)
    v_q = np.stack([np.interp(q, grid, vel[:, k]) for k in range(3)], axis=1)
    a_q = np.stack([np.interp(q, grid, acc[:, k]) for k in range(3)], axis=1)
    v_q[~inside] = np.nan
    a_q[~inside] = np.nan
    return Kinematics(v_q, a_q, np.asarray(se, np.float64), np.asarray(sigma, np.float64))
