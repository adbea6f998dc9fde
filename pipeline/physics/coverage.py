"""Coverage statistics of stated standard errors (docs/validation.md).

For an estimate x with stated standard error s of a true value x*, the standardised error is
z = (x - x*) / s. Stated uncertainties are right when z ~ N(0, 1): |z| <= 1 holds for
68.27 % of cases and |z| <= 2 for 95.45 % (C1). The share k / n observed is given with its
Wilson score interval (C2),

    (p + q^2 / 2n +- q sqrt(p (1 - p) / n + q^2 / 4n^2)) / (1 + q^2 / n),   q = z_{1 - a/2},

which keeps its coverage near nominal for small n and p near 0 or 1, where the Wald interval
does not (Brown, Cai & DasGupta 2001, Statist. Sci. 16, 101). The rank histogram of
simulation-based calibration (Talts et al. 2018, arXiv:1804.06788) for a Gaussian statement
is the histogram of u = Phi(z) (C3): uniform when the statements are calibrated, U-shaped when
the SEs are too small, peaked when too large, tilted for a bias.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from pipeline.physics.quantiles import norm_cdf

FloatArray = npt.NDArray[np.float64]

#: nominal coverage of +-1 and +-2 standard errors for a normal error (C1)
NOMINAL = {1: math.erf(1 / math.sqrt(2)), 2: math.erf(2 / math.sqrt(2))}


def wilson(k: int, n: int, q: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval (C2) of a binomial share k / n at the normal quantile q (95 %)."""
    if n <= 0:
        return (math.nan, math.nan)
    p = k / n
    den = 1.0 + q * q / n
    mid = (p + q * q / (2 * n)) / den
    half = q * math.sqrt(p * (1 - p) / n + q * q / (4 * n * n)) / den
    return (max(mid - half, 0.0), min(mid + half, 1.0))


def standardised(estimate: npt.ArrayLike, truth: npt.ArrayLike, se: npt.ArrayLike) -> FloatArray:
    """z = (estimate - truth) / se; NaN where any is NaN or se <= 0."""
    e = np.asarray(estimate, dtype=np.float64)
    t = np.asarray(truth, dtype=np.float64)
    s = np.asarray(se, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = (e - t) / s
    return np.asarray(np.where(np.isfinite(z) & (s > 0), z, np.nan), dtype=np.float64)


def coverage(z: npt.ArrayLike, sigmas: int) -> tuple[int, int]:
    """(inside, n): how many finite z lie within +-``sigmas``."""
    a = np.asarray(z, dtype=np.float64)
    a = a[np.isfinite(a)]
    return int(np.sum(np.abs(a) <= sigmas)), int(a.size)


def rank_histogram(z: npt.ArrayLike, bins: int = 10) -> npt.NDArray[np.int64]:
    """Counts of u = Phi(z) (C3) in ``bins`` equal bins of [0, 1]."""
    a = np.asarray(z, dtype=np.float64)
    a = a[np.isfinite(a)]
    u = np.array([norm_cdf(float(x)) for x in a])
    h, _ = np.histogram(u, bins=bins, range=(0.0, 1.0))
    return np.asarray(h, dtype=np.int64)
