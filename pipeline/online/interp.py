"""A ring's last few per-sample results, and their value at another ring's stamp (docs/online.md
"Rings on their own electronics").

The offline forces put every other ring onto the first ring's times on the chord (I1) of
:mod:`pipeline.physics.resample` between its samples either side, else at its nearest sample
within one period (:func:`pipeline.estimation.forces.onto_reference`). Causally, the chord at a
reference time t needs the other ring's first sample after t: the estimator holds the reference
sample for two updates (two reference periods) and then evaluates the very same function on the
few samples it keeps here. A later sample that has not arrived by then is missing from the
bracket, and the nearest known sample within one period is used, as offline at a gap.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from pipeline.estimation.forces import align_to, onto_reference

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
        self._at = np.zeros(1, dtype=np.int64)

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
        one period; else NaN (:func:`pipeline.estimation.forces.onto_reference`)."""
        if self.size == 0:
            out.fill(np.nan)
            return out
        self._at[0] = t_ns
        t = self.t_ns[: self.size]
        rows = self.rows[: self.size]
        if self.size == 1:  # no bracket: the nearest rule alone
            out[:] = rows[0] if abs(int(t[0]) - t_ns) <= period_ns else np.nan
            return out
        nearest, ok = align_to(self._at, t, period_ns)
        out[:] = onto_reference(rows, self._at, t, nearest, ok, period_ns)[0]
        return out
