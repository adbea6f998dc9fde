"""One topic per module -> one ring sample per instant (``module_topics``, docs/ingest.md).

A driver that publishes each module on its own topic (e.g. ``sensor_msgs/msg/FluidPressure``)
stamps the modules of one sweep nearly at once, each at its own read stagger. The ring's time
base is built from the union of every module's stamps: sorted, they are cut into groups wherever
a stamp lies more than half the median module sample period after the group's first stamp; each
group is one ring sample holding every module's value in it. A module with no sample in a group
has no value there (NaN, a "silent" sample); a module with two samples in one group keeps the
first and the other is counted as a duplicate.

The time of a ring sample must not depend on which modules arrived (a lost message at the edge
of a damaged chunk must not move it): each module's stagger ``d_k`` is the median, over the
groups every module is in (all groups when there are none), of its stamp minus the group's first
stamp, shifted so the earliest module has ``d = 0``; a group's time is the median over its
modules of ``t_k - d_k``, rounded down to whole ns. With every module present and a fixed
stagger this is the group's first stamp; with one missing it is the same instant. A declared
stagger (``read_stagger_s`` of the ring, docs/manifest.md) is used instead of the estimate:
the sample is then at the sweep's start, the instant the stagger counts from.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True)
class Merged:
    """The ring samples built from per-module streams.

    Attributes:
        t_ns: ring sample times, shape (n,), sorted [ns].
        values: module values, shape (n, K) (NaN where a module has no sample in the group).
        duplicates: per module, samples dropped because the group already had one.
        period_ns: the median module sample period used for the grouping [ns].
    """

    t_ns: IntArray
    values: FloatArray
    duplicates: tuple[int, ...]
    period_ns: float


def median_period_ns(modules: Sequence[IntArray]) -> float:
    """Median of the per-module median sample periods [ns] (0 with fewer than 2 samples)."""
    per = [float(np.median(np.diff(np.sort(t)).astype(np.float64))) for t in modules if len(t) > 1]
    per = [p for p in per if p > 0]
    return float(np.median(per)) if per else 0.0


def merge_modules(
    times: Sequence[IntArray],
    values: Sequence[FloatArray],
    stagger_ns: Sequence[float] = (),
) -> Merged:
    """Merge K per-module streams (``times[k]`` [ns], ``values[k]``) onto one time base.

    Args:
        times: per module, sample times [ns] (any order).
        values: per module, the values of those samples (same lengths).
        stagger_ns: per module, the declared read delay after the sweep's start [ns]
            (empty: estimated from the stamps).
    """
    k = len(times)
    period = median_period_ns(times)
    all_t = np.concatenate([np.asarray(t, np.int64) for t in times]) if k else np.zeros(0, np.int64)
    if all_t.size == 0:
        return Merged(np.zeros(0, np.int64), np.zeros((0, k)), (0,) * k, period)
    module = np.concatenate([np.full(len(t), j, np.int64) for j, t in enumerate(times)])
    vals = np.concatenate([np.asarray(v, np.float64) for v in values])
    order = np.lexsort((module, all_t))
    all_t, module, vals = all_t[order], module[order], vals[order]
    half = 0.5 * period if period > 0 else 0.0
    group = np.zeros(all_t.size, np.int64)
    start = int(all_t[0])
    g = 0
    for i, ti in enumerate(all_t.tolist()):  # a group is anchored at its first stamp
        if ti - start > half:
            g += 1
            start = ti
        group[i] = g
    n = g + 1
    first = np.r_[True, group[1:] != group[:-1]]
    t_first = all_t[first]
    out = np.full((n, k), np.nan)
    stamp = np.zeros((n, k), np.int64)
    dups = []
    for j in range(k):
        sel = np.flatnonzero(module == j)
        gj = group[sel]
        keep = np.r_[True, gj[1:] != gj[:-1]] if gj.size else np.zeros(0, bool)
        out[gj[keep], j] = vals[sel[keep]]
        stamp[gj[keep], j] = all_t[sel[keep]]
        dups.append(int(np.count_nonzero(~keep)))
    present = np.zeros((n, k), bool)
    for j in range(k):
        present[group[module == j], j] = True
    t_ring = _sample_times(stamp, present, t_first, stagger_ns)
    return Merged(t_ring, out, tuple(dups), period)


def _sample_times(
    stamp: IntArray,
    present: npt.NDArray[np.bool_],
    t_first: IntArray,
    stagger_ns: Sequence[float] = (),
) -> IntArray:
    """Ring sample times independent of which modules are present (module docstring) [ns].

    Args:
        stamp: (n, K) each module's stamp in each group (any value where absent) [ns].
        present: (n, K) whether the module has a sample in the group.
        t_first: (n,) each group's first stamp [ns].
        stagger_ns: (K,) declared read delays [ns], or empty (estimated).
    """
    n, k = stamp.shape
    if len(stagger_ns):
        d_ns = np.round(np.asarray(stagger_ns, np.float64)).astype(np.int64)
        return _median_estimate(stamp, present, d_ns)
    if n == 0 or k < 2:
        return t_first
    rel = (stamp - t_first[:, None]).astype(np.float64)
    full = present.all(axis=1)
    rows = full if full.any() else np.ones(n, bool)
    d = np.zeros(k)
    for j in range(k):
        col = rel[rows & present[:, j], j]
        d[j] = float(np.median(col)) if col.size else 0.0
    d -= d.min()
    # whole-ns staggers keep an exact grid exact (no float rounding of a ns-scale sum)
    return _median_estimate(stamp, present, np.round(d).astype(np.int64))


def _median_estimate(stamp: IntArray, present: npt.NDArray[np.bool_], d_ns: IntArray) -> IntArray:
    """Per group, the median over its present modules of ``stamp - d_ns`` (floor) [ns]."""
    n = stamp.shape[0]
    est: IntArray = np.where(present, stamp - d_ns[None, :], np.iinfo(np.int64).max)
    srt: IntArray = np.sort(est, axis=1)
    m = present.sum(axis=1)
    lo: IntArray = srt[np.arange(n), (m - 1) // 2]
    hi: IntArray = srt[np.arange(n), m // 2]
    out: IntArray = lo + (hi - lo) // 2
    return out  # the median of the present estimates, floor of the mean of two
