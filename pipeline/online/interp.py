"""A ring's last few per-sample results, and their value at another ring's stamp (docs/online.md
"Rings on their own electronics").

The offline forces put every other ring onto the first ring's times on the chord (I1) of
:mod:`pipeline.physics.resample` between its samples either side, else at its nearest sample
within one period (:func:`pipeline.estimation.forces.onto_reference`). Causally, the chord at a
reference time t needs the other ring's first sample after t: the estimator holds the reference
sample for two updates (two reference periods) and then evaluates the same rule on the few
samples it keeps here, written for one time (tests/online/test_interp.py checks it against
``onto_reference`` itself, to the bit). A later sample that has not arrived by then is missing
from the bracket, and the nearest known sample within one period is used, as offline at a gap.
"""

from __future__ import annotations

import bisect

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: samples kept per ring: the bracket of a time two reference periods back
#: (estimator.HOLD_UPDATES), for a ring sampling up to twice as fast as the reference one
HELD = 6


class Held:
    """The last :data:`HELD` rows of ``width`` values of one ring, in stamp order.

    A row is whatever the estimator needs of a sample (forces, their variances, weights); a
    row of NaN is a sample without a force. Preallocated; :meth:`push` shifts in place.
    """

    def __init__(self, width: int) -> None:
        self.t_ns = np.zeros(HELD, dtype=np.int64)
        self.rows = np.full((HELD, width), np.nan)
        self.size = 0

    def push(self, t_ns: int, row: FloatArray) -> None:
        """Add a sample stamped ``t_ns`` [ns] (after every one held) with its ``row``."""
        if self.size == HELD:
            self.t_ns[:-1] = self.t_ns[1:]
            self.rows[:-1] = self.rows[1:]
            self.size -= 1
        self.t_ns[self.size] = t_ns
        self.rows[self.size] = row
        self.size += 1

    def last_t_ns(self) -> int | None:
        """The newest stamp held [ns] (None: no sample yet)."""
        return int(self.t_ns[self.size - 1]) if self.size else None

    def at(self, t_ns: int, period_ns: float, out: FloatArray) -> FloatArray:
        """The row at ``t_ns`` [ns] into ``out``: the chord (I1) between the held samples either
        side at most two ``period_ns`` apart, both finite; else the nearest held sample within
        one period; else NaN (:func:`pipeline.estimation.forces.onto_reference` with
        :func:`pipeline.estimation.forces.align_to`, for one time: the same operations)."""
        if self.size == 0:
            out.fill(np.nan)
            return out
        t = self.t_ns[: self.size].tolist()
        rows = self.rows[: self.size]
        if self.size == 1:  # no bracket: the nearest rule alone
            out[:] = rows[0] if abs(t[0] - t_ns) <= period_ns else np.nan
            return out
        # align_to for one time: the nearer of the samples either side (searchsorted left)
        hi = min(max(bisect.bisect_left(t, t_ns), 1), self.size - 1)
        lo = hi - 1
        nearest = hi if abs(t[hi] - t_ns) < abs(t[lo] - t_ns) else lo
        near_ok = abs(t[nearest] - t_ns) <= period_ns
        # pipeline.physics.resample.brackets and chord for one time (searchsorted right)
        lo = min(max(bisect.bisect_right(t, t_ns) - 1, 0), self.size - 2)
        span = t[lo + 1] - t[lo]
        inside = t[lo] <= t_ns <= t[lo + 1] and 0 < span <= 2.0 * period_ns
        if not inside:
            out[:] = rows[nearest] if near_ok else np.nan
            return out
        w = float(t_ns - t[lo]) / float(span)
        a, z = rows[lo], rows[lo + 1]
        np.multiply(a, 1.0 - w, out=out)
        out += w * z
        use = np.isfinite(a) & np.isfinite(z)
        if not use.all():
            out[~use] = rows[nearest][~use] if near_ok else np.nan
        return out
