"""Causal, constant-memory forms of the offline stages' per-module steps (docs/online.md).

Each class holds preallocated state for the K modules of one ring and advances it by one sample
in place: no array grows and the hot path allocates no array (scalars aside). The offline forms
they stand in for, and what differs, are in docs/online.md "Causal equivalents".
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]


class TrailingMean:
    """Mean of each module's last ``n`` finite readings [Pa]: the causal stand-in for the
    centred Savitzky-Golay smoothing the play compensation runs on offline
    (:func:`pipeline.physics.hysteresis.smoothed`). NaN readings are skipped (they neither
    enter the window nor move it); before any reading the mean is NaN."""

    def __init__(self, n_modules: int, n: int) -> None:
        self.n = max(1, int(n))
        self._buf = np.zeros((self.n, n_modules))
        self._sum = np.zeros(n_modules)
        self._pos = np.zeros(n_modules, dtype=np.int64)
        self._count = np.zeros(n_modules, dtype=np.int64)
        self._cols = np.arange(n_modules)
        self.value = np.full(n_modules, np.nan)

    def push(self, x: FloatArray, ok: BoolArray) -> FloatArray:
        """Add the readings ``x`` (K,) where ``ok``; the means (K,) (a view of the state)."""
        for k in self._cols[ok]:
            p = self._pos[k]
            if self._count[k] == self.n:
                self._sum[k] -= self._buf[p, k]
            else:
                self._count[k] += 1
            self._buf[p, k] = x[k]
            self._sum[k] += x[k]
            self._pos[k] = (p + 1) % self.n
            self.value[k] = self._sum[k] / self._count[k]
        return self.value


class PlayInverse:
    """The play compensation (H4) of pipeline.physics.hysteresis, sample by sample.

    Per module with loop width w_k > 0 and weight b (a = 1 - b): q <- min(m_s + a r,
    max(m_s - a r, q)) with r = w / (2 b), and the hysteresis removed is h = -(b / a)(m_s - q),
    so that x = m - h. The state starts relaxed at the first reading (q = m_s), as offline;
    NaN readings leave it unchanged and remove nothing.
    """

    def __init__(self, widths_pa: FloatArray, weight: float) -> None:
        self.active = np.asarray(widths_pa, dtype=np.float64) > 0
        a = 1.0 - weight
        self._gain = weight / a if weight > 0 else 0.0
        hw = np.where(self.active, widths_pa, 0.0) / (2.0 * weight) if weight > 0 else widths_pa
        self._r = a * np.asarray(hw, dtype=np.float64)
        self._q = np.full(self.active.size, np.nan)
        self.removed = np.zeros(self.active.size)

    def step(self, m_smooth: FloatArray, ok: BoolArray) -> FloatArray:
        """Advance on the smoothed readings where ``ok``; the hysteresis removed (K,) [Pa]."""
        q, r = self._q, self._r
        self.removed.fill(0.0)
        for k in np.flatnonzero(self.active & ok & np.isfinite(m_smooth)):
            m = float(m_smooth[k])
            if not np.isfinite(q[k]):
                q[k] = m
            q[k] = min(m + r[k], max(m - r[k], q[k]))
            self.removed[k] = -self._gain * (m - q[k])
        return self.removed


class CausalLowpass:
    """The low-pass's Butterworth sections run forward only (``sosfilt``, direct form II
    transposed), one state per module: the causal stand-in for the offline zero-phase
    ``sosfiltfilt`` (pipeline.physics.lowpass). An invalid sample keeps the state."""

    def __init__(self, sections: FloatArray, n_modules: int) -> None:
        self._sos = np.asarray(sections, dtype=np.float64)
        self._z = np.zeros((self._sos.shape[0], 2, n_modules))
        self._started = np.zeros(n_modules, dtype=bool)
        self.out = np.zeros(n_modules)

    def step(self, x: FloatArray, ok: BoolArray) -> FloatArray:
        """Filter one sample (K,) where ``ok``; elsewhere the input passes unchanged."""
        np.copyto(self.out, x)
        for k in np.flatnonzero(ok):
            v = x[k]
            if not self._started[k]:  # start at rest on the first value (no step transient)
                self._settle(int(k), v)
                self._started[k] = True
            for s in range(self._sos.shape[0]):
                b0, b1, b2, _a0, a1, a2 = self._sos[s]
                z = self._z[s, :, k]
                y = b0 * v + z[0]
                z[0] = b1 * v - a1 * y + z[1]
                z[1] = b2 * v - a2 * y
                v = y
            self.out[k] = v
        return self.out

    def _settle(self, k: int, v: float) -> None:
        """The steady state of every section for a constant input ``v``."""
        for s in range(self._sos.shape[0]):
            b0, b1, b2, _a0, a1, a2 = self._sos[s]
            gain = (b0 + b1 + b2) / (1.0 + a1 + a2)
            y = gain * v
            self._z[s, 1, k] = b2 * v - a2 * y
            self._z[s, 0, k] = b1 * v - a1 * y + self._z[s, 1, k]
            v = y


class StuckTracker:
    """A module is ``stuck`` once its reading has stayed the same for ``window_ns`` while
    another module of its ring changed (pipeline.physics.failures.stuck_mask), flagged from the
    sample where the run reaches that length on (offline flags the whole run). A gap of more
    than ``gap_periods`` sample periods (the shortest step seen) starts every run afresh."""

    def __init__(self, n_modules: int, window_s: float, gap_periods: float) -> None:
        self._window_ns = int(round(window_s * 1e9))
        self._gap = gap_periods
        self._last = np.full(n_modules, np.nan)
        self._start_ns = np.zeros(n_modules, dtype=np.int64)
        self._others_at_start = np.zeros(n_modules, dtype=np.int64)
        self._own = np.zeros(n_modules, dtype=np.int64)
        self._changed = np.zeros(n_modules, dtype=bool)
        self._total = 0
        self._t_last = -1
        self._dt_min = np.inf
        self.stuck = np.zeros(n_modules, dtype=bool)

    def step(self, t_ns: int, counts: FloatArray) -> BoolArray:
        """Advance on one sample's readings (K,) (NaN: none); the stuck flags (K,)."""
        if self._t_last >= 0:
            dt = t_ns - self._t_last
            if dt > 0:
                if dt > self._gap * self._dt_min:
                    self._last.fill(np.nan)  # a gap: equal readings either side say nothing
                self._dt_min = min(self._dt_min, dt)
        self._t_last = t_ns
        fin = np.isfinite(counts)
        np.not_equal(counts, self._last, out=self._changed)
        self._changed &= fin & np.isfinite(self._last)
        n_changed = int(np.count_nonzero(self._changed))
        self._total += n_changed
        new_run = ~(fin & (counts == self._last))
        for k in np.flatnonzero(new_run):
            self._start_ns[k] = t_ns
            self._others_at_start[k] = self._total  # changes up to and at its first sample
        self._last[:] = counts
        # others changed inside (start, now]: every change since (the module's own are 0)
        np.greater_equal(t_ns - self._start_ns, self._window_ns, out=self.stuck)
        self.stuck &= fin & (self._total - self._others_at_start > 0)
        return self.stuck


class History:
    """The last ``n`` attitudes (body-frame gravity g_b and height p . up) with their stamps,
    for the attitude at the instant a pressure sample was taken, t - c (offline:
    :func:`pipeline.estimation.align.shift_onto_clock`, linear between samples). A lag c < 0
    would need the future: the newest attitude stands in for it."""

    def __init__(self, n: int) -> None:
        self.n = n
        self._t = np.zeros(n, dtype=np.int64)
        self._v = np.full((n, 4), np.nan)  # gx, gy, gz, height
        self._size = 0
        self._head = -1
        self.out = np.full(4, np.nan)

    def push(self, t_ns: int, g_b: FloatArray, height_m: float) -> None:
        self._head = (self._head + 1) % self.n
        self._t[self._head] = t_ns
        self._v[self._head, :3] = g_b
        self._v[self._head, 3] = height_m
        self._size = min(self._size + 1, self.n)

    def at(self, t_ns: float, max_gap_ns: float) -> FloatArray:
        """g_b (3) and height at ``t_ns`` (linear between the bracketing samples, g_b
        renormalised); NaN when older than the history or across a gap over ``max_gap_ns``."""
        self.out.fill(np.nan)
        i = self._head
        if self._size == 0:
            return self.out
        if t_ns >= self._t[i]:
            self.out[:] = self._v[i]
            return self.out
        for _ in range(self._size - 1):
            j = (i - 1) % self.n
            t0, t1 = self._t[j], self._t[i]
            if t0 <= t_ns:
                if t1 - t0 > max_gap_ns:
                    return self.out
                u = (t_ns - t0) / (t1 - t0)
                np.multiply(self._v[j], 1.0 - u, out=self.out)
                self.out += u * self._v[i]
                norm = float(np.sqrt(self.out[0] ** 2 + self.out[1] ** 2 + self.out[2] ** 2))
                self.out[:3] /= norm
                return self.out
            i = j
        return self.out


class QuietSums:
    """The quiet window's running sums over the M modules of all rings: each module's mean and
    the pairwise covariance of the readings sampled together, over the samples where both are
    valid, about each module's own mean (the streaming form of
    :func:`pipeline.physics.uncertainty.quiet_covariance`). Preallocated; O(M^2) a sample."""

    def __init__(self, n_modules: int) -> None:
        m = n_modules
        self._sum = np.zeros(m)
        self._xx = np.zeros((m, m))
        self._x = np.zeros((m, m))  # sum of x_i over the samples where j is valid too
        self._n = np.zeros((m, m))
        self._outer = np.zeros((m, m))

    def reset(self) -> None:
        """Forget every sample (a window that restarts)."""
        for a in (self._sum, self._xx, self._x, self._n):
            a.fill(0.0)

    def add(self, x: FloatArray, ok: FloatArray) -> None:
        """One sample: readings ``x`` (M,) [Pa], 0 where not valid, and ``ok`` (M,) 1.0 where
        valid, 0.0 elsewhere."""
        self._sum += x
        self._xx += np.outer(x, x, out=self._outer)
        self._x += np.outer(x, ok, out=self._outer)
        self._n += np.outer(ok, ok, out=self._outer)

    def count(self) -> FloatArray:
        """Valid samples per module (M,)."""
        return np.diag(self._n).copy()

    def mean(self) -> FloatArray:
        """Each module's mean (M,) [Pa] (NaN without a sample)."""
        n = self.count()
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(n > 0, self._sum / n, np.nan)

    def covariance(self) -> FloatArray:
        """Sigma (M, M) [Pa^2]: sum (x_i - m_i)(x_j - m_j) / (n_ij - 1) over the n_ij samples
        where both are valid; 0 with fewer than two (or where not finite)."""
        mean = self.mean()
        m_i, m_j = mean[:, None], mean[None, :]
        with np.errstate(invalid="ignore", divide="ignore"):
            cov = (self._xx - m_j * self._x - m_i * self._x.T + self._n * m_i * m_j) / (
                self._n - 1.0
            )
        out: FloatArray = np.where((self._n >= 2) & np.isfinite(cov), cov, 0.0)
        return out
