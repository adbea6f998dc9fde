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
from collections.abc import Iterator, Sequence

import numpy as np
import numpy.typing as npt

from pipeline.physics import savgol

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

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
    finite = np.isfinite(xa)
    if p0 is None:
        p = _relaxed_start(xa, finite)
    else:
        p = np.array(np.broadcast_to(np.asarray(p0, dtype=np.float64), (xa.shape[1],)))
    lo = xa - r
    hi = xa + r
    if not np.isfinite(p).all() or xa.shape[1] > CHUNKED_MAX_COLUMNS:
        out = _play_loop(p, lo, hi)
    else:
        out = _play_chunked(p, lo, hi)
    if not finite.all():
        np.copyto(out, np.nan, where=~finite)
    return out


def _relaxed_start(x: FloatArray, finite: npt.NDArray[np.bool_] | None = None) -> FloatArray:
    """The first finite sample of each column of ``x`` (T, K) (0 where none): a relaxed state."""
    f = np.isfinite(x) if finite is None else finite
    start = x[np.argmax(f, axis=0), np.arange(x.shape[1])]
    return np.where(f.any(axis=0), start, 0.0).astype(np.float64)


#: bound values :func:`play_widths` holds at once (lower and upper bounds: 1 MB, in cache;
#: measured: 16 k and 256 k values are slower)
PLAY_BLOCK_VALUES = 65_536


def play_widths(
    xs: Sequence[FloatArray],
    half_widths: Sequence[FloatArray],
    rows: Sequence[npt.NDArray[np.int64]] | None = None,
) -> list[FloatArray]:
    """:func:`play` of every column of several inputs at several half-widths each: input i
    ``xs[i]`` (T_i, K_i) [Pa] at ``half_widths[i]`` (K_i, W_i) [Pa] gives (T_i, K_i, W_i), or at
    its sample indices ``rows[i]`` (N_i,) only, (N_i, K_i, W_i); each column is
    ``play(np.repeat(xs[i], W_i, axis=1), half_widths[i].reshape(-1))``'s, bit for bit.

    All columns of all inputs run as one sample-by-sample recursion (:func:`_play_loop`'s
    two calls per sample cost about the same for 6 and for 400 columns; the inputs need not
    be as long, a finished one's columns are held), a block of samples at a time whose bounds
    x -+ r stay in cache (:data:`PLAY_BLOCK_VALUES`); only the requested samples are kept.
    With at most :data:`CHUNKED_MAX_COLUMNS` columns, :func:`play` per input.
    """
    xa = [np.asarray(x, dtype=np.float64) for x in xs]
    ra = [
        np.asarray(r, dtype=np.float64).reshape(x.shape[1], -1)
        for x, r in zip(xa, half_widths, strict=True)
    ]
    sel = [
        np.arange(x.shape[0]) if rows is None else np.asarray(rows[i], dtype=np.int64)
        for i, x in enumerate(xa)
    ]
    n_cols = [r.size for r in ra]
    if sum(n_cols) <= CHUNKED_MAX_COLUMNS:
        return [
            play(np.repeat(x, r.shape[1], axis=1), r.reshape(-1))[s].reshape(-1, *r.shape)
            for x, r, s in zip(xa, ra, sel, strict=True)
        ]
    starts = np.cumsum([0, *n_cols])
    cols = [slice(int(a), int(b)) for a, b in zip(starts[:-1], starts[1:], strict=True)]
    p = np.concatenate(
        [np.repeat(_relaxed_start(x), r.shape[1]) for x, r in zip(xa, ra, strict=True)]
    )
    n_t = max(x.shape[0] for x in xa)
    block = max(1, PLAY_BLOCK_VALUES // int(starts[-1]))
    lo, hi = np.empty((block, int(starts[-1]))), np.empty((block, int(starts[-1])))
    # the requested samples in time order, kept block by block
    order = [np.argsort(s, kind="stable") for s in sel]
    in_time = [s[o] for s, o in zip(sel, order, strict=True)]
    kept = [np.empty((s.size, n)) for s, n in zip(sel, n_cols, strict=True)]
    fmin, fmax = np.fmin, np.fmax
    for b0 in range(0, n_t, block):
        nb = min(block, n_t - b0)
        for x, r, c in zip(xa, ra, cols, strict=True):
            ne = min(max(x.shape[0] - b0, 0), nb)  # the input's samples in the block
            rep = np.repeat(x[b0 : b0 + ne], r.shape[1], axis=1)
            np.subtract(rep, r.reshape(-1), out=lo[:ne, c])
            np.add(rep, r.reshape(-1), out=hi[:ne, c])
            lo[ne:nb, c], hi[ne:nb, c] = -np.inf, np.inf  # past its end: held
        prev = p
        for lo_t, hi_t in zip(lo[:nb], hi[:nb], strict=True):  # (H2) in place of the bounds
            fmax(prev, lo_t, lo_t)  # NaN bounds leave p unchanged
            fmin(lo_t, hi_t, lo_t)
            prev = lo_t
        p = prev.copy()
        for t_i, q, c in zip(in_time, kept, cols, strict=True):
            j0, j1 = (int(j) for j in np.searchsorted(t_i, [b0, b0 + nb]))
            if j1 > j0 and t_i[j1 - 1] - t_i[j0] == j1 - j0 - 1:  # one run of samples
                q[j0:j1] = lo[int(t_i[j0]) - b0 : int(t_i[j1 - 1]) - b0 + 1, c]
            elif j1 > j0:
                q[j0:j1] = lo[t_i[j0:j1] - b0, c]
    result = []
    for x, r, s, o, q in zip(xa, ra, sel, order, kept, strict=True):
        if np.any(o != np.arange(o.size)):  # back to the requested order
            q[o] = q.copy()
        q3 = q.reshape(-1, *r.shape)
        bad = ~np.isfinite(x[s])
        if bad.any():
            np.copyto(q3, np.nan, where=bad[:, :, None])
        result.append(q3)
    return result


def _play_loop(p: FloatArray, lo: FloatArray, hi: FloatArray) -> FloatArray:
    """(H2) sample by sample (the reference; used when a start state is not finite).

    Its cost is the two ufunc calls per sample, about the same for 6 and for 400 columns:
    many plays of one history are best run as the columns of one call."""
    out = np.empty_like(lo)
    if not lo.shape[0]:
        return out
    fmin, fmax = np.fmin, np.fmax
    fmin(fmax(p, lo[0]), hi[0], out=out[0])  # NaN bounds leave p unchanged
    prev = out[0]
    for row, lo_t, hi_t in zip(out[1:], lo[1:], hi[1:], strict=True):
        fmax(prev, lo_t, row)
        fmin(row, hi_t, row)
        prev = row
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
    lo_c = np.concatenate([_unbounded_nan(lo, -np.inf), np.full((pad, n_k), -np.inf)])
    hi_c = np.concatenate([_unbounded_nan(hi, np.inf), np.full((pad, n_k), np.inf)])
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


def _unbounded_nan(bound: FloatArray, nan: float) -> FloatArray:
    """``np.nan_to_num(bound, nan=nan)``; the bounds themselves (no copy) when all are finite,
    as they are but for gaps."""
    if np.isfinite(bound).all():
        return bound
    return np.nan_to_num(bound, nan=nan)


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


def smoothed(x: npt.ArrayLike, n: int, by_column: bool = False) -> FloatArray:
    """Savitzky-Golay smoothing (quadratic, ``n`` samples, centred) per column (T, K).

    A quadratic local fit keeps the extremes of the pressure swings, where the play engages
    (a moving average would flatten them); gaps (NaN) are bridged linearly for the filter and
    stay NaN. ``n`` < 5: a copy. ``by_column``: the filter one column at a time
    (:func:`smoothed_columns`: the same numbers, fewer temporaries).
    """
    xa = np.asarray(x, dtype=np.float64)
    n = n if n % 2 else n + 1
    if n < 5 or xa.shape[0] < n:
        return xa.copy()
    if by_column:
        out = np.empty_like(xa)
        for k, col in smoothed_columns(xa, n):
            out[:, k] = col
        return out
    v = np.isfinite(xa)
    idx = np.arange(xa.shape[0])
    filled = xa.copy()
    for k in range(xa.shape[1]):
        if v[:, k].sum() >= 2 and not v[:, k].all():
            filled[:, k] = np.interp(idx, idx[v[:, k]], xa[v[:, k], k])
        elif not v[:, k].any():
            filled[:, k] = 0.0
    out = savgol.smooth(filled, n)
    return np.asarray(np.where(v, out, np.nan), dtype=np.float64)


def smoothed_columns(x: npt.ArrayLike, n: int) -> Iterator[tuple[int, FloatArray]]:
    """:func:`smoothed` one column at a time: yields ``(k, smoothed column k)`` (T,), the
    same numbers bit for bit (:func:`pipeline.physics.savgol.smooth_columns`; a gap's linear
    bridge is the same pointwise interpolation), holding one column of temporaries."""
    xa = np.asarray(x, dtype=np.float64)
    n = n if n % 2 else n + 1
    if n < 5 or xa.shape[0] < n:
        for k in range(xa.shape[1]):
            yield k, xa[:, k].copy()
        return
    n_t, idx = xa.shape[0], np.arange(xa.shape[0])
    head, tail = idx[:n], idx[n_t - n :]

    def filled(k: int, at: IntArray) -> FloatArray:
        v = np.isfinite(xa[:, k])
        if v.sum() >= 2 and not v.all():
            out: FloatArray = np.interp(at, idx[v], xa[v, k])
            return out
        return np.zeros(at.size) if not v.any() else xa[at, k]

    ends = np.column_stack(
        [np.concatenate([filled(k, head), filled(k, tail)]) for k in range(xa.shape[1])]
    )
    for k, col in savgol.smooth_columns(lambda k: filled(k, idx), ends, n):
        col[~np.isfinite(xa[:, k])] = np.nan
        yield k, col


def compensate(
    m_pa: npt.ArrayLike,
    loop_width_pa: npt.ArrayLike,
    weight: float,
    smooth: int = 1,
    m_smooth: npt.ArrayLike | None = None,
) -> FloatArray:
    """Applied pressure x (H4) [Pa] recovered from hysteretic readings ``m_pa`` (T, K) [Pa].

    x = m + (b / a)(m_s - P_{a r}[m_s]) with m_s the reading smoothed over ``smooth``
    samples (:func:`smoothed`; 1: m itself, the exact inverse of :func:`reading` for
    noise-free readings that start relaxed). The reading's constant offsets pass through
    unchanged (the play commutes with a constant shift). ``m_smooth``: m_s when the caller
    has made it (``smoothed(m_pa, smooth)``; None: made here).
    """
    m = np.asarray(m_pa, dtype=np.float64)
    if weight == 0.0:
        return m.copy()
    a = 1.0 - weight
    one_d = m.ndim == 1
    m2 = m[:, None] if one_d else m
    ms = smoothed(m2, smooth) if m_smooth is None else _as_columns(m_smooth, m2.shape)
    q = play(ms, a * half_width(loop_width_pa, weight))
    out = m2 + (weight / a) * (ms - q)
    return np.asarray(out[:, 0] if one_d else out, dtype=np.float64)


def compensate_by_column(
    m_pa: npt.ArrayLike, loop_width_pa: npt.ArrayLike, weight: float, smooth: int = 1
) -> FloatArray:
    """:func:`compensate` of (T, K) readings with the play run one column at a time: the same
    numbers bit for bit (every step of the smoothing's inner samples and of the play acts on
    each column alone; the smoothing's edge fits run over all columns, as there), with the
    temporaries (about seven (T, K) arrays) a K-th of the size; what ``dynamic`` uses."""
    m = np.asarray(m_pa, dtype=np.float64)
    w = np.broadcast_to(np.asarray(loop_width_pa, dtype=np.float64), (m.shape[1],))
    if weight == 0.0:
        return m.copy()
    out = np.empty_like(m)
    for k, ms_k in smoothed_columns(m, smooth):
        out[:, k : k + 1] = compensate(m[:, k : k + 1], w[k : k + 1], weight, smooth, ms_k)
    return out


def _as_columns(m_smooth: npt.ArrayLike, shape: tuple[int, ...]) -> FloatArray:
    """A caller's smoothed reading as the (T, K) columns the compensation works on."""
    return np.asarray(m_smooth, dtype=np.float64).reshape(shape)


def compensate_widths(
    m_pa: npt.ArrayLike,
    loop_widths_pa: npt.ArrayLike,
    weight: float,
    smooth: int = 1,
    rows: npt.ArrayLike | None = None,
    m_smooth: npt.ArrayLike | None = None,
) -> FloatArray:
    """:func:`compensate` for W candidate loop widths at once: of one reading ``m_pa`` (T,)
    [Pa] with widths (W,) [Pa], (T, W); of K readings (T, K) with widths (K, W) per reading,
    (T, K, W). The smoothing, which does not depend on the width, runs once per reading, and
    all K W plays run as one. ``rows``: the sample indices (N,) whose output is returned,
    (N, W) or (N, K, W) (None: every sample); the play runs along the whole history anyway.
    ``m_smooth``: as for :func:`compensate`."""
    m = np.asarray(m_pa, dtype=np.float64)
    one = m.ndim == 1
    m2 = m[:, None] if one else m
    w = np.asarray(loop_widths_pa, dtype=np.float64).reshape(m2.shape[1], -1)  # (K, W)
    sel = None if rows is None else [np.asarray(rows, dtype=np.int64)]
    ms = None if m_smooth is None else [_as_columns(m_smooth, m2.shape)]
    out = compensate_widths_batch([m2], [w], weight, smooth, sel, ms)[0]
    return out[:, 0, :] if one else out


def compensate_widths_batch(
    readings: Sequence[FloatArray],
    loop_widths_pa: Sequence[FloatArray],
    weight: float,
    smooth: int = 1,
    rows: Sequence[npt.NDArray[np.int64]] | None = None,
    smoothed_readings: Sequence[FloatArray | None] | None = None,
) -> list[FloatArray]:
    """:func:`compensate_widths` of several readings at once: reading i (T_i, K_i) [Pa] with
    widths (K_i, W_i) [Pa] gives (T_i, K_i, W_i), or at its sample indices ``rows[i]`` (N_i,)
    only, (N_i, K_i, W_i).

    The plays of every reading and width run as one (:func:`play_widths`: two rings' 186
    plays each take little more than one's); every value is the one :func:`compensate` of
    its reading alone at its width gives, bit for bit. ``smoothed_readings``: per reading,
    its ``smoothed(m, smooth)`` when the caller has made it (None: made here).
    """
    sel = [np.arange(m.shape[0]) for m in readings] if rows is None else list(rows)
    if weight == 0.0:  # no play: the readings themselves, at every width
        return [
            np.repeat(m[s][:, :, None], w.shape[1], axis=2)
            for m, w, s in zip(readings, loop_widths_pa, sel, strict=True)
        ]
    made = [None] * len(readings) if smoothed_readings is None else list(smoothed_readings)
    ms = [smoothed(m, smooth) if s is None else s for m, s in zip(readings, made, strict=True)]
    a = 1.0 - weight
    q = play_widths(ms, [a * half_width(w, weight) for w in loop_widths_pa], sel)
    out = []
    for m, m_s, q_i, s in zip(readings, ms, q, sel, strict=True):
        # m + (b / a)(m_s - q), in place of q
        np.subtract(m_s[s][:, :, None], q_i, out=q_i)
        q_i *= weight / a
        np.add(m[s][:, :, None], q_i, out=q_i)
        out.append(q_i)
    return out


def play_state(m_smooth: npt.ArrayLike, loop_width_pa: npt.ArrayLike, weight: float) -> FloatArray:
    """The direction of the last motion of the compensation's play state, per sample (T, K):
    +1 after a rise that engaged it, -1 after a fall, 0 before it first engaged (the relaxed
    start) [-]. The play is (H4)'s, ``P_{a r}`` of the smoothed reading ``m_smooth`` (T, K) [Pa]
    with the half-widths of loop widths (K,) [Pa] (:func:`compensate`'s); NaN samples keep the
    state.

    This is the compensated reading's sensitivity to its width (docs/dynamic-forces.md 2.2,
    U5''): x = m + (b / a)(m_s - q) with q = P_{r'}[m_s], r' = a w / (2 b), and q = m_s -+ r'
    engaged or q frozen at the last engaged value in the dead band, so dq / dr' = -s
    everywhere (0 before the first engagement) and dx / dw = -(b / a)(a / (2 b)) dq / dr' =
    s / 2, whatever the weight b.
    """
    ms = np.asarray(m_smooth, dtype=np.float64)
    one_d = ms.ndim == 1
    ms2 = ms[:, None] if one_d else ms
    b = float(weight)
    if b <= 0.0:
        return np.zeros(ms.shape)
    q = play(ms2, (1.0 - b) * half_width(loop_width_pa, b))
    first = np.where(np.isfinite(q), q, np.nan)
    step = np.diff(first, axis=0, prepend=first[:1])
    moved = np.isfinite(step) & (step != 0.0)
    rows = np.where(moved, np.arange(q.shape[0])[:, None], -1)
    last = np.maximum.accumulate(rows, axis=0)  # the last sample the state moved at
    sign = np.sign(np.where(moved, step, 0.0))
    out: FloatArray = np.where(last >= 0, sign[np.maximum(last, 0), np.arange(q.shape[1])], 0.0)
    return out[:, 0] if one_d else out
