"""The typed readers of the stage outputs: errors name the file and the contract; the dynamic
table's (T, K) matrices equal a pandas pivot of the same rows."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.errors import StageError
from pipeline.io.contracts import (
    DYNAMIC_COLUMNS,
    DynamicTable,
    check_dynamic_ring,
    read_dynamic,
    read_dynamic_ring,
    read_dynamic_sidecar,
    read_forces,
    read_forces_sidecar,
)
from pipeline.io.parquet import write_columns


def _dynamic_frame(seed: int = 0) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    rows = []
    for ring, k in (("ring1", 3), ("ring2", 4)):
        for t in rng.permutation(np.arange(5)) * 1000 + 7:
            for m in rng.permutation(np.arange(1, k + 1)):
                rows.append({"t_ns": int(t), "ring": ring, "module": int(m)})
    df = pd.DataFrame(rows)
    for c in DYNAMIC_COLUMNS:
        if c not in df:
            df[c] = rng.normal(size=len(df))
    df["valid"] = rng.random(len(df)) > 0.3
    return df


def write_frame(df: pd.DataFrame, path: Path) -> None:
    write_columns({str(c): v.to_numpy() for c, v in df.items()}, path)


def _in_stage_order(df: pd.DataFrame) -> pd.DataFrame:
    """The rows as ``dynamic`` writes them: ring blocks, sample-major, module-minor."""
    order = {"ring1": 0, "ring2": 1}
    key = df["ring"].map(order)
    return df.assign(_r=key).sort_values(["_r", "t_ns", "module"]).drop(columns="_r")


@pytest.mark.parametrize("arrange", [lambda df: df, _in_stage_order], ids=["shuffled", "stage"])
def test_matrix_equals_a_pandas_pivot(tmp_path: Path, arrange: object) -> None:
    assert callable(arrange)
    df = arrange(_dynamic_frame()).reset_index(drop=True)
    path = tmp_path / "t.parquet"
    write_frame(df, path)
    table = read_dynamic(path)
    assert list(table["ring"][:2]) == list(df["ring"][:2])  # strings decoded
    for ring, k in (("ring1", 3), ("ring2", 4)):
        rows = df[df["ring"] == ring]
        for col in ("dynamic_dp_pa", "valid"):
            want = rows.pivot(index="t_ns", columns="module", values=col).sort_index()
            got = table.matrix(ring, k, col)
            np.testing.assert_array_equal(got, want.to_numpy(dtype=np.float64))
        times, ti, mi = table.ring_index(ring)
        np.testing.assert_array_equal(times, np.sort(rows["t_ns"].unique()))
        np.testing.assert_array_equal(times[ti], rows["t_ns"])
        np.testing.assert_array_equal(mi + 1, rows["module"])
        last = rows.groupby("t_ns")["gx"].last()  # the sample's last row in file order
        np.testing.assert_array_equal(table.samples(ring, "gx"), last.to_numpy())
    assert (table.labels("ring").decode() == df["ring"].to_numpy()).all()
    same = DynamicTable.from_frame(df)
    np.testing.assert_array_equal(
        same.matrix("ring2", 4, "dp_pa"), table.matrix("ring2", 4, "dp_pa")
    )


def test_only_the_columns_asked_for_are_read(tmp_path: Path) -> None:
    path = tmp_path / "t.parquet"
    write_frame(_dynamic_frame(), path)
    table = read_dynamic(path, optional=("hysteresis_pa",))
    assert set(table.columns) == set(DYNAMIC_COLUMNS)  # no hysteresis_pa in this file


def test_errors_name_the_file_and_the_contract(tmp_path: Path) -> None:
    with pytest.raises(StageError, match=r"nope.parquet: missing input file \(dynamic table\)"):
        read_dynamic(tmp_path / "nope.parquet")
    bad = tmp_path / "bad.parquet"
    bad.write_bytes(b"PAR1 not really")
    with pytest.raises(StageError, match=r"bad.parquet: cannot read Parquet \(forces table\)"):
        read_forces(bad)
    short = tmp_path / "short.parquet"
    write_frame(_dynamic_frame().drop(columns=["gy", "valid"]), short)
    with pytest.raises(StageError, match=r"short.parquet: missing column\(s\) 'valid', 'gy'"):
        read_dynamic(short)
    js = tmp_path / "t.offsets.json"
    js.write_text('{"offsets": []}')
    with pytest.raises(StageError, match=r"missing key\(s\) quiet_window \(dynamic sidecar\)"):
        read_dynamic_sidecar(js)
    js.write_text("[1]")
    with pytest.raises(StageError, match=r"expected a JSON object \(forces sidecar\)"):
        read_forces_sidecar(js)


def test_dynamic_ring_reads_only_what_is_needed_and_checks_the_ring(tmp_path: Path) -> None:
    df = _dynamic_frame()
    path = tmp_path / "t.parquet"
    write_frame(df, path)
    need = ("t_ns", "ring", "module", "valid")
    table = read_dynamic_ring(path, "ring2", 4, need)
    assert table.columns == list(need)
    valid = table.matrix("ring2", 4, "valid", fill=0.0)
    want = df[df["ring"] == "ring2"].pivot(index="t_ns", columns="module", values="valid")
    assert np.array_equal(valid, want.to_numpy(dtype=float))
    with pytest.raises(StageError, match=r"t.parquet: no rows for ring 'ring3' \(rings: ring1, "):
        read_dynamic_ring(path, "ring3", 4, need)
    with pytest.raises(StageError, match=r"ring 'ring2' has modules \[1, 2, 3, 4\], manifest has"):
        read_dynamic_ring(path, "ring2", 5, need)
    dup = tmp_path / "dup.parquet"
    write_frame(pd.concat([df, df[df["ring"] == "ring1"].iloc[[4]]]), dup)
    t_dup = int(df[df["ring"] == "ring1"].iloc[4]["t_ns"])
    with pytest.raises(StageError, match=rf"dup.parquet: ring 'ring1': duplicate .* t_ns={t_dup}"):
        read_dynamic_ring(dup, "ring1", 3, need)
    check_dynamic_ring(read_dynamic(dup), "ring2", 4)  # the other ring has no duplicate
    with pytest.raises(StageError, match=r"missing column\(s\) 'gamma_rad' \(dynamic table\)"):
        read_dynamic_ring(path, "ring1", 3, (*need, "gamma_rad"))


@pytest.mark.parametrize("row_group_size", [None, 3])
def test_columns_read_from_one_or_many_row_groups(
    tmp_path: Path, row_group_size: int | None
) -> None:
    """A file of one row group is read from its chunk (no concatenation), one of several
    from the concatenated chunks: both give the columns pyarrow reads, copied or as views."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from pipeline.io.contracts import read_ingest_table

    t = np.arange(10, dtype=np.int64) * 5
    table = pa.table(
        {
            "t_ns": t,
            "x": np.linspace(0.0, 1.0, 10),
            "ok": t % 3 == 0,
            "label": np.array(["a", "b"] * 5, dtype=object),
        }
    )
    pq.write_table(table, tmp_path / "aligned.parquet", row_group_size=row_group_size)
    want = pq.read_table(tmp_path / "aligned.parquet").to_pydict()
    for copy in (True, False):
        got = read_ingest_table(tmp_path, "aligned", copy=copy)
        for name, values in want.items():
            assert list(got[name]) == values
