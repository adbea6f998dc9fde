"""Replay a trial's ingested samples through :class:`OnlineEstimator`, sample by sample, in
time order: what a robot running the estimator would have had at each pressure sample, and how
long each update took (docs/online.md "Replay").

The first ring's samples set the clock; another ring is taken at its nearest sample within one
period (:func:`pipeline.estimation.forces.align_to`, as the forces stage does), with its own
stamp, else it has no value. Events (``quiet_start``, ``disturbance_start``) reach the estimator
when their time
has come, before the sample at or after it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pipeline.estimation.dynamic import RingData
from pipeline.estimation.forces import align_to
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
    maps = [align_to(t_ref, rd.t_ns) for rd in rings]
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
        stamps = [
            int(rd.t_ns[idx[i]]) if ok[i] else t for rd, (idx, ok) in zip(rings, maps, strict=True)
        ]
        est = estimator.update(t, counts, g, h, stamps)
        spent[i] = time.perf_counter_ns() - a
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
    out: dict[str, npt.NDArray[np.generic]] = dict(cols)
    out["valid"] = valid
    return Replay(t_ref.copy(), out, spent)
