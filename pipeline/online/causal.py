"""Causal, constant-memory forms of the offline stages' per-module steps (docs/online.md).

Each class holds preallocated state for the K modules of one ring and advances it by one sample
in place: no array grows. The per-module state of the stepping classes is Python lists of
floats and the step is scalar arithmetic (the same IEEE operations as numpy's, so the results are
the same to the bit): with K of 2 to 12, one numpy call or one numpy scalar index costs more
than the whole arithmetic it would do. The offline forms they stand in for, and what differs,
are in docs/online.md "Causal equivalents".
"""

from __future__ import annotations

import math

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
        self._buf = [[0.0] * n_modules for _ in range(self.n)]
        self._sum = [0.0] * n_modules
        self._pos = [0] * n_modules
        self._count = [0] * n_modules
        self._mean = [math.nan] * n_modules
        self.value = np.full(n_modules, np.nan)

    def push(self, x: FloatArray, ok: BoolArray) -> FloatArray:
        """Add the readings ``x`` (K,) where ``ok``; the means (K,) (a view of the state)."""
        self.value[:] = self.push_values(x.tolist(), ok.tolist())
        return self.value

    def push_values(self, x: list[float], ok: list[bool]) -> list[float]:
        """:meth:`push` on lists; the means (a list of the state, not to be modified)."""
        n, buf, total, pos, count, mean = (
            self.n,
            self._buf,
            self._sum,
            self._pos,
            self._count,
            self._mean,
        )
        for k, use in enumerate(ok):
            if not use:
                continue
            p = pos[k]
            row = buf[p]
            if count[k] == n:
                total[k] -= row[k]
            else:
                count[k] += 1
            v = x[k]
            row[k] = v
            total[k] += v
            pos[k] = (p + 1) % n
            mean[k] = total[k] / count[k]
        return mean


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
        self._r: list[float] = (a * np.asarray(hw, dtype=np.float64)).tolist()
        self._on: list[bool] = self.active.tolist()
        self._q = [math.nan] * self.active.size
        self._removed = [0.0] * self.active.size
        self.removed = np.zeros(self.active.size)

    def step(self, m_smooth: FloatArray, ok: BoolArray) -> FloatArray:
        """Advance on the smoothed readings where ``ok``; the hysteresis removed (K,) [Pa]."""
        self.removed[:] = self.step_values(m_smooth.tolist(), ok.tolist())
        return self.removed

    def step_values(self, m_smooth: list[float], ok: list[bool]) -> list[float]:
        """:meth:`step` on lists; the hysteresis removed (a list of the state) [Pa]. The
        array :attr:`removed` is the caller's to update (:meth:`step` does)."""
        q, r, gain, removed = self._q, self._r, self._gain, self._removed
        for k, on in enumerate(self._on):
            removed[k] = 0.0
            m = m_smooth[k]
            if not (on and ok[k] and math.isfinite(m)):
                continue
            qk = q[k] if math.isfinite(q[k]) else m
            qk = min(m + r[k], max(m - r[k], qk))
            q[k] = qk
            removed[k] = -gain * (m - qk)
        return removed


class CausalLowpass:
    """The low-pass's Butterworth sections run forward only (``sosfilt``, direct form II
    transposed), one state per module: the causal stand-in for the offline zero-phase
    ``sosfiltfilt`` (pipeline.physics.lowpass). An invalid sample keeps the state."""

    def __init__(self, sections: FloatArray, n_modules: int) -> None:
        self._sos = np.asarray(sections, dtype=np.float64)
        self._coef: list[list[float]] = self._sos.tolist()
        self._z = [[[0.0, 0.0] for _ in self._coef] for _ in range(n_modules)]  # [k][s]
        self._started = [False] * n_modules
        self._y = [0.0] * n_modules
        self.out = np.zeros(n_modules)

    def step(self, x: FloatArray, ok: BoolArray) -> FloatArray:
        """Filter one sample (K,) where ``ok``; elsewhere the input passes unchanged."""
        self.out[:] = self.step_values(x.tolist(), ok.tolist())
        return self.out

    def step_values(self, x: list[float], ok: list[bool]) -> list[float]:
        """:meth:`step` on lists (a list of the state, not to be modified)."""
        out = self._y
        for k, v in enumerate(x):
            if not ok[k]:
                out[k] = v
                continue
            if not self._started[k]:  # start at rest on the first value (no step transient)
                self._settle(k, v)
                self._started[k] = True
            for (b0, b1, b2, _a0, a1, a2), z in zip(self._coef, self._z[k], strict=True):
                y = b0 * v + z[0]
                z[0] = b1 * v - a1 * y + z[1]
                z[1] = b2 * v - a2 * y
                v = y
            out[k] = v
        return out

    def _settle(self, k: int, v: float) -> None:
        """The steady state of every section for a constant input ``v``."""
        for (b0, b1, b2, _a0, a1, a2), z in zip(self._coef, self._z[k], strict=True):
            gain = (b0 + b1 + b2) / (1.0 + a1 + a2)
            y = gain * v
            z[1] = b2 * v - a2 * y
            z[0] = b1 * v - a1 * y + z[1]
            v = y


class StuckTracker:
    """A module is ``stuck`` once its reading has stayed the same for ``window_ns`` while
    another module of its ring changed (pipeline.physics.failures.stuck_mask), flagged from the
    sample where the run reaches that length on (offline flags the whole run). A gap of more
    than ``gap_periods`` sample periods (the shortest step seen) starts every run afresh."""

    def __init__(self, n_modules: int, window_s: float, gap_periods: float) -> None:
        self._window_ns = int(round(window_s * 1e9))
        self._gap = gap_periods
        self._last = [math.nan] * n_modules
        self._start_ns = [0] * n_modules
        self._others_at_start = [0] * n_modules
        self._flags = [False] * n_modules
        self._total = 0
        self._t_last = -1
        self._dt_min: float = math.inf
        self.stuck = np.zeros(n_modules, dtype=bool)

    def step(self, t_ns: int, counts: FloatArray) -> BoolArray:
        """Advance on one sample's readings (K,) (NaN: none); the stuck flags (K,)."""
        self.stuck[:] = self.step_values(t_ns, counts.tolist())
        return self.stuck

    def step_values(self, t_ns: int, counts: list[float]) -> list[bool]:
        """:meth:`step` on a list; the flags (a list of the state, not to be modified)."""
        last = self._last
        if self._t_last >= 0:
            dt = t_ns - self._t_last
            if dt > 0:
                if dt > self._gap * self._dt_min:
                    last[:] = [math.nan] * len(last)  # a gap: equal readings either side
                self._dt_min = min(self._dt_min, dt)
        self._t_last = t_ns
        for k, c in enumerate(counts):
            if math.isfinite(c) and math.isfinite(last[k]) and c != last[k]:
                self._total += 1
        total, start, others = self._total, self._start_ns, self._others_at_start
        flags = self._flags
        for k, c in enumerate(counts):
            fin = math.isfinite(c)
            if not (fin and c == last[k]):  # a new run
                start[k] = t_ns
                others[k] = total  # changes up to and at its first sample
            last[k] = c
            # others changed inside (start, now]: every change since (the module's own are 0)
            flags[k] = fin and t_ns - start[k] >= self._window_ns and total - others[k] > 0
        return flags


class History:
    """The last ``n`` attitudes (body-frame gravity g_b and height p . up) with their stamps,
    for the attitude at the instant a pressure sample was taken, t - c (offline:
    :func:`pipeline.estimation.align.shift_onto_clock`, linear between samples). A lag c < 0
    would need the future: the newest attitude stands in for it."""

    def __init__(self, n: int) -> None:
        self.n = n
        self._t = [0] * n
        self._v = [[math.nan] * 4 for _ in range(n)]  # gx, gy, gz, height
        self._size = 0
        self._head = -1
        self.out = np.full(4, np.nan)

    def push(self, t_ns: int, g_b: FloatArray, height_m: float) -> None:
        self._head = (self._head + 1) % self.n
        self._t[self._head] = int(t_ns)
        v = self._v[self._head]
        v[0], v[1], v[2] = np.asarray(g_b, dtype=np.float64).tolist()
        v[3] = float(height_m)
        self._size = min(self._size + 1, self.n)

    def at(self, t_ns: float, max_gap_ns: float) -> FloatArray:
        """g_b (3) and height at ``t_ns`` (linear between the bracketing samples, g_b
        renormalised); NaN when older than the history or across a gap over ``max_gap_ns``."""
        self.out[:] = self.values_at(t_ns, max_gap_ns)
        return self.out

    def values_at(self, t_ns: float, max_gap_ns: float) -> tuple[float, float, float, float]:
        """:meth:`at` as a tuple (gx, gy, gz, height)."""
        nan = math.nan
        i = self._head
        if self._size == 0:
            return nan, nan, nan, nan
        t, v = self._t, self._v
        if t_ns >= t[i]:
            gx, gy, gz, h = v[i]
            return gx, gy, gz, h
        for _ in range(self._size - 1):
            j = (i - 1) % self.n
            t0, t1 = t[j], t[i]
            if t0 <= t_ns:
                if t1 - t0 > max_gap_ns:
                    return nan, nan, nan, nan
                u = (t_ns - t0) / (t1 - t0)
                a, b = v[j], v[i]
                w = 1.0 - u
                x0, x1, x2 = a[0] * w + u * b[0], a[1] * w + u * b[1], a[2] * w + u * b[2]
                norm = math.sqrt(x0**2 + x1**2 + x2**2)
                return x0 / norm, x1 / norm, x2 / norm, a[3] * w + u * b[3]
            i = j
        return nan, nan, nan, nan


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
