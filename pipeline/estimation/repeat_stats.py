"""Uncertainty of a comparison over a few repeats: the t interval of a mean and the bootstrap
interval of the improvement of one controller over another.

Pure functions over the per-trial numbers of the trials table (docs/reports.md
"trial-comparison"). With three repeats per controller, as in the example campaign and the
source's experiments, both intervals are wide; they say how far the repeats let the means be
trusted, which the mean alone does not.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from pipeline.physics.quantiles import t_ppf

FloatArray = npt.NDArray[np.float64]

#: Confidence level of every interval on the comparison figure and table.
LEVEL = 0.95
#: Enumerate every bootstrap resample when there are at most this many pairs of resamples;
#: above, draw :data:`N_RESAMPLES` at random from a fixed seed (deterministic output).
MAX_EXACT = 200_000
N_RESAMPLES = 20_000
SEED = 0


def _finite(values: Sequence[float] | FloatArray) -> FloatArray:
    v = np.asarray(values, dtype=np.float64)
    return v[np.isfinite(v)]


def t_interval(values: Sequence[float] | FloatArray, level: float = LEVEL) -> tuple[float, float]:
    """Student-t interval of the mean of ``values``: ``mean -+ t_{(1+level)/2, n-1} s / sqrt(n)``
    (s the sample standard deviation); NaN bounds for fewer than two finite values."""
    v = _finite(values)
    if v.size < 2:
        return math.nan, math.nan
    half = float(t_ppf(0.5 + level / 2, v.size - 1) * np.std(v, ddof=1) / math.sqrt(v.size))
    m = float(np.mean(v))
    return m - half, m + half


def resample_means(values: FloatArray, exact: bool, rng: np.random.Generator) -> FloatArray:
    """Means of bootstrap resamples of ``values``: all ``n**n`` of them when ``exact``, else
    :data:`N_RESAMPLES` drawn with ``rng``."""
    n = values.size
    if exact:
        idx = np.array(list(itertools.product(range(n), repeat=n)), dtype=np.int64)
    else:
        idx = rng.integers(0, n, size=(N_RESAMPLES, n))
    return np.asarray(values[idx].mean(axis=1), dtype=np.float64)


def improvement_interval(
    pid: Sequence[float] | FloatArray,
    llff: Sequence[float] | FloatArray,
    level: float = LEVEL,
) -> tuple[float, float]:
    """Percentile bootstrap interval of ``100 (mean(pid) - mean(llff)) / mean(pid)`` [%].

    Each controller's repeats are resampled on their own (the repeats are independent trials).
    With few repeats every resample pair is enumerated (the exact bootstrap distribution);
    otherwise :data:`N_RESAMPLES` pairs are drawn from :data:`SEED`. NaN bounds when either
    controller has fewer than two finite repeats.
    """
    p, q = _finite(pid), _finite(llff)
    if p.size < 2 or q.size < 2:
        return math.nan, math.nan
    exact = float(p.size) ** p.size * float(q.size) ** q.size <= MAX_EXACT
    rng = np.random.default_rng(SEED)
    mp, mq = resample_means(p, exact, rng), resample_means(q, exact, rng)
    if exact:
        mp, mq = np.repeat(mp, mq.size), np.tile(mq, mp.size)
    keep = mp != 0.0
    imp = 100.0 * (mp[keep] - mq[keep]) / mp[keep]
    lo, hi = np.quantile(imp, [0.5 - level / 2, 0.5 + level / 2])
    return float(lo), float(hi)
