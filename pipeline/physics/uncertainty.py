"""Per-sample standard error of the ring and vehicle forces: linear propagation through the fit.

The Fourier fit is linear in the module readings (S(23)): for a sample whose valid modules
have the pattern p, ``F_y = w_y,p . dP_dyn`` and ``F_z = w_z,p . dP_dyn`` with the weights
``w = -pi R l`` times the b_1 (a_1) row of the pattern's pseudo-inverse (zero for invalid
modules). If the readings carry an error e with covariance Sigma(t) (all modules of all rings
stacked), the force error has variance

    Var F(t) = w(t)^T Sigma(t) w(t)                                               [N^2]

(exact for a linear map; ``tests/physics/test_uncertainty.py`` checks it by Monte Carlo). The
vehicle's weights are the rings' weights side by side, so errors shared between rings (the
attitude, the latency) add coherently.

The error of the dynamic pressure of module k, dP_dyn,k = dP_k - dP_s,k(g_b) - o_k
(:mod:`pipeline.stages.dynamic`), has these parts, assumed independent of each other:

1. **Noise** (module noise and attitude noise together): the covariance ``Sigma_q`` of dP_dyn
   over the quiet window, where the field is at rest and dP_dyn is the measurement noise:
   the ADC noise of each module and, through dP_s(g_b), the motion-capture attitude noise,
   which is shared by all modules (a full matrix, not a diagonal). dP_s is linear in g_b, so
   the attitude noise maps into the same pressure noise at every attitude.
2. **Quiet-window offset.** o_k is a mean over the window's n_q samples: error covariance
   ``V_b = r Sigma_q / n_q``, constant over the trial, with r >= 1 the batch-means inflation
   of correlated readings (:func:`batch_means_inflation`, U2'; r = 1 for white noise).
   (U2'') With a quiet window after the disturbance and the linear drift correction, the
   offset at t is ``(1 - lambda) o_b + lambda o_a``, lambda(t) = (t - t_b) / (t_a - t_b)
   between the windows' mid-times, and the after-window mean carries its own error
   ``V_a = r Sigma_q / n_a`` (both windows at rest: the same noise, n_a its samples),
   independent of the first: ``(1 - lambda)^2 V_b + lambda^2 V_a``.
   (U8) **Drift between the windows.** The line through both means is exact for a linear
   (thermal-ramp) drift; for a zero that wanders as a random walk of diffusion D_k the true
   offset departs from the line by a Brownian bridge, independent between modules. With the
   windows' means taken over their lengths tau_b, tau_a (not at their mid-times), between
   the windows exactly (the covariances D min(s, u) of the walk averaged over the windows)

       Var = D_k [T lambda (1 - lambda) - (1 - lambda)^2 tau_b / 6 - lambda^2 tau_a / 6]   (U8)

   T = t_a - t_b (:func:`drift_shape`; beyond the windows' mid-times, where the line is
   extrapolated, ``T |lambda (1 - lambda)|``, the point-window form). D_k comes from the
   measured drifts d_k, pooled over the ring: E d_k^2 = D_k (T - (tau_a + tau_b) / 6) +
   V_a,kk + V_b,kk, so ``D T = mean_k max(d_k^2 - V_a,kk - V_b,kk, 0) T / (T - (tau_a +
   tau_b) / 6)`` (:func:`walk_variance`). For a drift that is partly a ramp this is an
   upper bound: two windows cannot tell a ramp from a walk.
3. **Calibration.** With counts = offset + slope dP, errors (d_s, d_o) of slope s and offset
   give dP errors -(dP d_s + d_o) / s. The quiet-window offset o_k absorbs every constant
   part, so what survives is ``-(dP_k(t) - mean_q dP_k) d_s / s``: the offset's variance and
   the slope-offset covariance drop out, and the variance is
   ``(se_s / s)^2 (dP_k(t) - mean_q dP_k)^2``, independent between modules (separate fits).
4. **Latency.** An error d_tau of the clock offset between the pressure and motion-capture
   clocks shifts the attitude used for dP_s: ``e_k = -(d dP_s,k / dt) d_tau``, shared by all
   modules of all rings, with variance ``(d dP_s / dt)(d dP_s / dt)^T se_tau^2``.
5. **Hysteresis compensation.** Where ``dynamic`` removed a play term h_k(t) of loop width
   w_k (:mod:`pipeline.physics.hysteresis`), an error d_w of the width scales it: once the
   play is engaged h = +-b r = +-w/2, so dh = h dw / w, and after the quiet-window offset
   ``e_k = (h_k(t) - mean_q h_k) d_w / w``: variance ``(se_w / w)^2 (h_k - mean_q h_k)^2``,
   independent between modules (separate identifications). A module whose width was found
   to be zero (not compensated) but with a standard error se_w may still carry up to
   +-se_w / 2: variance ``(se_w / 2)^2``.
7. **Stamp jitter** (U9). A pressure sample stamped t but taken at t + j, j white with rms
   sigma_j, has its static part taken at the wrong attitude: ``e_k = -(d dP_s,k / dt) j``,
   shared by the modules of one set of stamps, independent between samples:
   ``sigma_j^2 (sum_k w_k d dP_s,k / dt)^2`` per group of rings sharing their stamps.
   sigma_j comes from the log's own stamps, ``1.4826 MAD(diff t) / sqrt 2``
   (:func:`stamp_jitter_s`: diff t of white jitter has variance 2 sigma_j^2; the MAD ignores
   dropouts). Where the stamps are the sampling instants themselves (a hardware-stamped
   ADC, the example campaign's simulator), the jitter costs nothing and the term is an
   upper bound; stamps cannot say which.
   (U5) Inside the dead band, though, h does not scale with w: dh/dw = -+1/2 there, so every
   module also carries ``(se_w / 2)^2``, and a width the calibration did not identify, with
   upper bound B (``hysteresis_width_bound_pa``), carries ``B^2 / 12`` instead (U5'): the
   missed width is taken as uniform on [0, B], and its engaged play moves the reading by
   +-w / 2, whose mean square is (B / 2)^2 / 3. (U5''') That prior is replaced by the fit's
   own distribution: the width N(c, se^2) truncated to w >= 0, c = B - 2 se the centre the
   bound was built on (:mod:`pipeline.physics.width_prior`), carries ``E[w^2] / 4``.
   (U5'') Both are one error: the compensation x = m + (b / a)(m_s - q), q = P_{r'}[m_s],
   r' = a w / (2 b), has q = m_s -+ r' engaged and q frozen at its last engaged value in the
   dead band, so dq / dr' = -s and dx / dw = s / 2 everywhere, s in {-1, 0, +1} the direction
   of the play's last motion (0 before it first engaged; whatever the weight b). A width
   error d_w leaves ``(d_w / 2)(s_k(t) - (1 - lambda) sbar_q,k - lambda sbar_a,k)`` after the
   offset (its means over the quiet windows, U2''), one draw per module:
   ``a_k^2 (s_k - ...)^2`` with a_k = se_w / 2 (compensated) or sqrt(E[w^2]) / 2 (not
   identified, U5'''; B / sqrt 12 under U5'), s_k that of a play of width E[w] on the
   reading. Where the error model has the state
   (:attr:`ErrorModel.hysteresis_state`) this replaces the two terms above, which counted
   the engaged error twice and gave the dead-band part a sign fixed over the trial.
6. **Unmodelled field** (U6). The fitted modes are not the whole field: the higher modes
   alias into the fitted coefficients. Taken as independent between modules with variance
   sigma_m^2(t), they add ``sigma_m^2 sum_k w_k^2``; sigma_m^2 comes from the ring's own fit
   residuals where they can see it (:mod:`pipeline.physics.model_error`), else from a prior.

**Alignment** (not a reading error): the vehicle force at a reference time t (the first
ring's sample) adds each other ring's force interpolated linearly between its samples
t_a <= t <= t_b (:mod:`pipeline.physics.resample`, (I1)), so it carries the interpolation
remainder ``sum_r (1/2) F_r'' (t - t_a)(t_b - t)`` (I2), at most (t_b - t_a)^2 / 8 |F_r''|
(below 1 mN at 200 Hz), and where a ring has no such pair (an end, a gap) its *nearest*
sample t_r, with ``(t_r - t) dF_r/dt``. A ring's own column at t carries its term. The
rates are the derivative of a local quadratic fit (Savitzky-Golay, :data:`RATE_WINDOW_S`) of
the ring's own force, whose noise over that window is negligible against the rate, and
F'' the same fit's slope of the rate. :func:`interpolation_error` gives the term; it enters
the variance as its square (a known-magnitude error of either sign, as a clock-offset bias
does). The reading errors of an interpolated sample are taken as those of the nearest
sample: the slow terms (calibration, latency, hysteresis, model) hardly differ between
neighbouring samples, and the noise of a chord, (1 - w)^2 + w^2 <= 1 times a sample's for
independent samples, is at most a sample's.

Units: pressures [Pa], forces [N], times [s].
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import numpy.typing as npt

from pipeline.physics import savgol
from pipeline.physics.forces import ring_force
from pipeline.physics.fourier import batch_fit, mask_patterns
from pipeline.physics.resample import brackets, chord

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]

#: Span of the local quadratic fit whose slope is a ring force's rate [s]: short against the
#: disturbances' periods (>= 0.4 s), long enough that the fit's noise (about
#: sigma_F sqrt(12 / n^3) / dt, 1-2 N/s at 200 Hz) is small against the rates (tens of N/s).
RATE_WINDOW_S = 0.1


def quiet_covariance(
    dp: npt.ArrayLike, valid: npt.ArrayLike, in_window: npt.ArrayLike
) -> FloatArray:
    """Covariance of the readings over the quiet window, pairwise over valid samples [Pa^2].

    Args:
        dp: dynamic pressures, shape (T, M) [Pa] (M modules of all rings).
        valid: usable samples, shape (T, M).
        in_window: samples inside the quiet window, shape (T,).

    Returns:
        Sigma_q, shape (M, M); an entry with fewer than 2 common samples is 0 (its module has
        no force weight anyway: a module without a quiet sample is invalid for the trial).
    """
    rows = np.flatnonzero(np.asarray(in_window, dtype=bool))  # the others add nothing
    x = np.asarray(dp, dtype=np.float64)[rows]
    m = np.asarray(valid, dtype=bool)[rows] & np.isfinite(x)
    w = m.astype(np.float64)
    xs = np.where(m, x, 0.0)
    n = w.T @ w  # common samples per pair
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = xs.sum(axis=0) / w.sum(axis=0)
        d = np.where(m, x - mean, 0.0)
        cov = (d.T @ d) / (n - 1.0)
    out: FloatArray = np.where(n >= 2, cov, 0.0)
    return out


#: batches of the quiet window for the offset's batch-means variance (U2')
OFFSET_BATCHES = 10


def batch_means_inflation(
    dp: npt.ArrayLike, valid: npt.ArrayLike, n_batches: int = OFFSET_BATCHES
) -> float:
    """How much more the quiet-window mean varies than white noise says (U2'), >= 1 [-].

    The offset o_k is the mean of a module's n_q quiet-window readings; ``Sigma_q / n_q``
    holds for white noise only. Readings low-passed (``processing.lowpass_hz``) or carrying
    the tank's slow motion are correlated, and the mean varies more. Batch means: split each
    module's valid readings into ``n_batches`` contiguous batches; ``var(batch means) /
    n_batches`` estimates the mean's variance whatever the correlation (batches longer than
    it). Pooled over the ring's modules (the correlation is the filter's, the same for all):

        r = sum_k var_k(batch means) / n_batches  /  sum_k s_k^2 / n_k                 (U2')

    and the offset's covariance is ``r Sigma_q / n_q`` (r below 1, i.e. anticorrelated
    readings or chance, is taken as 1: never below the white-noise value).

    Args:
        dp: quiet-window readings (T, K) [Pa].
        valid: usable readings (T, K).
        n_batches: batches per module (modules with fewer than 2 readings per batch are left
            out).
    """
    x = np.asarray(dp, dtype=np.float64)
    ok = np.asarray(valid, dtype=bool) & np.isfinite(x)
    num = den = 0.0
    for k in range(x.shape[1]):
        v = x[ok[:, k], k]
        if v.size < 2 * n_batches:
            continue
        means = np.array([b.mean() for b in np.array_split(v, n_batches)])
        num += float(means.var(ddof=1)) / n_batches
        den += float(v.var(ddof=1)) / v.size
    return max(num / den, 1.0) if den > 0 else 1.0


def quadratic_form(w: FloatArray, sigma: FloatArray) -> FloatArray:
    """w(t)^T Sigma w(t) for weights (T, M) and one covariance (M, M), shape (T,)."""
    return np.asarray(np.einsum("tk,kl,tl->t", w, sigma, w, optimize=True), dtype=np.float64)


@dataclass(frozen=True)
class ErrorModel:
    """The error sources of the stacked readings (module docstring), M modules of all rings.

    Attributes:
        sigma_q: quiet-window covariance, shape (M, M) [Pa^2].
        n_quiet: quiet-window samples per module, shape (M,) (offset error Sigma_q / n_q).
        slope_rel_se: se(slope) / slope per module, shape (M,) [-] (0 when unknown).
        dp_from_quiet: dP_k(t) - mean_q dP_k, shape (T, M) [Pa].
        static_rate: d dP_s,k / dt, shape (T, M) [Pa/s].
        latency_se_s: standard error of the clock offset [s] (0 when unknown).
        hysteresis_rel_se: se(w) / w per module, shape (M,) [-] (None: no compensation).
        hysteresis_from_quiet: h_k(t) - mean_q h_k, shape (T, M) [Pa] (None: none).
        hysteresis_floor_var: the width's dead-band term per module (U5), shape (M,)
            [Pa^2]: (se_w / 2)^2, or E[w^2] / 4 for a width not identified (U5''', B^2 / 12
            under U5').
        model_var: the unmodelled field's variance per sample and module (U6), shape (T, M)
            [Pa^2] (None: none).
        drift_frac: lambda(t) of the linear drift correction per sample, shape (T,) [-]
            (U2'', U8; None: no window after the disturbance or no linear correction, the
            offset constant).
        n_after: the after window's samples per module over the batch-means inflation,
            shape (M,) (offset error V_a = Sigma_q / n_after, U2''; None with drift_frac).
        walk_var: D_k T, the random-walk variance of each module's zero between the
            windows' mid-times, shape (M,) [Pa^2] (U8, :func:`walk_variance`).
        drift_shape: the bridge's variance per sample over D T, shape (T,) [-] (U8,
            :func:`drift_shape`; None: ``|lambda (1 - lambda)|``, windows of no length).
        jitter_s: rms stamp jitter of each module's ring, shape (M,) [s] (U9; None: none).
        jitter_group: which set of stamps each module's ring has, shape (M,) (rings on the
            same stamps share one jitter draw; None: one set).
        hysteresis_state: the play's state s_k(t) in {-1, 0, +1} per sample and module (U5'',
            :func:`pipeline.physics.hysteresis.play_state`), shape (T, M) (None: the engaged
            and dead-band terms of U5 and U5' instead). Given, it replaces both: a width error
            d_w moves the compensated reading by ``(d_w / 2) s_k(t)`` everywhere.
        hysteresis_amp: the width error's half, se_w / 2, or sqrt(E[w^2]) / 2 for a width
            not identified (U5'''), per module, shape (M,) [Pa].
        hysteresis_state_quiet, hysteresis_state_after: the mean of s_k over the quiet window
            and over the one after the disturbance, shape (M,) [-] (what the offset, or its
            line (U2''), takes out of the error; NaN after: none, the quiet window's mean).
    """

    sigma_q: FloatArray
    n_quiet: FloatArray
    slope_rel_se: FloatArray
    dp_from_quiet: FloatArray
    static_rate: FloatArray
    latency_se_s: float
    hysteresis_rel_se: FloatArray | None = None
    hysteresis_from_quiet: FloatArray | None = None
    hysteresis_floor_var: FloatArray | None = None
    model_var: FloatArray | None = None
    drift_frac: FloatArray | None = None
    n_after: FloatArray | None = None
    walk_var: FloatArray | None = None
    drift_shape: FloatArray | None = None
    jitter_s: FloatArray | None = None
    jitter_group: IntArray | None = None
    hysteresis_state: FloatArray | None = None
    hysteresis_amp: FloatArray | None = None
    hysteresis_state_quiet: FloatArray | None = None
    hysteresis_state_after: FloatArray | None = None

    @cached_property
    def has_after(self) -> bool:
        """Whether the offset is a line through two windows' means (U2'', U8)."""
        return self.drift_frac is not None and self.n_after is not None

    @cached_property
    def after_mask(self) -> FloatArray:
        """1 for modules whose offset runs on a line through both windows, else 0 (M,)."""
        n = self.n_after if self.n_after is not None else np.zeros(self.n_quiet.size)
        out: FloatArray = (np.isfinite(n) & (n > 0)).astype(np.float64)
        return out

    @cached_property
    def calibration_sq(self) -> FloatArray:
        """((dP_k - mean_q dP_k) se_s / s)^2 per sample and module, NaN as 0 [Pa^2]."""
        return scaled_square(self.dp_from_quiet, self.slope_rel_se[None, :])

    @cached_property
    def rate(self) -> FloatArray:
        """d dP_s,k / dt per sample and module, NaN as 0 [Pa/s]."""
        out: FloatArray = np.where(np.isfinite(self.static_rate), self.static_rate, 0.0)
        return out

    @cached_property
    def hysteresis_sq(self) -> FloatArray | None:
        """((h_k - mean_q h_k) se_w / w)^2 per sample and module, NaN as 0 [Pa^2]; None
        without compensation."""
        if self.hysteresis_rel_se is None or self.hysteresis_from_quiet is None:
            return None
        return scaled_square(self.hysteresis_from_quiet, self.hysteresis_rel_se[None, :])

    @cached_property
    def hysteresis_error(self) -> FloatArray | None:
        """The width's force-free error per unit draw (U5''), per sample and module (T, M)
        [Pa]: ``amp_k (s_k(t) - (1 - lambda m_k) sbar_q,k - lambda m_k sbar_a,k)``, the play
        state less what the quiet-window offset (and its line through the window after,
        U2'', m_k the module's :attr:`after_mask`) took of it; NaN as 0. None without
        :attr:`hysteresis_state`."""
        if self.hysteresis_state is None or self.hysteresis_amp is None:
            return None
        s = _finite(self.hysteresis_state)
        m = s.shape[1]
        sq = np.zeros(m) if self.hysteresis_state_quiet is None else self.hysteresis_state_quiet
        sa = (
            np.full(m, np.nan)
            if self.hysteresis_state_after is None
            else self.hysteresis_state_after
        )
        sq = _finite(sq)
        sa = np.where(np.isfinite(sa), sa, sq)
        lam = np.zeros(s.shape[0]) if self.drift_frac is None else self.drift_frac
        lam_m = (lam[:, None] if self.has_after else np.zeros((s.shape[0], 1))) * self.after_mask
        err = s - (1.0 - lam_m) * sq[None, :] - lam_m * sa[None, :]
        return _finite(err * _finite(self.hysteresis_amp)[None, :])


def scaled_square(from_quiet: FloatArray, rel_se: FloatArray) -> FloatArray:
    """(x - mean_q x)^2 (se / value)^2, NaN as 0 [Pa^2]: a reading's calibration (U3, x = dP,
    se_s / s) or engaged-play (U5, x = h, se_w / w) variance, per sample and module (any
    shape that broadcasts; the online estimator writes the same product out on Python lists
    for one sample, ``OnlineEstimator._ring_row``)."""
    part = from_quiet * rel_se
    part = np.where(np.isfinite(part), part, 0.0)
    out: FloatArray = part * part
    return out


def reading_terms(
    w: FloatArray,
    calibration_sq: FloatArray,
    rate: FloatArray,
    hysteresis_sq: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The per-sample terms of the force ``w . dP_dyn`` (module docstring 3-5), over the last
    axis: shapes (..., K) in, (...) out; the forces stage passes every sample (T, K) (the
    online estimator forms the same sums for one sample in one einsum, ``_ring_row``).

    Returns:
        the calibration variance ``sum_k w_k^2 calibration_sq_k`` (U3) [N^2], the force's
        rate through the static readings ``sum_k w_k d dP_s,k / dt`` [N/s], whose square
        times se_tau^2 is the latency variance (U4; the clock error is shared by all modules
        of all rings: a vehicle adds its rings' rates before squaring), and the engaged-play
        variance ``sum_k w_k^2 hysteresis_sq_k`` (U5) [N^2] (0 without compensation).
        ``calibration_sq``, ``hysteresis_sq``: :func:`scaled_square`; ``rate`` [Pa/s], NaN
        as 0.
    """
    w2 = w * w
    calibration = np.einsum("...k,...k->...", w2, calibration_sq)
    latency = np.einsum("...k,...k->...", w, rate)
    if hysteresis_sq is None:
        return calibration, latency, np.zeros_like(calibration)
    return calibration, latency, np.einsum("...k,...k->...", w2, hysteresis_sq)


@dataclass(frozen=True)
class ForceVariance:
    """Variance of one force [N^2] per sample, split by source, each shape (T,)."""

    noise: FloatArray
    offset: FloatArray
    calibration: FloatArray
    latency: FloatArray
    hysteresis: FloatArray
    alignment: FloatArray | None = None
    model: FloatArray | None = None
    #: The part of ``hysteresis`` that is the same at every sample of a validity pattern,
    #: the widths' dead-band and not-identified terms (U5): the flow stage removes such a
    #: constant error with the relative-flow acceleration's mean (docs/flow.md). 0 with the
    #: play's state (U5''): the width's error then follows the state, nothing of it constant.
    hysteresis_floor: FloatArray | None = None
    #: the zero's random walk between the quiet windows (U8), and the stamp jitter (U9)
    drift: FloatArray | None = None
    jitter: FloatArray | None = None

    @cached_property
    def total(self) -> FloatArray:
        """Sum of the independent parts [N^2] (made once: the column and the budget read it)."""
        out: FloatArray = (
            self.noise + self.offset + self.calibration + self.latency + self.hysteresis
        )
        for part in (self.alignment, self.model, self.drift, self.jitter):
            if part is not None:
                out = out + part
        return out


def force_rate(force: npt.ArrayLike, t_s: npt.ArrayLike, dt_s: float | None = None) -> FloatArray:
    """dF/dt [N/s] of one ring's force (T,) at its own sample times ``t_s`` [s]: slope of a
    centred quadratic fit over :data:`RATE_WINDOW_S` (gaps bridged linearly; NaN stays NaN),
    on the sample spacing ``dt_s`` (None: the median spacing of ``t_s``; a part of a trial
    passes its trial's)."""
    f = np.asarray(force, dtype=np.float64)
    t = np.asarray(t_s, dtype=np.float64)
    ok = np.isfinite(f)
    if ok.sum() < 2:
        return np.full(f.shape, np.nan)
    dt = float(np.median(np.diff(t))) if dt_s is None else dt_s
    n = max(5, int(round(RATE_WINDOW_S / dt)) | 1)
    filled = np.interp(t, t[ok], f[ok])
    # the slope of scipy's savgol_filter(..., 2, deriv=1, mode="interp"), numpy only
    rate = np.gradient(filled, t) if filled.size < n else savgol.slope(filled, n, dt)
    return np.asarray(np.where(ok, rate, np.nan), dtype=np.float64)


def alignment_error(
    force: npt.ArrayLike,
    t_ns: npt.ArrayLike,
    index: npt.ArrayLike,
    t_ref_ns: npt.ArrayLike,
    dt_s: float | None = None,
) -> FloatArray:
    """(t_r - t) dF_r/dt [N] per reference sample (module docstring, "Alignment").

    Args:
        force: the ring's force at its own samples, shape (T_r,) [N].
        t_ns: the ring's sample times, shape (T_r,) [ns].
        index: the ring sample used for each reference sample, shape (T,).
        t_ref_ns: the reference times, shape (T,) [ns].
        dt_s: the ring's sample spacing for its force rate (:func:`force_rate`).

    Where every reference sample is the ring's own (t_r = t: the first ring) the term is 0
    wherever the ring's force has a rate (NaN elsewhere), and the rate is not computed.
    """
    t = np.asarray(t_ns, dtype=np.int64)
    idx = np.asarray(index, dtype=np.int64)
    ref = np.asarray(t_ref_ns, dtype=np.int64)
    lag = t[idx] - ref
    out: FloatArray
    if not lag.any():  # the reference samples themselves (the first ring): no rate needed
        f = np.asarray(force, dtype=np.float64)
        known = np.isfinite(f)  # where force_rate gives a rate (0 * rate = 0), else NaN
        if known.sum() < 2:
            known[:] = False
        out = np.where(known[idx], 0.0, np.nan)
        return out
    rate = force_rate(force, (t - t[0]) * 1e-9, dt_s)
    out = rate[idx] * (lag * 1e-9)
    return out


def interpolation_error(
    force: npt.ArrayLike,
    t_ns: npt.ArrayLike,
    index: npt.ArrayLike,
    t_ref_ns: npt.ArrayLike,
    period_ns: float | None = None,
    dt_s: float | None = None,
) -> FloatArray:
    """The error of a ring's force at the reference times as ``forces`` takes it [N] (module
    docstring, "Alignment"): the remainder (I2) of :mod:`pipeline.physics.resample` where the
    chord applies, else :func:`alignment_error` at the nearest sample ``index``.

    Args:
        force: the ring's force at its own samples, shape (T_r,) [N].
        t_ns: the ring's sample times, shape (T_r,) [ns].
        index: the nearest ring sample of each reference sample, shape (T,).
        t_ref_ns: the reference times, shape (T,) [ns].
        period_ns: the reference period [ns] (None: the median spacing of ``t_ref_ns``; a
            part of a trial passes the whole trial's).
        dt_s: the ring's sample spacing for its force rate (:func:`force_rate`; None: the
            median of its own).
    """
    near = alignment_error(force, t_ns, index, t_ref_ns, dt_s)
    t = np.asarray(t_ns, dtype=np.int64)
    ref = np.asarray(t_ref_ns, dtype=np.int64)
    if t.size == ref.size and np.array_equal(t, ref):
        return near
    f = np.asarray(force, dtype=np.float64)
    if period_ns is not None:
        period = period_ns
    else:
        period = float(np.median(np.diff(ref))) if ref.size > 1 else float("inf")
    b = brackets(ref, t, 2.0 * period)
    _, use = chord(f, b)
    t_s = (t - t[0]) * 1e-9
    curvature = force_rate(force_rate(f, t_s, dt_s), t_s, dt_s)  # F'' [N/s^2]
    c_ref = np.where(np.isfinite(curvature[b.lo]), curvature[b.lo], curvature[b.hi])
    gap = ((ref - t[b.lo]) * 1e-9) * ((t[b.hi] - ref) * 1e-9)
    out = np.where(use, 0.5 * c_ref * gap, near)
    return np.asarray(out, dtype=np.float64)


def chord_noise_factor(weight: npt.ArrayLike, lag1: float) -> FloatArray:
    """Standard deviation of a chord (I1) of two readings with noise of unit variance and
    lag-one correlation ``lag1``, per chord weight w [-]:
    sqrt((1 - w)^2 + w^2 + 2 w (1 - w) rho_1), 1 at w = 0 or 1 (a sample itself), down to
    sqrt((1 + rho_1) / 2) midway."""
    w = np.asarray(weight, dtype=np.float64)
    rho = min(max(float(lag1), -1.0), 1.0)
    return np.asarray(np.sqrt((1 - w) ** 2 + w**2 + 2 * w * (1 - w) * rho), dtype=np.float64)


def lag1_correlation(x: npt.ArrayLike, valid: npt.ArrayLike) -> float:
    """Lag-one autocorrelation of the readings ``x`` (T, K) where ``valid`` (both samples of a
    pair), pooled over modules after removing each module's mean (0 without pairs)."""
    a = np.asarray(x, dtype=np.float64)
    ok = np.asarray(valid, dtype=bool) & np.isfinite(a)
    if a.shape[0] < 3:
        return 0.0
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(ok, a, 0.0).sum(axis=0) / ok.sum(axis=0)
    d = np.where(ok, a - mean, 0.0)
    pair = ok[1:] & ok[:-1]
    num = float((d[1:] * d[:-1])[pair].sum())
    den = float(0.5 * ((d[1:] ** 2)[pair].sum() + (d[:-1] ** 2)[pair].sum()))
    return num / den if den > 0 else 0.0


def force_variance(
    w: FloatArray,
    model: ErrorModel,
    alignment_n: FloatArray | None = None,
    pattern: IntArray | None = None,
    columns: slice | None = None,
    noise_scale: FloatArray | None = None,
) -> ForceVariance:
    """Variance of the force ``w(t) . dP_dyn(t)`` from each source (module docstring).

    Args:
        w: force weights per sample and module, shape (T, M) [N/Pa] (0 for unused modules;
            NaN rows, i.e. samples without a force, give NaN); with ``pattern``, one row per
            distinct weight vector, shape (P, M).
        model: the error sources.
        alignment_n: the force's alignment error per sample, shape (T,) [N]
            (:func:`alignment_error`, summed over rings for the vehicle; None: none).
        pattern: the row of ``w`` of each sample, shape (T,) (None: ``w`` is per sample).
            The noise and offset terms depend on the weights alone, so they are evaluated
            once per distinct row; the others per sample.
        columns: the modules where ``w`` can be nonzero (a ring's own; None: all): the
            per-sample terms are summed over these alone.
        noise_scale: per sample and module, the factor of a reading's noise (T, M) (the
            chord of an interpolated ring, :func:`chord_noise_factor`; None: 1): the noise
            term is then evaluated per sample.
    """
    nan_p: BoolArray = np.asarray(~np.isfinite(w).all(axis=1))
    w = np.where(np.isfinite(w), w, 0.0)
    cols = slice(None) if columns is None else columns
    noise = quadratic_form(w, model.sigma_q)
    cov_b = _offset_cov(model.sigma_q, model.n_quiet)
    offset = quadratic_form(w, cov_b)
    offset_after = cross = drifting = None
    if model.has_after and model.n_after is not None:
        # modules without a drift line (no after-window sample) keep o_b all trial: with
        # m their mask, the offset's error is (w - lambda w m) e_b + lambda (w m) e_a
        wm = w * model.after_mask[None, :]
        offset_after = quadratic_form(wm, _offset_cov(model.sigma_q, model.n_after))
        cross = np.einsum("tk,kl,tl->t", w, cov_b, wm, optimize=True)
        drifting = quadratic_form(wm, cov_b)
    nan = nan_p
    w_all = w
    w = w[:, cols]
    if pattern is not None:
        noise, offset, nan, w = noise[pattern], offset[pattern], nan_p[pattern], w[pattern]
        if offset_after is not None and cross is not None and drifting is not None:
            offset_after, cross, drifting = offset_after[pattern], cross[pattern], drifting[pattern]
    drift = None
    if offset_after is not None and cross is not None and drifting is not None:
        lam = model.drift_frac if model.drift_frac is not None else np.zeros(offset.size)
        offset = offset - 2.0 * lam * cross + lam**2 * (drifting + offset_after)  # (U2'')
        if model.walk_var is not None:  # (U8)
            walk = np.where(np.isfinite(model.walk_var[cols]), model.walk_var[cols], 0.0)
            shape = np.abs(lam * (1.0 - lam)) if model.drift_shape is None else model.drift_shape
            drift = shape * ((w * w) @ walk)
    if noise_scale is not None:
        w_t = w_all if pattern is None else w_all[pattern]
        noise = quadratic_form(w_t * noise_scale, model.sigma_q)
    w2 = w * w
    jitter = None
    if model.jitter_s is not None:  # (U9): one draw per sample and set of stamps
        rate_w = w * model.rate[:, cols]
        sj = np.where(np.isfinite(model.jitter_s[cols]), model.jitter_s[cols], 0.0)
        groups = (
            np.zeros(sj.size, np.int64) if model.jitter_group is None else model.jitter_group[cols]
        )
        jitter = np.zeros(w.shape[0])
        for g in np.unique(groups):
            sel = groups == g
            jitter = jitter + (rate_w[:, sel].sum(axis=1) * float(np.max(sj[sel]))) ** 2
    h_sq = model.hysteresis_sq
    calibration, lat, hyst = reading_terms(
        w,
        model.calibration_sq[:, cols],
        model.rate[:, cols],
        None if h_sq is None else h_sq[:, cols],
    )
    latency = lat**2 * model.latency_se_s**2
    hyst_floor = np.zeros(w.shape[0])
    h_err = model.hysteresis_error
    if h_err is not None:  # (U5''): one term, the state's; no part constant in time
        he = h_err[:, cols]
        hyst = np.einsum("tk,tk->t", w2, he * he)
    elif model.hysteresis_floor_var is not None:
        floor = model.hysteresis_floor_var[cols]
        hyst_floor = w2 @ np.where(np.isfinite(floor), floor, 0.0)
        hyst = hyst + hyst_floor

    def out(v: npt.ArrayLike) -> FloatArray:
        return np.where(nan, np.nan, np.asarray(v, dtype=np.float64))

    align = None
    if alignment_n is not None:
        a = np.asarray(alignment_n, dtype=np.float64)
        align = out(np.where(np.isfinite(a), a * a, 0.0))
    unmodelled = None
    if model.model_var is not None:
        mv = model.model_var[:, cols]
        unmodelled = out(np.einsum("tk,tk->t", w2, np.where(np.isfinite(mv), mv, 0.0)))
    return ForceVariance(
        out(noise),
        out(offset),
        out(calibration),
        out(latency),
        out(hyst),
        align,
        unmodelled,
        out(hyst_floor),
        None if drift is None else out(drift),
        None if jitter is None else out(jitter),
    )


def constant_sensitivities(
    w: FloatArray,
    model: ErrorModel,
    rows: IntArray,
    pattern: IntArray | None = None,
) -> FloatArray:
    """Signed force error per unit draw of each constant parameter (U7') at the samples
    ``rows``, shape (len(rows), P) [N]: the force error is ``S @ c`` with c ~ N(0, I), one c
    per trial, so ``sum_p S[t, p]^2`` is the per-sample variance of the offset, calibration,
    latency and hysteresis terms of :func:`force_variance` (and of the drift's, but for its
    :func:`bridge_remainder`), and a trial's mean or RMS takes
    ``mean_t S[t, p]`` and ``mean_t F S[t, p]`` (:mod:`pipeline.physics.trial_summary`),
    keeping each error's sign over the trial instead of adding the per-sample SEs.

    Columns (docs/dynamic-forces.md 2.2, U7'):

    - quiet-window offset: ``w(t) L`` with ``L L^T = Sigma_q / n_q`` (M columns: the offset
      error vector is one draw for the trial); with a window after (U2'') ``(1 - lambda)``
      times these and ``lambda w(t) L_a``, ``L_a L_a^T = Sigma_q / n_a`` (M more), and the
      drift's bridge (U8) ``phi_n(lambda) w_k(t) sqrt(D_k T)`` for its first
      :data:`BRIDGE_TERMS` Karhunen-Loeve terms (:func:`bridge_terms`, M each; the rest,
      :func:`bridge_remainder`, is the summary's slowly varying kind);
    - calibration: ``w_k(t) (dP_k(t) - mean_q dP_k) se_s,k / s_k`` per module;
    - latency: ``sum_k w_k(t) d dP_s,k/dt se_tau`` (one column, shared by all modules);
    - hysteresis (U5''): ``w_k(t) a_k (s_k(t) - (1 - lambda) sbar_q,k - lambda sbar_a,k)``
      per module (:attr:`ErrorModel.hysteresis_error`: the width error times the play's
      state, which changes sign with every swing); without the state (U5, U5'),
      ``w_k(t) (h_k(t) - mean_q h_k) se_w,k / w_k`` and the dead-band or not-identified term
      ``w_k(t) sqrt(floor_k)`` per module, its sign fixed over the trial.

    Args:
        w: force weights, (T, M) [N/Pa], or with ``pattern`` one row per pattern (P, M).
        model: the error sources.
        rows: the samples wanted (indices into T).
        pattern: the row of ``w`` of each sample (T,) (None: ``w`` is per sample).
    """
    r = np.asarray(rows, dtype=np.int64)
    wt = w[pattern[r]] if pattern is not None else w[r]
    wt = np.where(np.isfinite(wt), wt, 0.0)
    before = wt @ _root(_offset_cov(model.sigma_q, model.n_quiet))
    drift: list[FloatArray] = []
    if model.has_after and model.drift_frac is not None and model.n_after is not None:
        lam = model.drift_frac[r][:, None]
        wm = wt * model.after_mask[None, :]
        # (U2''): the two windows' errors, one draw each (modules without a line keep o_b)
        before = (wt - lam * wm) @ _root(_offset_cov(model.sigma_q, model.n_quiet))
        drift.append(lam * (wm @ _root(_offset_cov(model.sigma_q, model.n_after))))
        if model.walk_var is not None:  # (U8): the bridge's first BRIDGE_TERMS KL terms
            amp = wt * np.sqrt(_finite(model.walk_var))[None, :]
            phi = bridge_terms(model.drift_frac[r])
            # sized explicitly: a chunk may hold no sample (forces in chunks, a long trial)
            drift.append(
                (phi[:, :, None] * amp[:, None, :]).reshape(r.size, phi.shape[1] * amp.shape[1])
            )
    parts = [
        before,
        *drift,
        wt * _finite(model.dp_from_quiet[r] * model.slope_rel_se[None, :]),
        (np.einsum("tk,tk->t", wt, model.rate[r]) * model.latency_se_s)[:, None],
    ]
    h_err = model.hysteresis_error
    if h_err is not None:  # (U5''): the width error times the play's state, one per module
        parts.append(wt * h_err[r])
        return np.asarray(np.hstack(parts), dtype=np.float64)
    if model.hysteresis_rel_se is not None and model.hysteresis_from_quiet is not None:
        parts.append(wt * _finite(model.hysteresis_from_quiet[r] * model.hysteresis_rel_se))
    if model.hysteresis_floor_var is not None:
        floor = np.where(np.isfinite(model.hysteresis_floor_var), model.hysteresis_floor_var, 0.0)
        parts.append(wt * np.sqrt(floor)[None, :])
    return np.asarray(np.hstack(parts), dtype=np.float64)


#: Karhunen-Loeve terms of the drift's Brownian bridge kept as constant parameters (U8): the
#: bridge B(lambda) = sqrt(D T) sum_n sqrt(2) sin(n pi lambda) / (n pi) Z_n, Z_n ~ N(0, 1);
#: eight terms hold 93 % of its per-sample variance and all but 3e-4 of its mean's, the
#: rest (:func:`bridge_remainder`) is taken as slowly varying
BRIDGE_TERMS = 8


def bridge_terms(lam: npt.ArrayLike, n_terms: int = BRIDGE_TERMS) -> FloatArray:
    """sqrt(2) sin(n pi lambda) / (n pi), n = 1..n_terms, per sample (T, n_terms) [-]: the
    Karhunen-Loeve functions of a unit Brownian bridge on [0, 1] (lambda clipped to it), whose
    squares sum to lambda (1 - lambda) as n_terms grows (U8)."""
    x = np.clip(np.asarray(lam, dtype=np.float64), 0.0, 1.0)
    n = np.arange(1, n_terms + 1, dtype=np.float64)
    out: FloatArray = np.sqrt(2.0) * np.sin(np.pi * n[None, :] * x[:, None]) / (np.pi * n)
    return out


def bridge_remainder(lam: npt.ArrayLike, n_terms: int = BRIDGE_TERMS) -> FloatArray:
    """The share of the drift's per-sample variance |lambda (1 - lambda)| D T that the first
    ``n_terms`` Karhunen-Loeve terms leave out, per sample (T,) [-] in [0, 1] (1 outside
    the windows' mid-times, where the line is extrapolated)."""
    x = np.asarray(lam, dtype=np.float64)
    full = np.abs(x * (1.0 - x))
    kept = np.sum(bridge_terms(x, n_terms) ** 2, axis=1)
    inside = (x > 0.0) & (x < 1.0) & (full > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        share = np.where(inside, 1.0 - kept / full, 1.0)
    out: FloatArray = np.clip(share, 0.0, 1.0)
    return out


def walk_variance(
    drift_pa: npt.ArrayLike,
    v_before: npt.ArrayLike,
    v_after: npt.ArrayLike,
    lengths: tuple[float, float] = (0.0, 0.0),
) -> float:
    """D T [Pa^2] of one ring (U8): the mean over its modules with a measured drift d_k of
    max(d_k^2 - V_b,kk - V_a,kk, 0), the drift's excess over the noise of the two windows'
    means, times T / (T - (tau_b + tau_a) / 6) (0 without any drift).

    Args:
        drift_pa: d_k per module [Pa] (NaN: none).
        v_before, v_after: the windows' offset variances V_b,kk, V_a,kk per module [Pa^2].
        lengths: (tau_b, tau_a) / T, the windows' lengths over their mid-times' distance.
    """
    d = np.asarray(drift_pa, dtype=np.float64)
    excess = d * d - np.asarray(v_before, dtype=np.float64) - np.asarray(v_after, np.float64)
    ok = np.isfinite(excess)
    if not ok.any():
        return 0.0
    return float(np.mean(np.clip(excess[ok], 0.0, None))) / (1.0 - sum(lengths) / 6.0)


#: batches per quiet window and largest lag of :func:`window_diffusion`'s variogram (U8')
WALK_BATCHES = 10
WALK_MAX_LAG = 5


def window_diffusion(
    windows: Sequence[tuple[npt.ArrayLike, npt.ArrayLike]],
    dt_s: float,
    n_batches: int = WALK_BATCHES,
    max_lag: int = WALK_MAX_LAG,
) -> tuple[float, float]:
    """The zeros' diffusion D [Pa^2/s] seen inside the quiet windows, and its standard error
    (U8'): what tells a walk from a ramp, which two windows' means cannot.

    Each module's valid readings of one window are split into ``n_batches`` contiguous
    batches of length tau; for a random walk of diffusion D (Var = D t) the batch means m_j
    have ``Var(m_{j+L} - m_j) = c + D tau (L - 1/3)`` for L >= 1 (the walk's covariance
    D min(s, u) averaged over two batches L tau apart), c = 2 var(noise mean), whatever the
    noise's correlation within a batch. A linear drift rho adds (rho tau L)^2 only, a few
    1e-3 Pa^2 for the rates a quiet window holds. The least-squares slope in L - 1/3 of the
    lag's mean squared difference (lags 1..``max_lag``) over tau is one estimate of D per
    module and window; their mean is D and their spread over sqrt(count) its SE (NaN with
    fewer than two estimates).

    Args:
        windows: (readings (n, K) [Pa], valid (n, K)) of each window (a ring's quiet window,
            the one after the disturbance).
        dt_s: sample spacing [s].
        n_batches: batches per module and window.
        max_lag: largest lag L of the fit (below ``n_batches``).
    """
    est: list[float] = []
    lags = np.arange(1, min(max_lag, n_batches - 1) + 1)
    x = lags - 1.0 / 3.0
    for dp, ok in windows:
        d = np.asarray(dp, dtype=np.float64)
        use = np.asarray(ok, dtype=bool) & np.isfinite(d)
        for k in range(d.shape[1]):
            v = d[use[:, k], k]
            if v.size < 2 * n_batches or lags.size < 2:
                continue
            tau = v.size * dt_s / n_batches
            m = np.array([b.mean() for b in np.array_split(v, n_batches)])
            g = np.array([np.mean((m[lag:] - m[:-lag]) ** 2) for lag in lags])
            slope = float(np.polyfit(x, g, 1)[0])
            est.append(slope / tau)
    if len(est) < 2:
        return math.nan, math.nan
    e = np.asarray(est)
    return float(e.mean()), float(e.std(ddof=1) / math.sqrt(e.size))


def walk_cap(diffusion: float, se: float, span_s: float, k: float = 1.0) -> float:
    """Upper bound on D T [Pa^2] from the windows' own diffusion (U8'): (D + k se)^+ T, the
    one-sided 84 % bound for k = 1 (inf where the windows could not say: the drifts' value,
    :func:`walk_variance`, stands). k = 1, not 2: on a walk the cap then binds no more often
    than the drifts' own chance error (``tests/physics/test_uncertainty_walk_cap.py``: the
    trial mean's +-2 SE 0.905 capped, 0.91 not), while k = 2 leaves a ramp's trial mean at a z
    spread of 0.29 (k = 1: 0.50, uncapped 0.14)."""
    if not (math.isfinite(diffusion) and math.isfinite(se)):
        return math.inf
    return max(diffusion + k * se, 0.0) * span_s


def drift_shape(lam: npt.ArrayLike, lengths: tuple[float, float]) -> FloatArray:
    """The drift's variance over D T per sample (U8) [-]: between the windows
    ``lambda (1 - lambda) - (1 - lambda)^2 tau_b / 6 T - lambda^2 tau_a / 6 T`` (never below
    0), beyond their mid-times ``|lambda (1 - lambda)|``.

    Args:
        lam: lambda per sample (T,).
        lengths: (tau_b, tau_a) / T.
    """
    x = np.asarray(lam, dtype=np.float64)
    inside = x * (1 - x) - (1 - x) ** 2 * lengths[0] / 6.0 - x**2 * lengths[1] / 6.0
    out: FloatArray = np.where((x > 0) & (x < 1), np.clip(inside, 0.0, None), np.abs(x * (1 - x)))
    return out


#: width of the stamp-spacing histogram bins of :func:`stamp_jitter_s` [ns] (the chunked
#: forces stage has its spacings in such bins, pipeline/io/dynamic_chunks.py)
JITTER_BIN_NS = 1000


def spacing_histogram(t_ns: npt.ArrayLike, bin_ns: int = JITTER_BIN_NS) -> dict[int, int]:
    """How many stamp spacings fall in each ``bin_ns`` bin (bin index -> count)."""
    d = np.diff(np.asarray(t_ns, dtype=np.int64)) // bin_ns
    keys, counts = np.unique(d, return_counts=True)
    return {int(k): int(c) for k, c in zip(keys, counts, strict=True)}


def stamp_jitter_s(bins: dict[int, int], bin_ns: int = JITTER_BIN_NS) -> float:
    """rms jitter sigma_j of a stream's stamps [s] from the histogram of their spacings (U9):
    white jitter gives spacings of variance 2 sigma_j^2, so sigma_j = 1.4826 MAD / sqrt 2
    (the median absolute deviation from the median spacing, robust to dropouts), from the
    bins' centres (resolution ``bin_ns``; 0 with fewer than three spacings)."""
    if sum(bins.values()) < 3:
        return 0.0
    keys = np.array(sorted(bins), dtype=np.float64)
    counts = np.array([bins[int(k)] for k in keys], dtype=np.float64)
    centre = (keys + 0.5) * bin_ns
    med = _weighted_median(centre, counts)
    mad = _weighted_median(np.abs(centre - med), counts)
    return 1.4826 * mad / math.sqrt(2.0) * 1e-9


def _weighted_median(x: FloatArray, counts: FloatArray) -> float:
    """The median of values ``x`` each repeated ``counts`` times (the lower middle one)."""
    order = np.argsort(x, kind="stable")
    c = np.cumsum(counts[order])
    return float(x[order][int(np.searchsorted(c, 0.5 * c[-1]))])


def _offset_cov(sigma_q: FloatArray, n: FloatArray) -> FloatArray:
    """Sigma_q / sqrt(n n^T): the covariance of the window means of n samples (NaN as 0)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        out = sigma_q / np.sqrt(np.outer(n, n))
    res: FloatArray = np.where(np.isfinite(out), out, 0.0)
    return res


def _root(cov: FloatArray) -> FloatArray:
    """L with L L^T = cov (symmetric square root; negative eigenvalues as 0)."""
    lam, vec = np.linalg.eigh(0.5 * (cov + cov.T))
    out: FloatArray = vec * np.sqrt(np.clip(lam, 0.0, None))[None, :]
    return out


def _finite(x: FloatArray) -> FloatArray:
    """``x`` with NaN and inf as 0 (an unknown part adds nothing, as in the variances)."""
    out: FloatArray = np.where(np.isfinite(x), x, 0.0)
    return out


def force_weights(
    valid: npt.ArrayLike,
    gamma: npt.ArrayLike,
    alpha: float,
    max_modes: int,
    min_modules: int,
    mode_rule: str,
    radius_m: float,
    segment_length_m: float,
    absolute: bool = False,
) -> tuple[FloatArray, FloatArray]:
    """Weights (w_y, w_z), each (T, K) [N/Pa], of one ring's force on its module readings.

    ``absolute``: one-port modules, whose fit has the a_0 column too.

    Obtained from :func:`pipeline.physics.fourier.batch_fit` and
    :func:`pipeline.physics.forces.ring_force` themselves, fed the unit reading of each module
    in turn with the trial's validity mask: the fit is linear, so this is exactly the map the
    forces stage applies (one model of the physics). The weights depend on a sample's mask
    alone, so the fit runs once on the K unit readings of each distinct mask
    (:func:`pipeline.physics.fourier.mask_patterns`). Rows of samples without a fit are NaN.
    """
    m = np.asarray(valid, dtype=bool)
    k = m.shape[1]
    patterns, inverse = mask_patterns(m)
    n_p = patterns.shape[0]
    unit = np.tile(np.eye(k), (n_p, 1))  # row p * K + j: module j's unit reading
    fit = batch_fit(
        unit,
        np.repeat(patterns, k, axis=0),
        gamma,
        alpha,
        max_modes,
        min_modules,
        mode_rule=mode_rule,
        absolute=absolute,
    )
    fy, fz = ring_force(fit.coefficients, radius_m, segment_length_m)
    return fy.reshape(n_p, k)[inverse], fz.reshape(n_p, k)[inverse]
