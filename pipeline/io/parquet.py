"""Streaming Parquet: row groups written as they come, sorted by time with bounded memory.

:class:`RowGroupWriter` appends one row group per call. :class:`SortingWriter` sits in front of
it for a time-stamped stream that arrives roughly, not exactly, in time order (file order of an
MCAP log): it holds at most ``capacity`` rows, sorts them by ``t_ns``, writes all but the newest
quarter and keeps those to merge with what comes next. Out-of-order samples (earlier than one
already seen) and duplicates (same ``t_ns`` as a sample kept) are counted; duplicates are
dropped, the first one kept. A sample older than what was already written (disorder longer
than the buffer) switches the stream to a final full sort at :meth:`SortingWriter.close`, the
only case whose memory grows with the stream's length.

:func:`write_columns` writes a stage's table of numpy columns (dynamic, forces) with the
project's one missing-value convention (``docs/contracts.md``): NaN, never Parquet NULL, in
float columns, and the values of invalid samples NaN. String columns of few distinct values
travel as :class:`Labels` (codes into their labels), so neither writing nor reading them
makes one Python string per row. No pandas: callers that want a DataFrame build one.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from pipeline.io.labels import Labels

#: rows buffered per stream before a row group is written
DEFAULT_CAPACITY = 65536


# pyarrow's own numpy conversions (pa.array, Array.to_numpy) import pandas on first use, which
# costs more than a whole small ingest; these build and read the buffers directly instead.


def arrow_array(values: Any, type_: pa.DataType) -> pa.Array:
    """An Arrow array (no nulls) from a numpy array or list: numbers, bools or strings."""
    if pa.types.is_string(type_) or pa.types.is_large_string(type_):
        n = len(values)
        off_t = np.int64 if pa.types.is_large_string(type_) else np.int32
        if n and isinstance(values, np.ndarray) and bool((values == values[0]).all()):
            one = str(values[0]).encode("utf-8")  # constant column (ring name, frame id)
            offsets = (np.arange(n + 1, dtype=np.int64) * len(one)).astype(off_t)
            return pa.Array.from_buffers(
                type_, n, [None, pa.py_buffer(offsets), pa.py_buffer(one * n)]
            )
        lengths, data = _utf8(values)
        offsets = np.zeros(n + 1, dtype=off_t)
        if n:
            np.cumsum(lengths, out=offsets[1:])
        return pa.Array.from_buffers(type_, n, [None, pa.py_buffer(offsets), pa.py_buffer(data)])
    if pa.types.is_boolean(type_):
        b = np.asarray(values, dtype=bool)
        bits = np.packbits(b, bitorder="little")
        return pa.Array.from_buffers(type_, b.size, [None, pa.py_buffer(bits)])
    dtype = np.dtype(type_.to_pandas_dtype())
    arr = np.ascontiguousarray(values, dtype=dtype)
    return pa.Array.from_buffers(type_, arr.size, [None, pa.py_buffer(arr)])


def _utf8(values: Any) -> tuple[npt.NDArray[np.int64], bytes]:
    """Byte lengths and concatenated UTF-8 of ``str(v)`` for each value (a string column's
    buffers); all-ASCII ``str`` values are joined before encoding (no bytes object per row),
    which gives the same bytes."""
    items = values.tolist() if isinstance(values, np.ndarray) else list(values)
    if set(map(type, items)) <= {str}:
        text = "".join(items)
        if text.isascii():  # one byte per character
            return np.fromiter(map(len, items), np.int64, len(items)), text.encode("ascii")
    encoded = [str(v).encode("utf-8") for v in items]
    return np.fromiter(map(len, encoded), np.int64, len(encoded)), b"".join(encoded)


def numpy_column(arr: pa.Array, copy: bool = True) -> np.ndarray[Any, Any]:
    """A numpy copy of an Arrow array read from our files (nulls become NaN / "" / False).

    ``copy=False``: a number column without nulls is a view of the Arrow buffer (which it
    keeps alive) instead of a copy."""
    n, off = len(arr), arr.offset
    bufs = arr.buffers()
    t = arr.type
    if pa.types.is_string(t) or pa.types.is_large_string(t):
        out = np.empty(n, dtype=object)
        if arr.null_count == 0 and n:  # few distinct labels: decode each once
            enc = arr.dictionary_encode()
            labels = np.empty(len(enc.dictionary), dtype=object)
            labels[:] = enc.dictionary.to_pylist()
            out[:] = labels[numpy_column(enc.indices)]
        else:
            out[:] = [v if v is not None else "" for v in arr.to_pylist()]
        return out
    if pa.types.is_boolean(t):
        bits = np.unpackbits(np.frombuffer(bufs[1], np.uint8), bitorder="little")
        res = bits[off : off + n].astype(bool)
    else:
        dtype = np.dtype(t.to_pandas_dtype())
        res = np.frombuffer(bufs[1], dtype=dtype)[off : off + n]
        if copy or arr.null_count:
            res = res.copy()
    valid = _validity(bufs[0], off, n) if arr.null_count else None
    if valid is not None:
        if res.dtype.kind == "f":
            res[~valid] = np.nan
        elif res.dtype.kind == "b":
            res[~valid] = False
        else:
            raise ValueError("null values in an integer column")
    return res


def _validity(buf: pa.Buffer | None, off: int, n: int) -> np.ndarray[Any, Any] | None:
    if buf is None:
        return None
    bits = np.unpackbits(np.frombuffer(buf, np.uint8), bitorder="little")
    out: np.ndarray[Any, Any] = bits[off : off + n].astype(bool)
    return out


def _options(schema: pa.Schema) -> dict[str, Any]:
    """Writer options: snappy, Parquet's default codec, which every reader has (zstd made a
    dynamic table 25 % smaller for 70 % more write time: 0.13 against 0.075 s for 264 k rows);
    dictionary encoding only for string columns (labels, frame ids), where it pays; on float
    columns it costs most of the write time for nothing.

    No min/max statistics on float columns: Parquet statistics leave NaN out and cannot say
    a column holds one, and DuckDB (2.0) then folds ``isnan(x)`` to false for the whole row
    group, so a NaN-aware query would miss every missing value (``tests/test_readers.py``).
    """
    strings = [
        f.name for f in schema if pa.types.is_string(f.type) or pa.types.is_large_string(f.type)
    ]
    stats = [f.name for f in schema if not pa.types.is_floating(f.type)]
    return {"compression": "snappy", "use_dictionary": strings, "write_statistics": stats}


class RowGroupWriter:
    """Append columns to a Parquet file as row groups; the file always has ``schema``."""

    def __init__(self, path: str | Path, schema: pa.Schema) -> None:
        self.path = Path(path)
        self.schema = schema
        self._writer: pq.ParquetWriter | None = None
        self.rows = 0

    def write(self, columns: Mapping[str, Any]) -> None:
        """Write one row group from arrays keyed by the schema's field names."""
        table = pa.Table.from_arrays(
            [arrow_array(columns[f.name], f.type) for f in self.schema], schema=self.schema
        )
        if table.num_rows == 0:
            return
        if self._writer is None:
            self._writer = pq.ParquetWriter(self.path, self.schema, **_options(self.schema))
        self._writer.write_table(table)
        self.rows += table.num_rows

    def close(self) -> None:
        """Finish the file (an empty table with the schema if nothing was written)."""
        if self._writer is None:
            empty = pa.Table.from_arrays(
                [arrow_array([], f.type) for f in self.schema], schema=self.schema
            )
            pq.write_table(empty, self.path, **_options(self.schema))
        else:
            self._writer.close()
            self._writer = None


def _concat(parts: Sequence[Mapping[str, np.ndarray[Any, Any]]]) -> dict[str, Any]:
    keys = parts[0].keys()
    return {k: np.concatenate([p[k] for p in parts]) for k in keys}


def _take(
    cols: Mapping[str, Any], idx: npt.NDArray[np.intp] | npt.NDArray[np.bool_] | slice
) -> dict[str, Any]:
    return {k: v[idx] for k, v in cols.items()}


class SortingWriter:
    """Time-sort and de-duplicate a stream on its way to a :class:`RowGroupWriter`.

    ``on_rows`` is called with every block of rows written, in time order (unless
    :attr:`resorted`), so statistics can be gathered without reading the file back.

    With ``distinct`` column names (the events stream's ``label``), a sample is a duplicate
    only when those columns also equal a kept sample's of the same ``t_ns``: two different
    events may share a time.

    Attributes:
        n_in: samples received.
        out_of_order: samples earlier than a sample received before them.
        duplicates: samples dropped because their ``t_ns`` (and ``distinct`` columns) equal
            one already kept.
        steps: with ``step_ns`` set, the time spans ``(t_start_ns, t_end_ns)`` (merged, sorted)
            that samples arriving more than ``step_ns`` before the latest one received before
            them fall back into, from the late sample's time to that latest time. Long
            disorder and a clock that stepped back both make them; only after a clock step
            do two stretches of the stream share these times (twice the usual sample density).
    """

    def __init__(
        self,
        path: str | Path,
        schema: pa.Schema,
        capacity: int = DEFAULT_CAPACITY,
        on_rows: Callable[[Mapping[str, Any]], None] | None = None,
        step_ns: int | None = None,
        distinct: Sequence[str] = (),
    ) -> None:
        self.out = RowGroupWriter(path, schema)
        self.distinct = tuple(distinct)
        self._last_keys: set[tuple[Any, ...]] = set()
        self.on_rows = on_rows
        self.capacity = capacity
        self._parts: list[dict[str, Any]] = []
        self._rows = 0
        self._max_seen: int | None = None
        self._last_written: int | None = None
        self._late = False
        self.n_in = 0
        self.out_of_order = 0
        self.duplicates = 0
        self.step_ns = step_ns
        self.steps: list[tuple[int, int]] = []

    def push(self, columns: Mapping[str, Any]) -> None:
        """Add samples (arrays keyed by column name, including int64 ``t_ns``)."""
        t = np.asarray(columns["t_ns"], dtype=np.int64)
        if t.size == 0:
            return
        self.n_in += t.size
        prior = np.iinfo(np.int64).min if self._max_seen is None else self._max_seen
        run = np.maximum.accumulate(np.concatenate([[prior], t]))[:-1]
        self.out_of_order += int(np.count_nonzero(t < run))
        if self.step_ns is not None:
            back = np.flatnonzero(run > t + self.step_ns)
            if back.size:
                spans = list(zip(t[back].tolist(), run[back].tolist(), strict=True))
                self.steps = merge_spans(self.steps + spans)
        self._max_seen = int(max(prior, int(t.max())))
        if self._last_written is not None and int(t.min()) < self._last_written:
            self._late = True
        self._parts.append(dict(columns))
        self._rows += t.size
        if self._rows >= self.capacity:
            self._flush(keep=self.capacity // 4)

    def _flush(self, keep: int) -> None:
        if not self._parts:
            return
        cols = _concat(self._parts)
        order = np.argsort(cols["t_ns"], kind="stable")
        cols = _take(cols, order)
        n = cols["t_ns"].size
        cut = max(n - keep, 0)
        if cut and keep:  # never split equal times between the written and the kept part
            t = cols["t_ns"]
            cut = int(np.searchsorted(t, t[cut - 1], side="right"))
            cut = min(cut, n)
        head, tail = _take(cols, slice(0, cut)), _take(cols, slice(cut, n))
        self._write(head)
        self._parts = [tail] if tail["t_ns"].size else []
        self._rows = tail["t_ns"].size

    def _write(self, cols: dict[str, Any]) -> None:
        t = cols["t_ns"]
        if t.size == 0:
            return
        if self._late:  # written as received; sorted in close()
            self.out.write(cols)
            return
        dup = self._duplicates(cols)
        self.duplicates += int(np.count_nonzero(dup))
        kept = _take(cols, ~dup)
        self.out.write(kept)
        if self.on_rows is not None:
            self.on_rows(kept)
        self._last_written = int(t[-1])

    def close(self) -> None:
        """Write what is buffered and finish the file (full sort if disorder was too long)."""
        self._flush(keep=0)
        self.out.close()
        if self._late:
            table = pq.read_table(self.out.path)
            t = numpy_column(table.column("t_ns").combine_chunks())
            order = np.argsort(t, kind="stable")
            table = table.take(arrow_array(order, pa.int64()))
            t = t[order]
            self._last_written, self._last_keys = None, set()
            cols = {"t_ns": t} | {
                c: numpy_column(table.column(c).combine_chunks()) for c in self.distinct
            }
            keep = ~self._duplicates(cols)
            self.duplicates += int(np.count_nonzero(~keep))
            table = table.filter(arrow_array(keep, pa.bool_()))
            pq.write_table(
                table, self.out.path, row_group_size=self.capacity, **_options(table.schema)
            )
            self.out.rows = table.num_rows
        else:
            self.out.rows = self.out.rows

    def _duplicates(self, cols: Mapping[str, Any]) -> npt.NDArray[np.bool_]:
        """Rows (sorted by ``t_ns``) equal in ``t_ns`` and ``distinct`` to an earlier row, or to
        a row of the last time already written."""
        t = cols["t_ns"]
        dup = np.zeros(t.size, dtype=bool)
        same = np.zeros(t.size, dtype=bool)
        same[1:] = t[1:] == t[:-1]
        if self._last_written is not None:
            same[0] = t[0] == self._last_written
        if not self.distinct:
            dup = same
        elif same.any():
            keys = list(zip(*(cols[c].tolist() for c in self.distinct), strict=True))
            seen = self._last_keys if same[0] else set()
            for i in range(t.size):
                if not same[i]:
                    seen = set()
                dup[i] = keys[i] in seen
                seen.add(keys[i])
        if t.size and self.distinct:
            last = t == t[-1]
            prev = self._last_keys if self._last_written == int(t[-1]) else set()
            tail = zip(*(np.asarray(cols[c])[last].tolist() for c in self.distinct), strict=True)
            self._last_keys = prev | set(tail)
        return dup

    @property
    def resorted(self) -> bool:
        """True when disorder outlasted the buffer: ``on_rows`` then saw rows out of order."""
        return self._late

    @property
    def rows(self) -> int:
        """Rows in the finished file."""
        return self.out.rows


def merge_spans(spans: Sequence[tuple[int, int]]) -> list[tuple[int, int]]:
    """Union of closed time spans ``(start, end)`` as sorted, disjoint spans."""
    out: list[tuple[int, int]] = []
    for a, b in sorted(spans):
        if out and a <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


#: what reads a stream file batch by batch: ``read(path, columns, batch_size)``, as
#: :func:`iter_batches` (ingest also serves the streams it still holds from memory)
BatchReader = Callable[[Path, Sequence[str] | None, int], Iterator[dict[str, np.ndarray[Any, Any]]]]


def iter_batches(
    path: str | Path, columns: Sequence[str] | None = None, batch_size: int = DEFAULT_CAPACITY
) -> Iterator[dict[str, np.ndarray[Any, Any]]]:
    """Read a Parquet file in batches of numpy columns (strings as object arrays)."""
    f = pq.ParquetFile(path)
    for rb in f.iter_batches(batch_size=batch_size, columns=list(columns) if columns else None):
        out: dict[str, np.ndarray[Any, Any]] = {}
        for name, col in zip(rb.schema.names, rb.columns, strict=True):
            out[name] = numpy_column(col)
        yield out


# ---- stage outputs: numpy columns with the missing-value convention (docs/contracts.md) -------


def labels_column(arr: pa.Array, copy: bool = True) -> Labels | np.ndarray[Any, Any]:
    """A string (or dictionary-of-strings) Arrow array without nulls as :class:`Labels`; any
    other array as :func:`numpy_column` gives it (``copy`` as there)."""
    if pa.types.is_dictionary(arr.type) and arr.null_count == 0:
        labels = tuple(str(v) for v in arr.dictionary.to_pylist())
        return Labels(numpy_column(arr.indices), labels)
    if pa.types.is_dictionary(arr.type):
        arr = arr.dictionary_decode()
    if (pa.types.is_string(arr.type) or pa.types.is_large_string(arr.type)) and not arr.null_count:
        return labels_column(arr.dictionary_encode())
    return numpy_column(arr, copy)


def string_type() -> pa.DataType:
    """The Arrow type pandas gives a column of ``str`` (``large_string`` from pandas 3 on,
    ``string`` before), so a table written from numpy reads back as one written from pandas."""
    return pa.large_string() if int(_pandas_version().split(".")[0]) >= 3 else pa.string()


def _pandas_version() -> str:
    """The installed pandas' version, without importing pandas when it is not loaded yet."""
    loaded = sys.modules.get("pandas")
    if loaded is not None:
        return str(loaded.__version__)
    from importlib.metadata import version

    return version("pandas")


def pandas_metadata(schema: pa.Schema) -> dict[bytes, bytes]:
    """The ``pandas`` schema metadata pyarrow writes for a DataFrame of these columns (no
    index; int, float, bool and ``str`` columns), so that the file is the one
    ``pa.Table.from_pandas`` would have given and pandas reads it back to the same dtypes."""
    large = pa.types.is_large_string(string_type())
    strings = ("object", "str") if large else ("unicode", "object")
    columns = []
    for f in schema:
        if pa.types.is_string(f.type) or pa.types.is_large_string(f.type):
            pandas_type, numpy_type = strings
        else:
            pandas_type = numpy_type = np.dtype(f.type.to_pandas_dtype()).name
        columns.append(
            {
                "name": f.name,
                "field_name": f.name,
                "pandas_type": pandas_type,
                "numpy_type": numpy_type,
                "metadata": None,
            }
        )
    doc = {
        "index_columns": [],
        "column_indexes": [],
        "columns": columns,
        "attributes": {},
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": _pandas_version(),
    }
    return {b"pandas": json.dumps(doc).encode("utf8")}


def _arrow_column(values: np.ndarray[Any, Any] | Labels) -> pa.Array:
    if isinstance(values, Labels):
        labels = arrow_array(np.asarray(values.labels, dtype=object), string_type())
        codes = np.ascontiguousarray(values.codes, dtype=np.int32)
        return pc.take(labels, arrow_array(codes, pa.int32()))
    v = np.asarray(values)
    if v.dtype.kind in "OUS":
        return arrow_array(v, string_type())
    if v.dtype.kind == "b":
        return arrow_array(v, pa.bool_())
    return arrow_array(v, pa.from_numpy_dtype(v.dtype))


def write_columns(
    columns: Mapping[str, np.ndarray[Any, Any] | Labels],
    path: str | Path,
    invalid: Mapping[str, Sequence[str]] | None = None,
) -> None:
    """Write a stage's table of numpy columns to Parquet with the missing-value convention.

    Float columns keep NaN as NaN (never a Parquet NULL); string columns (object arrays or
    :class:`Labels`) are written as pandas would, with the ``pandas`` metadata
    (:func:`pandas_metadata`), every column declared required (not nullable), and the
    options of every output (snappy; dictionary encoding for strings; no float statistics).

    Args:
        columns: the table, in column order (1-D arrays of one length).
        path: the file to write (callers pass the temporary path of :func:`atomic_path`).
        invalid: ``{flag column: value columns}``: the value columns are written as NaN on
            rows whose boolean flag is false (the values of an invalid sample are not data);
            columns not in the table are skipped. ``columns`` itself is not modified.
    """
    table = columns_table(columns, invalid)
    pq.write_table(table, path, **_options(table.schema))


def columns_table(
    columns: Mapping[str, np.ndarray[Any, Any] | Labels],
    invalid: Mapping[str, Sequence[str]] | None = None,
) -> pa.Table:
    """The Arrow table :func:`write_columns` writes (same arguments)."""
    data = dict(columns)
    for flag, cols in (invalid or {}).items():
        ok = np.asarray(data[flag], dtype=bool)
        for c in cols:
            if c in data:
                data[c] = np.where(ok, np.asarray(data[c], dtype=np.float64), np.nan)
    arrays = [_arrow_column(v) for v in data.values()]
    # required columns: a stage never writes a null (missing values are NaN), and a required
    # column has no definition levels to encode (a third of a dynamic table's write)
    fields = [pa.field(name, a.type, nullable=False) for name, a in zip(data, arrays, strict=True)]
    schema = pa.schema(fields)
    schema = schema.with_metadata(pandas_metadata(schema))
    return pa.Table.from_arrays(arrays, schema=schema)


def release_arrow_memory() -> None:
    """Hand the memory Arrow's pool keeps of freed tables back to the system.

    Arrow's allocator (mimalloc) keeps what a table held mapped after the table is gone, so a
    stage that reads a large table, copies out its columns and drops it would otherwise carry
    the table's size in its resident memory until the allocator decays it: 270 MB of the
    1-hour trial's ingest tables in ``dynamic`` (docs/reliability.md "Long logs")."""
    pa.default_memory_pool().release_unused()


class ColumnsWriter:
    """:func:`write_columns` in parts: each :meth:`write` appends its columns as one row
    group (same schema, options and conventions), so a stage can write a table it never holds
    whole. :meth:`close` finishes the file; parts with another schema are refused."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._writer: pq.ParquetWriter | None = None
        self.rows = 0

    def write(
        self,
        columns: Mapping[str, np.ndarray[Any, Any] | Labels],
        invalid: Mapping[str, Sequence[str]] | None = None,
    ) -> None:
        """Append one part (arguments as :func:`write_columns`')."""
        table = columns_table(columns, invalid)
        if self._writer is None:
            self._writer = pq.ParquetWriter(self.path, table.schema, **_options(table.schema))
        elif not table.schema.equals(self._writer.schema, check_metadata=True):
            raise ValueError(f"{self.path}: a part with another schema: {table.schema}")
        self._writer.write_table(table)
        self.rows += table.num_rows

    def close(self) -> None:
        """Finish the file (nothing written: no file)."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None
