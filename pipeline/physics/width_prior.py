"""The distribution of a loop width that was not identified (docs/dynamic-forces.md 2.2, U5''').

The sample width fit (docs/calibration.md W3) gives each module's width as ``raw +- se``
before the keep rule (W5) sets an unresolved one to 0. A width is never negative, so with a
flat prior on w >= 0 the width given the fit is the normal N(c, se^2) truncated to [0, inf),
N+(c, se), c the fit's centre. With alpha = -c / se and the inverse Mills ratio
lambda = phi(alpha) / (1 - Phi(alpha)) its moments are

    E[w]   = c + se lambda                                                     (U5''')
    E[w^2] = c^2 + se^2 + c se lambda

(the truncated normal's mean and its variance se^2 (1 + alpha lambda - lambda^2) plus the
mean squared). lambda = sqrt(2 / pi) / erfcx(alpha / sqrt 2) stays finite for any alpha
(erfcx the scaled complementary error function). At c = 0: E[w] = se sqrt(2 / pi),
E[w^2] = se^2. With se = 0 the width is c (its positive part) exactly.

The centre is the raw width where the fit sees the loop, and a floor where the readings'
noise hides it (:func:`hidden_width`): a Monte Carlo over the sample fit itself (six modules,
five holds, 100 Hz block means, true widths 0-4 counts, noise 0.1-4 counts rms, quantised or
not) has N+(raw, se) cover every sub-count width at or below 1.5 counts of noise (the
quantisation is dithered by the signal's own sweep: unquantised readings give the same), but
from 2 counts on the fit loses up to 0.12 sigma^2 counts of every loop (sigma the reading
noise in counts), which its SE does not see (a loop of 1 count at 3-4 counts of noise is
fitted 0 +- 0.2 counts). So c = max(raw, 0.12 sigma^2 / |s|): the floor is there and only
there.

Units: widths and SEs [Pa], noise [counts], slopes [counts/Pa].
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from scipy.special import erfcx

FloatArray = npt.NDArray[np.float64]

#: the width [counts] the readings' noise can hide from the sample fit, per count^2 of its
#: rms (U5'''): the largest mean loss raw - true of the Monte Carlo above was 0.11 sigma^2
#: counts (sigma = 1-4 counts, loops of 0.5-4 counts), rounded up
HIDDEN_PER_NOISE_SQ = 0.12


def mills_ratio(alpha: float) -> float:
    """phi(alpha) / (1 - Phi(alpha)), the inverse Mills ratio of the standard normal, finite
    for every alpha (sqrt(2 / pi) / erfcx(alpha / sqrt 2))."""
    return math.sqrt(2.0 / math.pi) / float(erfcx(alpha / math.sqrt(2.0)))


def truncated_moments(centre_pa: float, se_pa: float) -> tuple[float, float]:
    """``(E[w], E[w^2])`` [Pa, Pa^2] of a width distributed N(c, se^2) truncated to
    [0, inf) (U5'''); se <= 0 or not finite: the point max(c, 0)."""
    c = centre_pa if math.isfinite(centre_pa) else 0.0
    if not (math.isfinite(se_pa) and se_pa > 0):
        w = max(c, 0.0)
        return w, w * w
    lam = mills_ratio(-c / se_pa)
    mean = c + se_pa * lam
    mean_sq = c * c + se_pa * se_pa + c * se_pa * lam
    return max(mean, 0.0), max(mean_sq, 0.0)


def hidden_width(noise_counts: npt.ArrayLike, slope: npt.ArrayLike) -> FloatArray:
    """The width [Pa] the readings' noise hides from the sample fit (U5'''):
    :data:`HIDDEN_PER_NOISE_SQ` sigma^2 counts over |slope| (``noise_counts`` sigma the rms
    white noise of the readings the fit saw, (K,) or scalar; NaN: 0)."""
    sigma = np.nan_to_num(np.asarray(noise_counts, dtype=np.float64), nan=0.0)
    s = np.maximum(np.abs(np.asarray(slope, dtype=np.float64)), 1e-12)
    out: FloatArray = HIDDEN_PER_NOISE_SQ * sigma * sigma / s
    return out
