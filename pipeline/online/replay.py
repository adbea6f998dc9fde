"""Replay a trial's ingested samples through :class:`OnlineEstimator`, sample by sample, in
time order: what a robot running the estimator would have had at each pressure sample, and how
long each update took (docs/online.md "Replay").

The first ring's samples set the clock; another ring is given at its latest sample at or before
each of them, with its own stamp (what a robot has at that instant; the estimator steps it once
per new sample and interpolates it onto the first ring's stamps two updates later, docs/online.md
"Rings on their own electronics"), else it has no value; at the log's end, its first sample
after the first ring's last goes in before the held estimates are flushed. Where every ring
shares the first ring's stamps they go in together, without the delay. Events (``quiet_start``,
``disturbance_start``) reach the estimator when their time has come, before the sample at or
after it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pipeline.estimation.dynamic import RingData
from pipeline.online.estimator import Estimate, OnlineEstimator

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True)
class Replay:
    """What a replay returns.

    Attributes:
        t_ns: the samples' pressure stamps (T,) [ns].
        columns: the forces table's force columns (docs/contracts.md "forces":
            ``<ring>_fy_n``, ``<ring>_fz_n``, their ``_se_n``, ``fy_n``, ``fz_n``,
            ``fy_se_n``, ``fz_se_n``) and ``valid`` (T,) as the estimator returned them.
        update_ns: wall time of each :meth:`OnlineEstimator.update` (T,) [ns].
    """

    t_ns: IntArray
    columns: dict[str, npt.NDArray[np.generic]]
    update_ns: IntArray


def force_columns(ring_names: Sequence[str]) -> list[str]:
    """Names of the replay's force columns, rings first, in manifest order."""
    out = []
    for r in ring_names:
        out += [f"{r}_fy_n", f"{r}_fz_n", f"{r}_fy_se_n", f"{r}_fz_se_n"]
    return out + ["fy_n", "fz_n", "fy_se_n", "fz_se_n"]


def replay(
    estimator: OnlineEstimator,
    rings: Sequence[RingData],
    events: tuple[IntArray, Sequence[str]] | None = None,
    realtime: bool = False,
    each: Callable[[Estimate], None] | None = None,
) -> Replay:
    """Every sample of ``rings`` (the dynamic stage's arrays of one ingest folder) through
    ``estimator``; ``realtime``: paced by the samples' stamps (sleeping between updates);
    ``each``: called with every estimate (e.g. to publish it)."""
    ref = rings[0]
    t_ref = ref.t_ns
    n = t_ref.size
    names = [rd.ring.name for rd in rings]
    cols = {c: np.full(n, np.nan) for c in force_columns(names)}
    valid = np.zeros(n, dtype=bool)
    spent = np.zeros(n, dtype=np.int64)
    own = not all(np.array_equal(rd.t_ns, t_ref) for rd in rings)
    maps = [_latest(t_ref, rd.t_ns) for rd in rings]
    empty = [np.full(rd.ring.n_modules, np.nan) for rd in rings]
    ev_t, ev_l = (np.zeros(0, np.int64), []) if events is None else events
    order = np.argsort(ev_t, kind="stable")
    ev_i = 0
    g_nan = np.full(3, np.nan)
    g = np.full((len(rings), 3), np.nan)
    h = np.full(len(rings), np.nan)
    start_wall = time.perf_counter_ns()
    t0 = int(t_ref[0]) if n else 0
    for i in range(n):
        t = int(t_ref[i])
        while ev_i < order.size and int(ev_t[order[ev_i]]) <= t:
            estimator.event(int(ev_t[order[ev_i]]), str(ev_l[order[ev_i]]))
            ev_i += 1
        counts = [
            rd.counts[idx[i]] if ok[i] else e
            for rd, (idx, ok), e in zip(rings, maps, empty, strict=True)
        ]
        for r, (rd, (idx, ok)) in enumerate(zip(rings, maps, strict=True)):
            j = idx[i]
            good = ok[i] and rd.pose_valid[j]
            g[r] = rd.g_b[j] if good else g_nan
            h[r] = rd.height_m[j] if good and rd.height_m is not None else math.nan
        if realtime:
            lag = (t - t0) - (time.perf_counter_ns() - start_wall)
            if lag > 0:
                time.sleep(lag * 1e-9)
        a = time.perf_counter_ns()
        if own and i:
            _earlier(estimator, rings, maps, i)
        stamps = [
            int(rd.t_ns[idx[i]]) if ok[i] else t for rd, (idx, ok) in zip(rings, maps, strict=True)
        ]
        est = estimator.update(t, counts, g, h, stamps if own else None)
        spent[i] = time.perf_counter_ns() - a
        if est.ready:
            _record(est, t_ref, i, names, cols, valid, each)
    if n and own:
        _after_last(estimator, rings, maps)
    while n and own:
        last = estimator.flush()
        if not last.ready:
            break
        _record(last, t_ref, n - 1, names, cols, valid, each)
    out: dict[str, npt.NDArray[np.generic]] = dict(cols)
    out["valid"] = valid
    return Replay(t_ref.copy(), out, spent)


def _earlier(
    estimator: OnlineEstimator,
    rings: Sequence[RingData],
    maps: Sequence[tuple[IntArray, npt.NDArray[np.bool_]]],
    i: int,
) -> None:
    """The samples of the rings after the first that fall between the latest ones given at
    reference samples i - 1 and i (two within one period): each in on its own."""
    for r in range(1, len(rings)):
        idx, ok = maps[r]
        first = int(idx[i - 1]) + 1 if ok[i - 1] else 0
        _ring_samples(estimator, rings[r], r, range(first, int(idx[i]) if ok[i] else 0))


def _after_last(
    estimator: OnlineEstimator,
    rings: Sequence[RingData],
    maps: Sequence[tuple[IntArray, npt.NDArray[np.bool_]]],
) -> None:
    """Each ring after the first: its first sample stamped after the first ring's last one,
    in on its own before the held estimates are flushed. It closes the chord (I1) of the last
    reference sample, as offline (without it the last estimate took the nearest sample, 0.20
    of the force's std off the offline one on a counts trial); later ones change nothing."""
    for r in range(1, len(rings)):
        idx, ok = maps[r]
        first = int(idx[-1]) + 1 if ok[-1] else 0
        _ring_samples(estimator, rings[r], r, range(first, min(first + 1, rings[r].t_ns.size)))


def _ring_samples(estimator: OnlineEstimator, rd: RingData, r: int, js: range) -> None:
    """Ring ``r``'s samples ``js`` through :meth:`OnlineEstimator.ring_sample`."""
    for j in js:
        good = bool(rd.pose_valid[j])
        g = rd.g_b[j] if good else np.full(3, np.nan)
        h = float(rd.height_m[j]) if good and rd.height_m is not None else math.nan
        estimator.ring_sample(r, int(rd.t_ns[j]), rd.counts[j], g, h)


def _latest(t_ref: IntArray, t: IntArray) -> tuple[IntArray, npt.NDArray[np.bool_]]:
    """Index of the latest sample of ``t`` at or before each ``t_ref``, and whether there is
    one."""
    j = np.searchsorted(t, t_ref, side="right") - 1
    return np.clip(j, 0, None).astype(np.int64), np.asarray(j >= 0, dtype=bool)


def _record(
    est: Estimate,
    t_ref: IntArray,
    i: int,
    names: Sequence[str],
    cols: dict[str, FloatArray],
    valid: npt.NDArray[np.bool_],
    each: Callable[[Estimate], None] | None,
) -> None:
    """Store an estimate at its reference sample (``i``, or an earlier one when held)."""
    if est.t_ns != int(t_ref[i]):
        i = int(np.searchsorted(t_ref, est.t_ns))
        assert est.t_ns == int(t_ref[i]), (est.t_ns, i)
    for r, name in enumerate(names):
        cols[f"{name}_fy_n"][i] = est.ring_fy_n[r]
        cols[f"{name}_fz_n"][i] = est.ring_fz_n[r]
        cols[f"{name}_fy_se_n"][i] = est.ring_fy_se_n[r]
        cols[f"{name}_fz_se_n"][i] = est.ring_fz_se_n[r]
    cols["fy_n"][i], cols["fz_n"][i] = est.fy_n, est.fz_n
    cols["fy_se_n"][i], cols["fz_se_n"][i] = est.fy_se_n, est.fz_se_n
    valid[i] = est.valid
    if each is not None:
        each(est)
