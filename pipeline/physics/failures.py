"""Per-sample, per-module sensor failure codes (docs/conventions.md, docs/dynamic-forces.md).

Three ways a module fails, checked on its raw ADC codes:

- ``rail``: the reading is the ADC's minimum or maximum code
  (:func:`pipeline.physics.sensor.at_rail`); healthy electronics clamp to 5-95 % of the span.
- ``silent``: the module gave no value (NaN; :func:`pipeline.physics.sensor.silent`).
- ``stuck``: the reading does not change for at least ``stuck_window_s`` while at least one
  other module of the same ring changes during that time. A healthy module with 1-2 counts of
  noise changes code every few samples, so a long constant run means a frozen output.

Priority when several apply to one sample: rail, then silent, then stuck (a railed module is
constant by definition, so it is reported as rail, not stuck). Everything is vectorised over
samples; the loop runs over the K modules of a ring only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pipeline.physics.sensor import at_rail, silent

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
CodeArray = npt.NDArray[np.int8]

#: Failure code numbers and their names (the names are the ``failure`` column of the dynamic
#: output, docs/contracts.md).
OK, RAIL, SILENT, STUCK = 0, 1, 2, 3
NAMES: dict[int, str] = {OK: "", RAIL: "rail", SILENT: "silent", STUCK: "stuck"}


@dataclass(frozen=True)
class Interval:
    """One contiguous failure of one module.

    Attributes:
        module: 1-based module number in manifest order.
        kind: ``rail``, ``silent`` or ``stuck``.
        t_start_ns: time of the first failed sample [ns].
        t_end_ns: time of the last failed sample [ns] (the module recovers after it, if the
            log goes on).
        n_samples: number of failed samples in the interval.
    """

    module: int
    kind: str
    t_start_ns: int
    t_end_ns: int
    n_samples: int


@dataclass(frozen=True)
class Failures:
    """Failure codes of one ring.

    Attributes:
        codes: shape (T, K) int8, one of :data:`OK`, :data:`RAIL`, :data:`SILENT`, :data:`STUCK`.
        intervals: contiguous runs of one code per module, in module then time order.
    """

    codes: CodeArray
    intervals: tuple[Interval, ...]

    @property
    def failed(self) -> npt.NDArray[np.bool_]:
        """True where a module failed, shape (T, K)."""
        out: npt.NDArray[np.bool_] = self.codes != OK
        return out

    def names(self) -> npt.NDArray[np.object_]:
        """The codes as their names (``""`` where healthy), shape (T, K)."""
        table = np.array([NAMES[i] for i in range(len(NAMES))], dtype=object)
        out: npt.NDArray[np.object_] = table[self.codes]
        return out


#: a run of equal readings is broken where consecutive samples lie more than this many median
#: sample periods apart: nothing is known about the module inside such a gap (a dropped chunk,
#: a logger pause), so a gap is never read as an unchanged reading (docs/reliability.md)
GAP_PERIODS = 3.0


def sample_gaps(t_ns: npt.ArrayLike) -> npt.NDArray[np.bool_]:
    """True at sample i when it follows sample i-1 by more than :data:`GAP_PERIODS` median
    periods, shape (T,) (False at 0 and for fewer than 3 samples)."""
    t = np.asarray(t_ns, dtype=np.int64)
    out = np.zeros(t.size, dtype=bool)
    if t.size < 3:
        return out
    dt = np.diff(t)
    med = float(np.median(dt))
    if med > 0:
        out[1:] = dt > GAP_PERIODS * med
    return out


def _runs(
    values: FloatArray, breaks: npt.NDArray[np.bool_] | None = None
) -> tuple[IntArray, IntArray]:
    """Start and end indices (inclusive) of runs of equal consecutive values (NaN never equal);
    a new run also starts wherever ``breaks`` is True."""
    n = values.size
    if n == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    change = values[1:] != values[:-1]  # NaN != NaN is True
    if breaks is not None:
        change = change | breaks[1:]
    starts = np.concatenate([[0], np.flatnonzero(change) + 1]).astype(np.int64)
    ends = np.concatenate([starts[1:] - 1, [n - 1]]).astype(np.int64)
    return starts, ends


def stuck_mask(
    counts: npt.ArrayLike, t_ns: npt.ArrayLike, stuck_window_s: float
) -> npt.NDArray[np.bool_]:
    """True where a module's reading is in a constant run of at least ``stuck_window_s`` [s]
    during which another module of the ring changed at least once; shape (T, K).

    A run never spans a gap in the samples (:func:`sample_gaps`): equal readings either side
    of missing samples say nothing about the module in between.

    Args:
        counts: ADC codes, shape (T, K) [counts]; NaN = no value.
        t_ns: sample times, shape (T,) [ns].
        stuck_window_s: shortest constant run that counts as stuck [s].
    """
    c = np.asarray(counts, dtype=np.float64)
    t = np.asarray(t_ns, dtype=np.int64)
    n_t, n_k = c.shape
    out = np.zeros((n_t, n_k), dtype=bool)
    if n_t < 2:
        return out
    finite = np.isfinite(c)
    gaps = sample_gaps(t)
    # changed[i, k]: module k's reading at sample i differs from sample i-1 (both finite).
    changed = np.zeros((n_t, n_k), dtype=bool)
    changed[1:] = (c[1:] != c[:-1]) & finite[1:] & finite[:-1]
    n_changed = changed.sum(axis=1)
    window_ns = int(round(stuck_window_s * 1e9))
    for k in range(n_k):
        others = np.cumsum(n_changed - changed[:, k])  # changes of the other modules so far
        starts, ends = _runs(c[:, k], gaps)
        long_run = (t[ends] - t[starts] >= window_ns) & finite[starts, k]
        # other modules changed somewhere inside (start, end]
        neighbours_vary = others[ends] - others[starts] > 0
        hit = long_run & neighbours_vary
        for s, e in zip(starts[hit], ends[hit], strict=True):
            out[s : e + 1, k] = True
    return out


def detect(
    counts: npt.ArrayLike, t_ns: npt.ArrayLike, adc_bits: int | None, stuck_window_s: float
) -> Failures:
    """Failure code per sample and module of one ring (rail > silent > stuck).

    Args:
        counts: ADC codes, shape (T, K) [counts]; NaN = the module gave no value.
        t_ns: sample times, shape (T,), increasing [ns].
        adc_bits: ADC resolution; the rails are 0 and 2**adc_bits - 1. None for readings in
            a pressure unit (docs/manifest.md), which have no rails.
        stuck_window_s: ``processing.stuck_window_s`` [s].
    """
    c = np.asarray(counts, dtype=np.float64)
    t = np.asarray(t_ns, dtype=np.int64)
    if c.ndim != 2 or c.shape[0] != t.shape[0]:
        raise ValueError(f"counts shape {c.shape} does not match {t.shape[0]} sample times")
    codes = failure_codes(c, stuck_mask(c, t, stuck_window_s), adc_bits)
    return Failures(codes, intervals(codes, t))


def failure_codes(
    counts: npt.ArrayLike, stuck: npt.ArrayLike, adc_bits: int | None
) -> npt.NDArray[np.int8]:
    """The failure code per sample and module (T, K) from the readings ``counts`` and their
    stuck mask, in :func:`detect`'s priority (rail > silent > stuck); ``adc_bits`` None for
    readings in a pressure unit (no rails). :func:`detect` finds the stuck mask over the whole
    ring; the chunked ``dynamic`` (pipeline/estimation/dynamic_chunked.py) from runs carried
    across its chunks."""
    c = np.asarray(counts, dtype=np.float64)
    codes = np.zeros(c.shape, dtype=np.int8)
    codes[np.asarray(stuck, dtype=bool)] = STUCK
    codes[silent(c)] = SILENT
    if adc_bits is not None:
        codes[at_rail(c, adc_bits)] = RAIL
    return codes


def intervals(codes: npt.ArrayLike, t_ns: npt.ArrayLike) -> tuple[Interval, ...]:
    """Contiguous runs of one non-zero failure code per module, in module then time order."""
    cd = np.asarray(codes)
    t = np.asarray(t_ns, dtype=np.int64)
    out: list[Interval] = []
    for k in range(cd.shape[1]):
        starts, ends = _runs(cd[:, k].astype(np.float64))
        for s, e in zip(starts, ends, strict=True):
            code = int(cd[s, k])
            if code != OK:
                out.append(Interval(k + 1, NAMES[code], int(t[s]), int(t[e]), int(e - s + 1)))
    return tuple(out)
