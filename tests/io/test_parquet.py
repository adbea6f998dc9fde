"""The writing layer's missing-value convention (docs/contracts.md, "Missing values")."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.io.labels import Labels
from pipeline.io.parquet import labels_column, write_columns


def _frame() -> pd.DataFrame:
    return pd.DataFrame(
        {
            "t_ns": np.arange(4, dtype=np.int64),
            "x": [1.0, np.nan, 3.0, 4.0],
            "y": [10.0, 20.0, 30.0, 40.0],
            "valid": [True, True, False, True],
            "label": ["a", "b", "c", "d"],
        }
    )


def _columns() -> dict[str, np.ndarray]:
    return {c: v.to_numpy() for c, v in _frame().items()}


def test_pandas_alone_writes_nan_as_null(tmp_path: Path) -> None:
    """Why the writer exists: pandas' own conversion turns NaN into Parquet NULL."""
    _frame().to_parquet(tmp_path / "p.parquet", index=False)
    assert pq.read_table(tmp_path / "p.parquet").column("x").null_count == 1


def test_write_columns_keeps_nan_and_masks_invalid_rows(tmp_path: Path) -> None:
    path = tmp_path / "w.parquet"
    cols = _columns()
    write_columns(cols, path, invalid={"valid": ("y", "absent")})
    table = pq.read_table(path)
    assert table.column("x").null_count == 0 and table.column("y").null_count == 0
    back = table.to_pandas()
    np.testing.assert_array_equal(back["x"], [1.0, np.nan, 3.0, 4.0])
    np.testing.assert_array_equal(back["y"], [10.0, 20.0, np.nan, 40.0])
    assert back["label"].tolist() == ["a", "b", "c", "d"]
    assert back["t_ns"].dtype == np.int64 and back["valid"].dtype == bool
    assert cols["y"][2] == 30.0  # the caller's columns are left alone
    # float columns carry no min/max statistics (they cannot say a NaN is there)
    meta = pq.ParquetFile(path).metadata.row_group(0)
    names = [meta.column(i).path_in_schema for i in range(meta.num_columns)]
    assert meta.column(names.index("x")).statistics is None
    assert meta.column(names.index("t_ns")).statistics is not None


def test_the_file_is_the_one_pandas_conversion_gives(tmp_path: Path) -> None:
    """Schema, types and the ``pandas`` metadata equal pyarrow's conversion of the DataFrame,
    whether a string column comes as objects or as Labels, every column declared required
    (a stage never writes a null)."""
    df = _frame().assign(ring=["r1", "r2", "r2", "r1"], n=np.arange(4, dtype=np.int8))
    pandas = pa.Table.from_pandas(df, preserve_index=False).schema
    want = pa.schema([f.with_nullable(False) for f in pandas], metadata=pandas.metadata)
    cols: dict[str, np.ndarray | Labels] = {c: v.to_numpy() for c, v in df.items()}
    for ring in (cols["ring"], Labels(np.array([1, 0, 0, 1]), ("r2", "r1"))):
        write_columns({**cols, "ring": ring}, tmp_path / "m.parquet")
        got = pq.read_schema(tmp_path / "m.parquet")
        assert got.equals(want, check_metadata=True)
        assert pq.read_table(tmp_path / "m.parquet").column("ring").to_pylist() == [
            "r1",
            "r2",
            "r2",
            "r1",
        ]


def test_labels_read_back_without_decoding_every_row() -> None:
    arr = pa.array(["b", "a", "b", "b"])
    lab = labels_column(arr)
    assert isinstance(lab, Labels)
    assert lab.decode().tolist() == ["b", "a", "b", "b"] and len(lab) == 4
    assert lab.code("a") == lab.labels.index("a") and lab.code("zz") == -1
    with_null = labels_column(pa.array(["b", None]))
    assert isinstance(with_null, np.ndarray) and with_null.tolist() == ["b", ""]


def _events(path: Path, t: list[int], labels: list[str], cap: int) -> tuple[pd.DataFrame, int]:
    import pyarrow as pa

    from pipeline.io.parquet import SortingWriter

    schema = pa.schema([("t_ns", pa.int64()), ("label", pa.string())])
    w = SortingWriter(path, schema, capacity=cap, distinct=("label",))
    for i in range(0, len(t), 2):  # in small pushes
        w.push(
            {
                "t_ns": np.array(t[i : i + 2], dtype=np.int64),
                "label": np.array(labels[i : i + 2], dtype=object),
            }
        )
    w.close()
    return pq.read_table(path).to_pandas(), w.duplicates


def test_events_that_share_a_time_are_both_kept(tmp_path: Path) -> None:
    """quiet_end and disturbance_start at the same instant are two events; a repeated
    (time, label) is still a duplicate, also when the disorder outlasts the buffer."""
    t = [5, 5, 9, 5, 12, 9, 1, 3]
    labels = ["quiet_end", "disturbance_start", "x", "quiet_end", "y", "x", "a", "b"]
    for cap in (4, 64):
        df, dups = _events(tmp_path / f"e{cap}.parquet", t, labels, cap)
        got = list(zip(df["t_ns"].tolist(), df["label"].tolist(), strict=True))
        assert got == [
            (1, "a"),
            (3, "b"),
            (5, "quiet_end"),
            (5, "disturbance_start"),
            (9, "x"),
            (12, "y"),
        ], cap
        assert dups == 2, cap


@settings(max_examples=80, deadline=None)
@given(
    st.lists(st.one_of(st.text(max_size=6), st.integers(), st.just("pid")), max_size=30),
    st.booleans(),
    st.booleans(),
)
def test_string_column_buffers_are_the_plain_ones(
    values: list, as_numpy: bool, large: bool
) -> None:
    """The joined fast path gives the buffers of one ``str(v).encode()`` per value."""
    from pipeline.io.parquet import arrow_array

    type_ = pa.large_string() if large else pa.string()
    arg = np.array(values, dtype=object) if as_numpy else values
    arr = arrow_array(arg, type_)
    encoded = [str(v).encode("utf-8") for v in values]
    lengths = np.array([len(e) for e in encoded], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64 if large else np.int32)
    arr.validate(full=True)
    assert arr.to_pylist() == [str(v) for v in values]
    if values and len(set(map(str, values))) > 1:  # (a constant column has its own path)
        assert arr.buffers()[1].to_pybytes() == offsets.tobytes()
        assert arr.buffers()[2].to_pybytes() == b"".join(encoded)
