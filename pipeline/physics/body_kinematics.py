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
and log: the half window's own bias is taken as small against the window's). That excess is
the difference of two estimates of about the same size (the half window's noise is most of
the difference), so it is counted only where it exceeds :data:`BIAS_SIGNIFICANCE` times its
own sampling error (:func:`bias_threshold`): on a 30 s log of pure noise the excess came out
at up to 7 % of the difference's mean square, a 0.011 m/s^2 "bias" in an axis the hull does not
move in, larger than the 0.008 m/s^2 of its noise. The velocity's standard error is built the
same way with the first-derivative weights.

The flow stage low-passes the acceleration (docs/flow.md F1); the noise part of its standard
error through that filter is :meth:`Kinematics.acceleration_se_lowpassed` (the filter's power
gain on the Savitzky-Golay weights' spectrum: 0.79 of the variance at 8 Hz, 120 Hz and 0.4 s).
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
#: The bias excess counts where it exceeds this many of its sampling errors [-].
BIAS_SIGNIFICANCE = 2.0


@dataclass(frozen=True)
class Kinematics:
    """The hull's motion at query times, world frame.

    Attributes:
        velocity: (T, 3) [m/s] (NaN outside the pose's span or in its gaps).
        acceleration: (T, 3) [m/s^2].
        acceleration_se: standard error per axis, (3,) [m/s^2].
        position_noise: estimated position noise sigma_p per axis, (3,) [m].
        velocity_se: the velocity's standard error per axis, (3,) [m/s] (as the
            acceleration's, with the first-derivative weights).
        acceleration_noise_se: the noise part of ``acceleration_se``, sigma_p ||c||, (3,)
            [m/s^2] (the rest is the bias).
        acceleration_weights: the second-derivative weights c on the uniform grid [1/s^2].
        grid_dt_s: that grid's spacing [s].
    """

    velocity: FloatArray
    acceleration: FloatArray
    acceleration_se: FloatArray
    position_noise: FloatArray
    velocity_se: FloatArray
    acceleration_noise_se: FloatArray
    acceleration_weights: FloatArray
    grid_dt_s: float

    def acceleration_se_lowpassed(self, cutoff_hz: float | None) -> FloatArray:
        """The acceleration's standard error per axis after the zero-phase low-pass of
        :mod:`pipeline.physics.lowpass` at ``cutoff_hz`` (None: ``acceleration_se``) [m/s^2]:
        the noise part times the root of :func:`lowpassed_noise_share`, the bias unchanged
        (it is motion inside the pass band the window smooths away)."""
        if cutoff_hz is None or not np.isfinite(self.grid_dt_s):
            return self.acceleration_se
        share = lowpassed_noise_share(self.acceleration_weights, self.grid_dt_s, cutoff_hz)
        bias2 = np.maximum(0.0, self.acceleration_se**2 - self.acceleration_noise_se**2)
        return np.asarray(np.sqrt(self.acceleration_noise_se**2 * share + bias2), np.float64)


def lowpassed_noise_share(weights: npt.ArrayLike, dt_s: float, cutoff_hz: float) -> float:
    """Share of the variance of white noise through the FIR ``weights`` (on a grid of spacing
    ``dt_s`` [s]) that the zero-phase low-pass at ``cutoff_hz`` [Hz] keeps [-]: the mean over
    frequency of |W(f)|^2 |H(f)|^4 (H the Butterworth sections of
    :func:`pipeline.physics.lowpass.sos`, run forward and backward), per the mean of |W(f)|^2
    (Parseval)."""
    from scipy import signal

    from pipeline.physics.lowpass import sos

    w = np.asarray(weights, dtype=np.float64)
    fs = 1.0 / dt_s
    if not 0 < cutoff_hz < 0.5 * fs:
        return 1.0
    n_fft = max(8192, 1 << int(math.ceil(math.log2(8 * w.size))))
    spec = np.abs(np.fft.rfft(w, n_fft)) ** 2
    f = np.fft.rfftfreq(n_fft, dt_s)
    _, h = signal.sosfreqz(sos(cutoff_hz, fs), worN=f, fs=fs)
    gain = np.abs(h) ** 4
    # one-sided spectrum: the end bins (0 and, for even n_fft, Nyquist) count once
    k = np.full(f.size, 2.0)
    k[0] = 1.0
    k[-1] = 1.0
    return float(np.sum(k * spec * gain) / np.sum(k * spec))


def bias_threshold(
    diff2: FloatArray, noise2: FloatArray, n_inner: int, half: int, m: int
) -> FloatArray:
    """:data:`BIAS_SIGNIFICANCE` sampling errors of the bias excess diff2 - noise2 [m^2/s^4..]:
    the mean square diff2 of the window-minus-half-window difference over ``n_inner`` samples
    correlated over about ``half`` of them (its variance 2 diff2^2 / (n_inner / half) for a
    Gaussian difference), and the noise term noise2 = sigma_p^2 ||c - c_half||^2, whose
    sigma_p^2 comes from the MAD of ``m`` second differences (a MAD's variance is 1.36 sigma^2
    / m for independent Gaussian samples [Rousseeuw & Croux 1993]; the second differences are
    correlated over three samples, so m / 3 of them: var(sigma^2) / sigma^4 = 4 x 1.36 x 3 / m)."""
    n_eff = max(1.0, n_inner / max(1, half))
    var_diff2 = 2.0 * diff2**2 / n_eff
    var_noise2 = noise2**2 * 4.0 * 1.36 * 3.0 / max(1, m)
    return np.asarray(BIAS_SIGNIFICANCE * np.sqrt(var_diff2 + var_noise2), np.float64)


def _derivative_se(
    xg: FloatArray, smoothed: FloatArray, n: int, dt: float, sigma: FloatArray, deriv: int, m: int
) -> FloatArray:
    """Standard error per axis of the Savitzky-Golay derivative ``smoothed`` (order ``deriv``,
    window ``n`` samples) of the uniform positions ``xg``: the noise sigma_p (from ``m``
    second differences) through the filter's weights and, in quadrature, its bias against the
    half window where significant (module docstring) [m/s^deriv]."""
    from scipy import signal

    weights = signal.savgol_coeffs(n, POLYORDER, deriv=deriv, delta=dt)
    half = max(POLYORDER + 2, (n // 2) | 1)
    d_half = signal.savgol_filter(xg, half, POLYORDER, deriv=deriv, delta=dt, axis=0, mode="interp")
    w_half = signal.savgol_coeffs(half, POLYORDER, deriv=deriv, delta=dt)
    pad = (n - half) // 2
    w_diff = weights - np.pad(w_half, (pad, n - half - pad))
    inner = slice(n, max(n, xg.shape[0] - n))
    diff2 = np.mean((smoothed[inner] - d_half[inner]) ** 2, axis=0)
    noise2 = sigma**2 * float(np.sum(w_diff**2))
    excess = diff2 - noise2
    n_inner = max(0, xg.shape[0] - 2 * n)
    bias2 = np.where(excess > bias_threshold(diff2, noise2, n_inner, half, m), excess, 0.0)
    return np.asarray(np.sqrt(sigma**2 * float(np.sum(weights**2)) + bias2), np.float64)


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
        nan = np.full(3, np.nan)
        return Kinematics(
            nan3, nan3.copy(), nan, nan.copy(), nan.copy(), nan.copy(), nan[:0], math.nan
        )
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
    m = max(0, x.shape[0] - 2)
    se_v = _derivative_se(xg, vel, n, dt, sigma, deriv=1, m=m)
    se = _derivative_se(xg, acc, n, dt, sigma, deriv=2, m=m)
    weights = np.asarray(signal.savgol_coeffs(n, POLYORDER, deriv=2, delta=dt), np.float64)
    noise_se = np.asarray(sigma * math.sqrt(float(np.sum(weights**2))), np.float64)
    j = np.clip(np.searchsorted(t, q), 1, t.size - 1)
    near = np.minimum(np.abs(t[j] - q), np.abs(t[j - 1] - q))
    inside = (q >= t[0]) & (q <= t[-1]) & (near <= max_gap_s)
    v_q = np.stack([np.interp(q, grid, vel[:, k]) for k in range(3)], axis=1)
    a_q = np.stack([np.interp(q, grid, acc[:, k]) for k in range(3)], axis=1)
    v_q[~inside] = np.nan
    a_q[~inside] = np.nan
    return Kinematics(v_q, a_q, se, np.asarray(sigma, np.float64), se_v, noise_se, weights, dt)
