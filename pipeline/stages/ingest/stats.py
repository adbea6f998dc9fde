"""Ingest's streaming statistics and failures, fed from the sorted rows as they are written.

:class:`StreamStats` gathers, batch by batch in time order, what ``ingest.json`` reports per
stream (docs/contracts.md "ingest", docs/ingest.md): counts, span, median period, gaps longer
than :data:`GAP_PERIODS` median periods and than ``processing.max_gap_s``, the rail and silent
intervals per module, the invalid quaternions of the pose; :func:`stream_stats` finishes them
into the stream's statistics, failures and problem lines. :func:`stuck_failures` finds the
stuck intervals of a written ring table in bounded memory. Orchestration (decoding, writing,
alignment) is :mod:`pipeline.stages.ingest`.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import numpy.typing as npt

from pipeline.config import Ring
from pipeline.estimation import align
from pipeline.io.parquet import BatchReader, iter_batches
from pipeline.physics.failures import STUCK, intervals, stuck_mask
from pipeline.physics.sensor import ring_rails

if TYPE_CHECKING:
    from pipeline.io.parquet import SortingWriter


class Stream(Protocol):
    """What the statistics read of an ingest output stream (:class:`pipeline.stages.ingest`'s)."""

    role: str
    topic: str
    ring: Ring | None
    writer: SortingWriter | None
    schemas: set[str]
    encodings: set[str]
    n_messages: int
    clock_steps: list[tuple[int, int]]


#: a gap is reported when longer than this many median sample periods (docs/ingest.md)
GAP_PERIODS = 3.0
#: at most this many gaps are listed per stream in ingest.json (all are counted)
MAX_LISTED = 50
#: samples used to estimate the median sample period (the stream's first ones)
MEDIAN_SAMPLES = 65536


class Runs:
    """Intervals of consecutive samples in a failure state, across batches."""

    def __init__(self) -> None:
        self.kind = 0
        self.start = 0
        self.last = 0
        self.intervals: list[tuple[int, int, int]] = []

    def feed(self, t: npt.NDArray[np.int64], kinds: npt.NDArray[np.int8]) -> None:
        if t.size == 0:
            return
        prev = np.empty_like(kinds)
        prev[0] = self.kind
        prev[1:] = kinds[:-1]
        for j in np.flatnonzero(kinds != prev):
            if self.kind:
                end = int(t[j - 1]) if j > 0 else self.last
                self.intervals.append((self.kind, self.start, end))
            self.kind = int(kinds[j])
            self.start = int(t[j])
        self.last = int(t[-1])

    def close(self) -> None:
        if self.kind:
            self.intervals.append((self.kind, self.start, self.last))
            self.kind = 0


_KIND = {1: "rail", 2: "silent"}


class StreamStats:
    """Streaming statistics of one time-sorted stream, fed batch by batch in time order.

    Counts, span, median period (from the first :data:`MEDIAN_SAMPLES` samples), gaps longer
    than :data:`GAP_PERIODS` median periods and than ``max_gap_ns``; for rings the intervals
    at a rail or silent per module; for the pose the invalid quaternions.
    """

    def __init__(self, s: Stream, max_gap_ns: int) -> None:
        self.s = s
        self.max_gap_ns = max_gap_ns
        self.n = 0
        self.t_first: int | None = None
        self.last: int | None = None
        self.median_dt: float | None = None
        self.gap_count = 0
        self.long_gaps = 0
        self.longest = 0
        self.listed: list[dict[str, int]] = []
        self.runs = [Runs() for _ in range(s.ring.n_modules)] if s.ring is not None else []
        self.q_bad = 0
        self.q_renorm = 0

    def feed(self, b: Mapping[str, Any]) -> None:
        """Add a batch of rows (sorted, after every earlier batch)."""
        t = np.asarray(b["t_ns"], dtype=np.int64)
        if t.size == 0:
            return
        if self.t_first is None:
            self.t_first = int(t[0])
        full = t if self.last is None else np.concatenate([[self.last], t])
        dt = np.diff(full)
        if self.median_dt is None and t.size > 1:
            self.median_dt = float(np.median(np.diff(t[:MEDIAN_SAMPLES])))
        if self.median_dt is not None and dt.size:
            gi = np.flatnonzero(dt > GAP_PERIODS * self.median_dt)
            self.gap_count += gi.size
            self.long_gaps += int(np.count_nonzero(dt > self.max_gap_ns))
            if gi.size:
                self.longest = max(self.longest, int(dt[gi].max()))
            for j in gi[: max(0, MAX_LISTED - len(self.listed))]:
                self.listed.append({"t_start_ns": int(full[j]), "t_end_ns": int(full[j + 1])})
        self.last = int(t[-1])
        self.n += t.size
        ring = self.s.ring
        for k, r in enumerate(self.runs):
            assert ring is not None
            c = np.asarray(b[f"m{k + 1}_counts"], dtype=np.float64)
            kinds = np.zeros(c.size, np.int8)
            kinds[ring_rails(c, ring)] = 1  # never in a pressure unit; NaN is never a rail
            kinds[~np.isfinite(c)] = 2
            r.feed(t, kinds)
        if self.s.role == "pose":
            q = np.stack([b["qx"], b["qy"], b["qz"], b["qw"]], axis=1).astype(np.float64)
            _qn, ok = align.clean_quaternions(q)
            pos = np.stack([b["x_m"], b["y_m"], b["z_m"]], axis=1).astype(np.float64)
            ok &= np.isfinite(pos).all(axis=1)
            self.q_bad += int(np.count_nonzero(~ok))
            norm = np.linalg.norm(q, axis=1)
            self.q_renorm += int(np.count_nonzero(ok & (np.abs(norm - 1.0) > 1e-6)))


def stream_stats(st_: StreamStats) -> tuple[dict[str, Any], list[dict[str, Any]], list[str]]:
    """Finish a stream's statistics: (stats, failures, problems)."""
    s, runs, n, last, t_first = st_.s, st_.runs, st_.n, st_.last, st_.t_first
    median_dt, max_gap_ns, long_gaps = st_.median_dt, st_.max_gap_ns, st_.long_gaps
    gap_count, longest, listed = st_.gap_count, st_.longest, st_.listed
    q_bad, q_renorm = st_.q_bad, st_.q_renorm
    failures: list[dict[str, Any]] = []
    problems: list[str] = []
    for k, r in enumerate(runs):
        r.close()
        assert s.ring is not None
        for kind, a, z in r.intervals:
            failures.append(
                {
                    "ring": s.ring.name,
                    "module": k + 1,
                    "kind": _KIND[kind],
                    "t_start_ns": a,
                    "t_end_ns": z,
                }
            )
    w = s.writer
    assert w is not None
    duration = (last - t_first) / 1e9 if (last is not None and t_first is not None) else 0.0
    stats: dict[str, Any] = {
        "present": s.n_messages > 0,
        "topic": s.topic,
        "schema": sorted(s.schemas),
        "message_encoding": sorted(s.encodings),
        "n_messages": s.n_messages,
        "count": n,
        "duplicates": w.duplicates,
        "out_of_order": w.out_of_order,
        "t_start_ns": t_first,
        "t_end_ns": last,
        "duration_s": duration,
        "median_period_s": median_dt / 1e9 if median_dt else None,
        "rate_hz": 1e9 / median_dt if median_dt else None,
        "mean_rate_hz": (n - 1) / duration if duration > 0 else None,
        "gaps": {
            "threshold_s": GAP_PERIODS * median_dt / 1e9 if median_dt else None,
            "count": gap_count,
            "longest_s": longest / 1e9,
            "longer_than_max_gap": long_gaps,
            "listed": listed,
        },
    }
    if s.role == "pose":
        stats["invalid_quaternions"] = q_bad
        stats["renormalised_quaternions"] = q_renorm
        if q_bad:
            problems.append(
                f"{s.topic}: {q_bad} pose samples with a NaN, zero or non-unit quaternion or "
                "a NaN position were ignored"
            )
    steps = s.clock_steps
    largest = max((b - a for a, b in steps), default=0)
    stats["clock_steps"] = {
        "count": len(steps),
        "largest_s": largest / 1e9,
        "listed": [{"t_start_ns": a, "t_end_ns": b} for a, b in steps[:MAX_LISTED]],
    }
    if w.out_of_order:
        problems.append(f"{s.topic}: {w.out_of_order} samples out of time order (sorted)")
    if steps:
        a, b = steps[0]
        what = {
            "ring": "its pressure samples there have no valid pose",
            "pose": "pressure samples there have no valid pose",
            "plate": "plate positions there are invalid",
            "controller": "controller states there are invalid",
        }.get(s.role, "its samples there are ambiguous")
        problems.append(
            f"{s.topic}: timestamps step back by up to {largest / 1e9:.3f} s (a clock "
            f"reset?) in {len(steps)} place(s), first over t = {a} .. {b} ns, where two "
            f"stretches of the stream share the same times: {what}"
        )
    if w.duplicates:
        problems.append(f"{s.topic}: {w.duplicates} duplicate sample times (dropped)")
    if s.role in ("pose", "plate", "controller") and long_gaps:
        problems.append(
            f"{s.topic}: {long_gaps} gaps longer than processing.max_gap_s = "
            f"{max_gap_ns / 1e9:g} s (pressure samples inside them are invalid)"
        )
    by_module: dict[tuple[int, str], int] = {}
    for f_ in failures:
        key = (int(f_["module"]), str(f_["kind"]))
        by_module[key] = by_module.get(key, 0) + 1
    for (m, fkind), cnt in sorted(by_module.items()):
        what = "at an ADC rail" if fkind == "rail" else "silent (no value)"
        problems.append(f"{s.topic}: module {m} {what} in {cnt} interval(s)")
    return stats, failures, problems


def stuck_failures(
    path: Path,
    ring: Ring,
    stuck_window_s: float,
    batch_rows: int = 65536,
    read: BatchReader = iter_batches,
) -> list[dict[str, Any]]:
    """Stuck intervals of one ring's Parquet file, in bounded memory.

    :func:`pipeline.physics.failures.stuck_mask` runs on each batch with the previous batch's
    last two windows prepended, so a run crossing a batch boundary is seen whole (any run at
    least one window long lies in one batch or starts inside the overlap); overlapping
    detections are merged. Samples at a rail are rail failures, not stuck ones. ``read``
    reads the file's batches (:func:`pipeline.io.parquet.iter_batches`, or ingest's
    in-memory copy of the same rows).
    """
    cols = ["t_ns"] + [f"m{k + 1}_counts" for k in range(ring.n_modules)]
    keep_ns = int(round(2 * stuck_window_s * 1e9))
    tail_t = np.zeros(0, np.int64)
    tail_c = np.zeros((0, ring.n_modules))
    merged: dict[int, list[list[int]]] = {}
    for b in read(path, cols, batch_rows):
        t = np.concatenate([tail_t, np.asarray(b["t_ns"], dtype=np.int64)])
        c = np.vstack(
            [tail_c, np.column_stack([np.asarray(b[n], dtype=np.float64) for n in cols[1:]])]
        )
        if t.size == 0:
            continue
        codes = np.where(stuck_mask(c, t, stuck_window_s) & ~ring_rails(c, ring), STUCK, 0)
        for iv in intervals(codes, t):
            runs = merged.setdefault(iv.module, [])
            if runs and iv.t_start_ns <= runs[-1][1]:
                runs[-1][1] = max(runs[-1][1], iv.t_end_ns)
            else:
                runs.append([iv.t_start_ns, iv.t_end_ns])
        first = int(np.searchsorted(t, t[-1] - keep_ns))
        tail_t, tail_c = t[first:], c[first:]
    return [
        {"ring": ring.name, "module": k, "kind": "stuck", "t_start_ns": a, "t_end_ns": z}
        for k in sorted(merged)
        for a, z in merged[k]
    ]
