"""Linear interpolation of one ring's samples onto another ring's times (the reference times).

Rings on separate electronics sample at their own instants; the vehicle force at a reference
time t (the first ring's sample, docs/dynamic-forces.md "Time base") needs every other ring's
force at t. Between that ring's samples t_a <= t <= t_b (no gap: t_b - t_a at most two
reference periods) its force is taken on the chord

    F(t) ~ (1 - w) F(t_a) + w F(t_b),      w = (t - t_a) / (t_b - t_a),                 (I1)

whose error is the remainder of linear interpolation,

    e(t) = F_chord(t) - F(t) = (1/2) F''(xi) (t - t_a) (t_b - t),   xi in [t_a, t_b]      (I2)

at most (t_b - t_a)^2 / 8 |F''|: 3e-6 s^2 x |F''| at 200 Hz, below 1 mN for the example
campaign's forces (|F''| ~ omega^2 |F| ~ 150 N/s^2), where the nearest sample's error
(t_r - t) F' was up to 0.3 N. Where a reference time has no such bracket (the ends, a gap, a
NaN force at one end) the nearest sample within one period is used, as before.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]


@dataclass(frozen=True)
class Brackets:
    """For each reference time: the samples either side and the chord weight (I1).

    Attributes:
        lo: index of the last sample at or before the reference time (clipped to the samples).
        hi: lo + 1 (clipped).
        weight: w of (I1), in [0, 1] where ``inside``.
        inside: the reference time lies in [t_lo, t_hi] with t_hi - t_lo within the span.
    """

    lo: IntArray
    hi: IntArray
    weight: FloatArray
    inside: BoolArray


def brackets(t_ref_ns: npt.ArrayLike, t_ns: npt.ArrayLike, max_span_ns: float) -> Brackets:
    """The samples of ``t_ns`` (sorted) either side of each of ``t_ref_ns`` [ns]."""
    ref = np.asarray(t_ref_ns, dtype=np.int64)
    t = np.asarray(t_ns, dtype=np.int64)
    if t.size < 2:
        zero = np.zeros(ref.size, np.int64)
        return Brackets(zero, zero, np.zeros(ref.size), np.zeros(ref.size, bool))
    lo = np.clip(np.searchsorted(t, ref, side="right") - 1, 0, t.size - 2).astype(np.int64)
    hi = lo + 1
    span = (t[hi] - t[lo]).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        w = (ref - t[lo]).astype(np.float64) / span
    inside = (ref >= t[lo]) & (ref <= t[hi]) & (span > 0) & (span <= max_span_ns)
    return Brackets(lo, hi, np.where(inside, w, 0.0), inside)


def chord(values: npt.ArrayLike, b: Brackets) -> tuple[FloatArray, BoolArray]:
    """(I1) of ``values`` (T_r,) at the reference times, and where it applies (both ends
    finite and inside a bracket)."""
    v = np.asarray(values, dtype=np.float64)
    a, z = v[b.lo], v[b.hi]
    use = b.inside & np.isfinite(a) & np.isfinite(z)
    out = np.where(use, (1.0 - b.weight) * a + b.weight * z, np.nan)
    return np.asarray(out, dtype=np.float64), np.asarray(use, dtype=bool)
