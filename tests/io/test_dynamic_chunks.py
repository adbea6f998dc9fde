"""pipeline/io/dynamic_chunks.py: the scan of a dynamic table, its layout check, the readers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.io.dynamic_chunks import SampleReader, read_samples, scan


@settings(max_examples=25, deadline=None)
@given(
    st.integers(min_value=0, max_value=2**31),
    st.integers(min_value=2, max_value=400),
    st.sampled_from([0, 5, 200_000]),
)
def test_the_medians_are_numpys_whole_trial_medians(seed: int, n: int, jitter_ns: int) -> None:
    """Jittered clocks, batches that cut samples apart: :func:`exact_medians` gives exactly
    ``np.median(np.diff(t))`` and ``np.median(np.diff((t - t[0]) * 1e-9))`` of each ring,
    the values the whole-trial computation takes (bounded histograms plus a second pass)."""
    import tempfile

    import pipeline.io.dynamic_chunks as dc

    rng = np.random.default_rng(seed)
    t0 = int(rng.integers(0, 10**12))
    base = t0 + 5_000_000 * np.arange(n, dtype=np.int64)
    t1 = base + rng.integers(-jitter_ns, jitter_ns + 1, n)
    t1 = np.maximum.accumulate(t1) + np.arange(n)  # strictly increasing
    t2 = base[: max(2, n // 2)] + 1_234 + 2 * rng.integers(0, jitter_ns + 1, max(2, n // 2))
    t2 = np.maximum.accumulate(t2) + np.arange(t2.size)
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "d.parquet"
        _table(path, {"a": (3, t1), "b": (5, t2)}, row_group=int(rng.integers(7, 500)))
        old = dc.BATCH_ROWS
        dc.BATCH_ROWS = int(rng.integers(5, 300))
        try:
            scans = scan(path, [("a", 3), ("b", 5)], None)
            assert scans is not None
            dc.exact_medians(path, scans)
        finally:
            dc.BATCH_ROWS = old
    for rs, t in zip(scans, (t1, t2), strict=True):
        assert rs.period_ns == float(np.median(np.diff(t)))
        assert rs.period_s == float(np.median(np.diff((t - t[0]) * 1e-9)))


def _table(path: Path, rings: dict[str, tuple[int, np.ndarray]], row_group: int) -> None:
    """A dynamic-like table: ring-major, time, module; ``valid`` false and ``dynamic_dp_pa``
    NaN at module 1 of every third sample."""
    cols: dict[str, list[np.ndarray]] = {c: [] for c in ("t_ns", "ring", "module", "valid", "dyn")}
    for name, (k, t) in rings.items():
        cols["t_ns"].append(np.repeat(t, k))
        cols["ring"].append(np.full(t.size * k, name, dtype=object))
        cols["module"].append(np.tile(np.arange(1, k + 1), t.size))
        valid = np.ones((t.size, k), dtype=bool)
        valid[::3, 0] = False
        cols["valid"].append(valid.reshape(-1))
        dyn = np.arange(t.size * k, dtype=np.float64).reshape(t.size, k)
        dyn[~valid] = np.nan
        cols["dyn"].append(dyn.reshape(-1))
    data = {c: np.concatenate(v) for c, v in cols.items()}
    table = pa.table(
        {
            "t_ns": data["t_ns"],
            "ring": pa.array(data["ring"].tolist(), pa.string()),
            "module": data["module"],
            "valid": data["valid"],
            "dynamic_dp_pa": data["dyn"],
        }
    )
    pq.write_table(table, path, row_group_size=row_group)


def test_scan_finds_each_ring_and_the_readers_give_its_samples(tmp_path: Path) -> None:
    """Two rings (6 and 4 modules, own clocks) over small row groups and batches that cut
    samples apart: row starts, counts, spacings, patterns and the quiet range are the
    table's, and the streaming reader and the one-shot reader return the rows written."""
    t1 = 1_000 + 5 * np.arange(1000, dtype=np.int64)
    t2 = 1_002 + 7 * np.arange(700, dtype=np.int64)
    path = tmp_path / "d.parquet"
    _table(path, {"a": (6, t1), "b": (4, t2)}, row_group=997)
    import pipeline.io.dynamic_chunks as dc

    old = dc.BATCH_ROWS
    dc.BATCH_ROWS = 101  # batches that split samples
    try:
        scans = scan(path, [("a", 6), ("b", 4)], (1_100, 1_300))
        assert scans is not None
        a, b = scans
        assert (a.row_start, a.n_samples, b.row_start, b.n_samples) == (0, 1000, 6000, 700)
        assert a.spacing_bins == {0: 999} and b.spacing_bins == {0: 699}
        assert a.quiet == (20, 61)  # 1100 .. 1300 inclusive
        masks, counts = a.pattern_masks()
        assert counts.sum() == 1000 and counts.tolist() == [334, 666]
        assert masks[0].tolist() == [False, True, True, True, True, True]
        rd = SampleReader(path, b, ["t_ns", "module", "dynamic_dp_pa"])
        rd.upto(sample=300)
        assert rd.end >= 300
        rows = rd.rows(250, 300)
        np.testing.assert_array_equal(rows["t_ns"][::4], t2[250:300])
        rd.drop(280)
        assert rd.first == 280
        rd.upto(t_ns=int(t2[650]))
        np.testing.assert_array_equal(rd.times()[: 650 - 280 + 1], t2[280:651])
        once = read_samples(path, b, ["dynamic_dp_pa"], 10, 20)
        np.testing.assert_array_equal(once["dynamic_dp_pa"], rd_all(path, 6000 + 40, 40))
    finally:
        dc.BATCH_ROWS = old


def rd_all(path: Path, first: int, n: int) -> np.ndarray:
    col = pq.read_table(path, columns=["dynamic_dp_pa"]).column(0).to_numpy()
    return np.asarray(col[first : first + n])


def test_scan_refuses_other_layouts(tmp_path: Path) -> None:
    """A ring in two runs, a shuffled sample, a ring the manifest does not have: None."""
    t = 10 * np.arange(50, dtype=np.int64)
    path = tmp_path / "d.parquet"
    _table(path, {"a": (3, t)}, row_group=1000)
    assert scan(path, [("a", 3)], None) is not None
    assert scan(path, [("x", 3)], None) is None
    tab = pq.read_table(path)
    perm = np.arange(tab.num_rows)
    perm[[4, 5]] = perm[[5, 4]]
    pq.write_table(tab.take(perm), tmp_path / "s.parquet")
    assert scan(tmp_path / "s.parquet", [("a", 3)], None) is None
    twice = pa.concat_tables([tab.slice(0, 30), tab.slice(30)])
    other = pa.concat_tables(
        [twice.slice(0, 30), tab.slice(0, 3).set_column(1, "ring", pa.array(["b"] * 3)),
         twice.slice(30)]
    )  # fmt: skip
    pq.write_table(other, tmp_path / "t.parquet")
    assert scan(tmp_path / "t.parquet", [("a", 3), ("b", 3)], None) is None
