"""Ingest's streaming statistics: fed in batches they equal the whole stream's at once."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipeline.config import Ring
from pipeline.stages.ingest.stats import Runs, StreamStats


def test_runs_across_batches_equal_one_batch() -> None:
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.integers(1, 5, 400)).astype(np.int64)
    kinds = np.repeat(rng.integers(0, 3, 40), 10).astype(np.int8)
    whole, parts = Runs(), Runs()
    whole.feed(t, kinds)
    for a in range(0, t.size, 37):
        parts.feed(t[a : a + 37], kinds[a : a + 37])
    whole.close()
    parts.close()
    assert whole.intervals == parts.intervals and whole.intervals


@dataclass
class _S:
    role: str = "pose"
    topic: str = "/pose"
    ring: Ring | None = None
    writer: None = None
    schemas: set[str] = field(default_factory=set)
    encodings: set[str] = field(default_factory=set)
    n_messages: int = 0
    clock_steps: list[tuple[int, int]] = field(default_factory=list)


def test_gaps_across_a_batch_boundary_are_counted() -> None:
    t = np.arange(0, 1000, 10, dtype=np.int64)
    t[60:] += 500  # one gap of 510 ns between samples 59 and 60
    n = t.size
    q = {"qx": np.zeros(n), "qy": np.zeros(n), "qz": np.zeros(n), "qw": np.ones(n)}
    pos = {"x_m": np.zeros(n), "y_m": np.zeros(n), "z_m": np.zeros(n)}
    st = StreamStats(_S(), max_gap_ns=100)  # type: ignore[arg-type]
    for a, b in ((0, 60), (60, n)):  # the gap falls between the batches
        st.feed({"t_ns": t[a:b]} | {k: v[a:b] for k, v in (q | pos).items()})
    assert (st.n, st.gap_count, st.long_gaps, st.longest) == (n, 1, 1, 510)
    assert st.listed == [{"t_start_ns": int(t[59]), "t_end_ns": int(t[60])}]
    assert st.q_bad == 0
