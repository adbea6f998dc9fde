"""A module's hysteresis loop width refitted on a trial's own samples (docs/dynamic-forces.md
"Hysteresis", W7).

The calibration identifies each width from its holds and rotations (docs/calibration.md W1-W6)
and leaves it "not identified" (width 0, an upper bound) where those do not resolve it. A
trial's disturbance reverses the pressure at every module many times, and each reversal
opens the play again: the same sample fit (W3,
:func:`pipeline.estimation.hysteresis_fit.sample_widths`) runs on the trial's counts, with
the trial's static dP as the known input and the ring's low Fourier modes projected out. The
projection removes the part of the trial's dynamic field that the fit cannot tell from the
modules' offsets (the force-carrying mode 1, and mode 2 where the ring has the modules to
spare); what is left of it is the fit's residual, weighted stretch by stretch (W3').

Combination with the calibration's estimate (W7): where the calibration identified the width
(w_c, se_c) and the trial's fit has a finite SE, the two are combined by inverse variance,

    w = (w_c / se_c^2 + w_t / se_t^2) / (1 / se_c^2 + 1 / se_t^2),
    se = (1 / se_c^2 + 1 / se_t^2)^(-1/2),                                            (W7)

with the trial's estimate before its keep rule (``raw``: the keep rule would post-select it);
where the calibration did not identify it, the trial's width is used when the trial's own
keep rule (W5: +-2 SE excludes 0, at least one ADC count) keeps it; otherwise the width stays
0 and "not identified", with the smaller of the two bounds; a trial's width more than
:data:`AGREE_SIGMAS` of its SEs above the calibration's bound is not used (the trial tightens
a bound, never overturns it). Two estimates that disagree beyond their SEs (one of them has
an error it does not state) keep their inverse-variance mean, with its SE inflated by the
scale factor of :func:`scale_factor`: on the shortened example campaign (seed 0) the trial's
widths came 4-5 Pa nearer the truth than three of the calibration's (SE 0.3-0.4 Pa against
calibration misses of 2-5 Pa), so discarding the trial's would keep the worse one.

Limitation (measured, docs/dynamic-forces.md W7): the field beyond the projected modes is
not modelled, and the width's signature is small (a few Pa), so a trial whose dynamic field
has content beyond them of the width's size biases the trial's width, with an SE that does
not show it. On an 8-module ring (modes 1-3 projected, 2 directions left) with a field
within the projected modes the fit recovers 6-10 Pa widths to 0.1 Pa; with 2 Pa of mode-4
content it returns widths of 12-94 Pa with SEs of 0.5-14 Pa, which the bound guard
(above) rejects only in part; the scale factor then inflates their SE.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pipeline.estimation.hysteresis_fit import (
    SampleWidthFit,
    kept_widths,
    reading_noise,
    sample_widths,
    width_bound,
)
from pipeline.physics.fourier import design_matrix

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: Fourier modes projected out of the trial's residual at most (mode 1 always; mode 2 where
#: the ring keeps at least :data:`MIN_RESIDUAL_DOF` directions beyond them)
TRIAL_MODES = 3
#: directions of the module space the projection must leave at least
MIN_RESIDUAL_DOF = 2
#: contiguous stretches of equal time a trial is cut into: the jackknife blocks and the
#: stretches of the (W3') weights
TRIAL_BLOCKS = 10

#: ``source`` of a width: the calibration's alone, the trial's alone, both (W7), none
SOURCES = ("calibration", "trial", "combined", "none")


@dataclass(frozen=True)
class TrialWidths:
    """Widths of one ring for one trial (W7).

    Attributes:
        width_pa: the width applied (K,) [Pa] (0: not identified, no compensation).
        width_se_pa: its SE (K,) [Pa] (NaN where not identified).
        bound_pa: upper bound of a width not identified (K,) [Pa] (NaN where identified).
        trial_width_pa: the trial's own estimate before its keep rule (K,) [Pa] (NaN: not fitted).
        trial_width_se_pa: its jackknife SE (K,) [Pa].
        source: per module, one of :data:`SOURCES`.
    """

    width_pa: FloatArray
    width_se_pa: FloatArray
    bound_pa: FloatArray
    trial_width_pa: FloatArray
    trial_width_se_pa: FloatArray
    source: tuple[str, ...]


def projection_design(gamma: npt.ArrayLike, alpha: float, absolute: bool) -> FloatArray:
    """The module pattern (K, P) of the modes projected out: 1 to :data:`TRIAL_MODES`, as many
    as leave :data:`MIN_RESIDUAL_DOF` directions (at least mode 1)."""
    k = np.asarray(gamma).size
    n = TRIAL_MODES
    while n > 1 and k - design_matrix(gamma, alpha, n, absolute).shape[1] < MIN_RESIDUAL_DOF:
        n -= 1
    return design_matrix(gamma, alpha, n, absolute)


#: a trial's width more than this many of its SEs above the calibration's bound of a width it
#: did not identify is not used: the trial tightens the calibration, never overturns it
AGREE_SIGMAS = 2.0


def scale_factor(w_c: float, se_c: float, w_t: float, se_t: float) -> float:
    """The scale factor S = max(1, (chi^2 / (N - 1))^1/2) of two inconsistent width estimates
    [Pa] (N = 2, chi^2 = (w_c - w_t)^2 / (se_c^2 + se_t^2)), by which the SE of their
    inverse-variance mean is inflated [Particle Data Group, Review of Particle Physics,
    Introduction, "Averages and fits": unrecognised systematic errors of either]."""
    return max(1.0, abs(w_c - w_t) / float(np.hypot(se_c, se_t)))


def within_bound(w_t: float, se_t: float, bound_pa: float) -> bool:
    """Whether a trial's width [Pa] is consistent with the calibration's upper bound (W5):
    w_t - AGREE_SIGMAS se_t <= bound (no bound, NaN: any width)."""
    return not np.isfinite(bound_pa) or w_t - AGREE_SIGMAS * se_t <= bound_pa


def combine(
    prior_pa: FloatArray, prior_se_pa: FloatArray, prior_bound_pa: FloatArray, fit: SampleWidthFit
) -> TrialWidths:
    """The calibration's widths (0: not identified, with ``prior_bound_pa``) and a trial's
    sample fit combined (W7, module docstring)."""
    k = prior_pa.size
    w = np.zeros(k)
    se = np.full(k, np.nan)
    bound = np.full(k, np.nan)
    source: list[str] = []
    for m in range(k):
        w_c, se_c = float(prior_pa[m]), float(prior_se_pa[m])
        w_t, se_t = float(fit.raw_width_pa[m]), float(fit.width_se_pa[m])
        cal_ok = np.isfinite(w_c) and w_c > 0
        trial_ok = np.isfinite(w_t) and np.isfinite(se_t) and se_t > 0
        if cal_ok and trial_ok and np.isfinite(se_c) and se_c > 0:
            inv = 1.0 / se_c**2 + 1.0 / se_t**2
            w[m] = max((w_c / se_c**2 + w_t / se_t**2) / inv, 0.0)
            se[m] = inv**-0.5 * scale_factor(w_c, se_c, w_t, se_t)
            source.append("combined")
        elif cal_ok:
            w[m], se[m] = w_c, se_c
            source.append("calibration")
        elif fit.width_pa[m] > 0 and within_bound(w_t, se_t, float(prior_bound_pa[m])):
            w[m], se[m] = float(fit.width_pa[m]), se_t
            source.append("trial")
        else:
            own = width_bound(
                fit.width_pa[m : m + 1], fit.width_se_pa[m : m + 1], fit.raw_width_pa[m : m + 1]
            )
            cands = [b for b in (float(prior_bound_pa[m]), float(own[0])) if np.isfinite(b)]
            bound[m] = min(cands) if cands else np.nan
            source.append("none")
    return TrialWidths(w, se, bound, fit.raw_width_pa, fit.width_se_pa, tuple(source))


def trial_widths(
    t_ns: npt.NDArray[np.int64],
    counts: FloatArray,
    static_pa: FloatArray,
    gamma: npt.ArrayLike,
    alpha: float,
    absolute: bool,
    slope: FloatArray,
    prior_pa: FloatArray,
    prior_se_pa: FloatArray,
    prior_bound_pa: FloatArray,
    smooth: int = 1,
    usable: npt.NDArray[np.bool_] | None = None,
) -> TrialWidths:
    """One ring's widths for one trial: the sample fit (W3) on the trial, combined with the
    calibration's (W7).

    Args:
        t_ns: sample stamps (T,) [ns]; counts: readings (T, K) [counts] (NaN: unusable);
        static_pa: the static dP at the samples' instants (T, K) [Pa]; gamma, alpha,
        absolute: the ring's geometry (:func:`pipeline.physics.fourier.design_matrix`);
        slope: the calibration's slope (K,) [counts/Pa]; prior_pa, prior_se_pa,
        prior_bound_pa: the calibration's width, SE and bound (K,) [Pa] (width 0 or NaN:
        not identified); smooth: samples of the compensation's smoothing
        (:func:`pipeline.estimation.hysteresis_fit.compensated_counts`); usable: the
        samples whose residuals enter (T,) (None: every one with finite values).
    """
    prior = np.nan_to_num(np.asarray(prior_pa, dtype=np.float64), nan=0.0)
    start = np.where(prior > 0, prior, np.nan_to_num(np.asarray(prior_bound_pa, np.float64)))
    t = np.asarray(t_ns, dtype=np.float64)
    fit = sample_widths(
        t,
        counts,
        static_pa,
        projection_design(gamma, alpha, absolute),
        start,
        np.asarray(slope, dtype=np.float64),
        TRIAL_BLOCKS,
        smooth,
        usable,
        segments=_stretches(t),
        refit_line=False,
    )
    se = np.hypot(fit.width_se_pa, smoothed_noise_pa(counts, slope, smooth))
    fit = SampleWidthFit(kept_widths(fit.raw_width_pa, se, slope), se, fit.raw_width_pa)
    return combine(
        prior, np.asarray(prior_se_pa, np.float64), np.asarray(prior_bound_pa, np.float64), fit
    )


def smoothed_noise_pa(counts: FloatArray, slope: npt.ArrayLike, smooth: int) -> FloatArray:
    """RMS noise [Pa] of each module's reading as the compensation smooths it (K,): sigma_s.

    Of white noise sigma (:func:`pipeline.estimation.hysteresis_fit.reading_noise`) the
    smoothing's centre weight h0 leaves sigma_s^2 = h0 sigma^2 in the smoothed reading. The
    play runs on the smoothed reading, and its noise opens the play a little more than the
    pressure does: the trial's width is biased high by a fraction of sigma_s (measured
    0.1-0.3 Pa at sigma_s = 0.34 Pa, W7), which the jackknife does not see; sigma_s enters the
    trial width's SE in quadrature.
    """
    m = np.asarray(counts, dtype=np.float64) / np.asarray(slope, dtype=np.float64)[None, :]
    sigma, h0 = reading_noise(m, smooth)
    out: FloatArray = sigma * np.sqrt(min(h0, 1.0))
    return out


def _stretches(t: FloatArray) -> IntArray:
    """The stretch (0 .. TRIAL_BLOCKS - 1) of every sample: equal-time parts of the trial, as
    :func:`sample_widths` cuts its jackknife blocks."""
    rel = t - t[0]
    edges = np.linspace(0.0, float(rel[-1]) + 1e-9, TRIAL_BLOCKS + 1)
    out: IntArray = np.clip(np.searchsorted(edges, rel, side="right") - 1, 0, TRIAL_BLOCKS - 1)
    return out.astype(np.int64)
