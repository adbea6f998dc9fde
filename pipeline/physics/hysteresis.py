"""Pressure-history hysteresis of a sensor module: a Prandtl-Ishlinskii play model and its inverse.

One model serves the simulator (:mod:`pipeline.sim.recording`) and the compensation in the
``dynamic`` stage. A module's diaphragm reading m [Pa] of the applied pressure difference x(t)
[Pa] is (docs/synth.md "Tank imperfections", docs/dynamic-forces.md "Hysteresis")

    m = x + b (P_r[x] - x) = a x + b P_r[x],        a = 1 - b,                       (H1)

with P_r the play (backlash) operator of half-width r [Pa] [Krasnosel'skii & Pokrovskii 1989;
Brokate & Sprekels 1996, ch. 2]:

    p(t) = min(x(t) + r, max(x(t) - r, p(t-)))                                        (H2)

Inside the dead band (|x - p| < r) the reading moves with slope a; once the play is engaged,
with slope 1 and lagging by b r. The loop width (rising minus falling branch at one x) is

    w = 2 b r.                                                                        (H3)

Because a > 0 the model is invertible in closed form: the inverse is again a play model, on
the reading, with half-width r' = a r and the same state (p = q at every instant),

    x = m / a - (b / a) P_{r'}[m],                                                    (H4)

so a reading can be compensated sample by sample once w and b are known. Written as
x = m + (b / a)(m - P_{r'}[m]), the correction is a function of the reading's history alone;
for noisy readings :func:`compensate` can evaluate that correction on a smoothed m (a
centred quadratic Savitzky-Golay fit; the noise then passes with gain 1 instead of the dead
band's 1 / a). A test checks (H4) against (H1) on random histories. Both start from a
relaxed state, p(0) = x(0) (the module has rested at a constant pressure for minutes before
a log; docs/synth.md), i.e. q(0) = m(0).
NaN samples (no reading) leave the state unchanged.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from pipeline.physics import savgol

FloatArray = npt.NDArray[np.float64]

#: The model's weight b (H1) that the pipeline assumes when it identifies a module's loop width
#: and compensates it: the shape of the loop (slope 1/2 inside the dead band), not fitted; the
#: example campaign's modules use the same value (pipeline/data/tank_imperfections.toml).
PLAY_WEIGHT = 0.5


#: columns up to which :func:`play` runs chunked (:func:`_play_chunked`); wider arrays amortise
#: the per-sample step of the plain recursion, which then needs less memory traffic
CHUNKED_MAX_COLUMNS = 32


def play(
    x: npt.ArrayLike, half_width: npt.ArrayLike, p0: npt.ArrayLike | None = None
) -> FloatArray:
    """Play operator (H2) of ``x`` (T, K) [Pa] with half-widths (K,) [Pa]; state starts at p0.

    ``p0`` defaults to the first finite sample of each column (a relaxed start). NaN inputs
    keep the state (and give NaN outputs).
    """
    xa = np.asarray(x, dtype=np.float64)
    if xa.ndim == 1:
        return play(xa[:, None], np.atleast_1d(half_width), p0)[:, 0]
    r = np.broadcast_to(np.asarray(half_width, dtype=np.float64), (xa.shape[1],))
    if p0 is None:
        finite = np.isfinite(xa)
        first = np.argmax(finite, axis=0)
        start = xa[first, np.arange(xa.shape[1])]
        p = np.where(finite.any(axis=0), start, 0.0).astype(np.float64)
    else:
        p = np.array(np.broadcast_to(np.asarray(p0, dtype=np.float64), (xa.shape[1],)))
    lo = xa - r
    hi = xa + r
    if not np.isfinite(p).all() or xa.shape[1] > CHUNKED_MAX_COLUMNS:
        out = _play_loop(p, lo, hi)
    else:
        out = _play_chunked(p, lo, hi)
    out[~np.isfinite(xa)] = np.nan
    return out


def _play_loop(p: FloatArray, lo: FloatArray, hi: FloatArray) -> FloatArray:
    """(H2) sample by sample (the reference; used when a start state is not finite)."""
    out = np.empty_like(lo)
    if not lo.shape[0]:
        return out
    fmin, fmax = np.fmin, np.fmax
    fmin(fmax(p, lo[0]), hi[0], out=out[0])  # NaN bounds leave p unchanged
    for t in range(1, lo.shape[0]):
        row = out[t]
        fmax(out[t - 1], lo[t], out=row)
        fmin(row, hi[t], out=row)
    return out


def _play_chunked(p0: FloatArray, lo: FloatArray, hi: FloatArray) -> FloatArray:
    """(H2) in about 2 sqrt(T) vectorised steps instead of T, with the same result bit for bit.

    One step of (H2) is the clamp f_t(p) = min(max(p, lo_t), hi_t), and two clamps compose
    into one: f_2(f_1(p)) = min(max(p, f_2(lo_1)), f_2(hi_1)). The log is cut into chunks of
    L samples; the prefix compositions inside every chunk are built in L steps over all chunks
    at once, the state entering each chunk follows chunk by chunk, and every sample is then
    one clamp of its chunk's entering state. Minima and maxima only select among their
    arguments, so every output is the value the sample-by-sample recursion gives. A NaN bound
    leaves the state unchanged, as -inf / +inf does.
    """
    n_t, n_k = lo.shape
    if n_t == 0:
        return np.empty_like(lo)
    size = max(1, int(math.isqrt(n_t)))
    n_c = -(-n_t // size)
    pad = n_c * size - n_t
    lo_c = np.concatenate([np.nan_to_num(lo, nan=-np.inf), np.full((pad, n_k), -np.inf)])
    hi_c = np.concatenate([np.nan_to_num(hi, nan=np.inf), np.full((pad, n_k), np.inf)])
    # (L, chunks, K): step j of every chunk is one contiguous slab
    lo_c = np.ascontiguousarray(lo_c.reshape(n_c, size, n_k).transpose(1, 0, 2))
    hi_c = np.ascontiguousarray(hi_c.reshape(n_c, size, n_k).transpose(1, 0, 2))
    fmin, fmax = np.minimum, np.maximum
    new_lo, new_hi = np.empty((n_c, n_k)), np.empty((n_c, n_k))
    for j in range(1, size):  # prefix compositions f_j o ... o f_0 within each chunk
        lo_j, hi_j = lo_c[j], hi_c[j]
        fmin(fmax(lo_c[j - 1], lo_j, out=new_lo), hi_j, out=new_lo)
        fmin(fmax(hi_c[j - 1], lo_j, out=new_hi), hi_j, out=new_hi)
        lo_j[...], hi_j[...] = new_lo, new_hi
    enter = np.empty((n_c, n_k))
    p = np.asarray(p0, dtype=np.float64)
    for c in range(n_c):
        enter[c] = p
        p = fmin(fmax(p, lo_c[-1, c]), hi_c[-1, c])
    out = fmin(fmax(enter[None, :, :], lo_c), hi_c).transpose(1, 0, 2).reshape(n_c * size, n_k)
    return np.ascontiguousarray(out[:n_t])


def half_width(loop_width_pa: npt.ArrayLike, weight: float) -> FloatArray:
    """Play half-width r = w / (2 b) (H3) [Pa] of loop widths ``w`` [Pa] and weight ``b``."""
    return np.asarray(loop_width_pa, dtype=np.float64) / (2.0 * weight)


def reading(x_pa: npt.ArrayLike, loop_width_pa: npt.ArrayLike, weight: float) -> FloatArray:
    """Hysteretic reading m (H1) [Pa] of applied pressures ``x_pa`` (T, K) [Pa]."""
    x = np.asarray(x_pa, dtype=np.float64)
    if weight == 0.0:
        return x.copy()
    p = play(x, half_width(loop_width_pa, weight))
    return np.asarray(x + weight * (p - x), dtype=np.float64)


def smoothed(x: npt.ArrayLike, n: int) -> FloatArray:
    """Savitzky-Golay smoothing (quadratic, ``n`` samples, centred) per column (T, K).

    A quadratic local fit keeps the extremes of the pressure swings, where the play engages
    (a moving average would flatten them); gaps (NaN) are bridged linearly for the filter and
    stay NaN. ``n`` < 5: a copy.
    """
    xa = np.asarray(x, dtype=np.float64)
    n = n if n % 2 else n + 1
    if n < 5 or xa.shape[0] < n:
        return xa.copy()
    v = np.isfinite(xa)
    filled = xa.copy()
    idx = np.arange(xa.shape[0])
    for k in range(xa.shape[1]):
        if v[:, k].sum() >= 2 and not v[:, k].all():
            filled[:, k] = np.interp(idx, idx[v[:, k]], xa[v[:, k], k])
        elif not v[:, k].any():
            filled[:, k] = 0.0
    out = savgol.smooth(filled, n)
    return np.asarray(np.where(v, out, np.nan), dtype=np.float64)


def compensate(
    m_pa: npt.ArrayLike, loop_width_pa: npt.ArrayLike, weight: float, smooth: int = 1
) -> FloatArray:
    """Applied pressure x (H4) [Pa] recovered from hysteretic readings ``m_pa`` (T, K) [Pa].

    x = m + (b / a)(m_s - P_{a r}[m_s]) with m_s the reading smoothed over ``smooth``
    samples (:func:`smoothed`; 1: m itself, the exact inverse of :func:`reading` for
    noise-free readings that start relaxed). The reading's constant offsets pass through
    unchanged (the play commutes with a constant shift).
    """
    m = np.asarray(m_pa, dtype=np.float64)
    if weight == 0.0:
        return m.copy()
    a = 1.0 - weight
    one_d = m.ndim == 1
    m2 = m[:, None] if one_d else m
    ms = smoothed(m2, smooth)
    q = play(ms, a * half_width(loop_width_pa, weight))
    out = m2 + (weight / a) * (ms - q)
    return np.asarray(out[:, 0] if one_d else out, dtype=np.float64)


def compensate_widths(
    m_pa: npt.ArrayLike, loop_widths_pa: npt.ArrayLike, weight: float, smooth: int = 1
) -> FloatArray:
    """:func:`compensate` for W candidate loop widths at once: of one reading ``m_pa`` (T,)
    [Pa] with widths (W,) [Pa], (T, W); of K readings (T, K) with widths (K, W) per reading,
    (T, K, W). The smoothing, which does not depend on the width, runs once per reading, and
    all K W plays run as one."""
    m = np.asarray(m_pa, dtype=np.float64)
    one = m.ndim == 1
    m2 = m[:, None] if one else m
    w = np.asarray(loop_widths_pa, dtype=np.float64).reshape(m2.shape[1], -1)  # (K, W)
    n_k, n_w = w.shape
    if weight == 0.0:
        out = np.repeat(m2[:, :, None], n_w, axis=2)
    else:
        a = 1.0 - weight
        ms = smoothed(m2, smooth)
        q = play(np.repeat(ms, n_w, axis=1), a * half_width(w.reshape(-1), weight))
        out = m2[:, :, None] + (weight / a) * (ms[:, :, None] - q.reshape(-1, n_k, n_w))
    return np.asarray(out[:, 0, :] if one else out, dtype=np.float64)
