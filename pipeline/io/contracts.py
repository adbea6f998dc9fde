"""Typed readers of the stage outputs of ``docs/contracts.md``: pyarrow and numpy, no pandas.

One reader per contract, so a missing, damaged or incomplete output gives the same one-line
:class:`pipeline.errors.StageError` wherever it is read, naming the file and the contract:

- :func:`read_dynamic`: ``PROCESSED/dynamic/<trial>.parquet`` (contract "dynamic") as a
  :class:`DynamicTable`, whose :meth:`DynamicTable.matrix` gives one ring's column as a
  (samples, modules) array without a pandas pivot (a reshape when the rows are in the order
  ``dynamic`` writes them);
- :func:`read_dynamic_sidecar`: its ``<trial>.offsets.json``;
- :func:`read_forces`: ``PROCESSED/forces/<trial>.parquet`` (contract "forces") as a
  :class:`Columns` table;
- :func:`read_forces_sidecar`: its ``<trial>.forces.json``;
- :func:`read_ingest_table`: one table of an ingest folder (contract "ingest").

The calibration JSON has its own reader, :mod:`pipeline.io.calibration_json`. The writers are
:func:`pipeline.io.parquet.write_columns` (Parquet, with the missing-value convention) and
:func:`pipeline.io.atomic.write_json`.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from pipeline.errors import StageError
from pipeline.io.labels import Labels

if TYPE_CHECKING:  # pandas only for the consumers that want a DataFrame (reports)
    import pandas as pd

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: columns every dynamic table has (docs/contracts.md "dynamic")
DYNAMIC_COLUMNS = (
    "t_ns",
    "ring",
    "module",
    "dp_pa",
    "static_dp_pa",
    "dynamic_dp_pa",
    "valid",
    "gx",
    "gy",
    "gz",
    "roll_rad",
    "pitch_rad",
)
#: columns every forces table has besides the per-ring ones (docs/contracts.md "forces")
FORCES_COLUMNS = ("t_ns", "fy_n", "fz_n", "static_fy_n", "static_fz_n", "roll_rad", "pitch_rad")


@dataclass
class Columns:
    """A table as numpy columns (strings as object arrays), read from ``path``.

    Supports ``name in table``, ``table[name]``, ``len(table)`` and :attr:`columns` (the
    names, in file order), the parts of a DataFrame the stages use. A string column of few
    labels may be held as :class:`pipeline.io.labels.Labels` (as read, or as a stage built
    it): ``table[name]`` decodes it once, :meth:`labels` gives it without decoding.
    """

    path: Path
    data: dict[str, npt.NDArray[Any] | Labels]

    @property
    def columns(self) -> list[str]:
        """Column names in file order."""
        return list(self.data)

    def __contains__(self, name: object) -> bool:
        return name in self.data

    def __getitem__(self, name: str) -> npt.NDArray[Any]:
        v = self.data[name]
        if isinstance(v, Labels):
            v = self.data[name] = v.decode()
        return v

    def __iter__(self) -> Iterator[str]:
        return iter(self.data)

    def __len__(self) -> int:
        return len(next(iter(self.data.values()))) if self.data else 0

    def labels(self, name: str) -> Labels:
        """A string column as codes into its distinct labels (no decoding)."""
        v = self.data[name]
        if isinstance(v, Labels):
            return v
        labels, codes = np.unique(np.asarray(v, dtype=str), return_inverse=True)
        return Labels(codes.reshape(-1), tuple(str(x) for x in labels))

    def to_frame(self) -> pd.DataFrame:
        """A pandas DataFrame of the same columns (for the reports)."""
        import pandas as pd

        return pd.DataFrame({c: self[c] for c in self.data}, columns=list(self.data), copy=True)


@dataclass(frozen=True)
class RingRows:
    """Where one ring's rows lie in a dynamic table.

    Attributes:
        times: its sorted unique sample times [ns], shape (T,).
        rows: its row numbers in file order.
        block: ``(first row, K)`` when the rows are the layout ``dynamic`` writes, one
            contiguous block, sample-major and module-minor with modules 1..K and strictly
            increasing times, so a column is a reshape; else None.
    """

    times: IntArray
    rows: IntArray
    block: tuple[int, int] | None

    def index(self, t_ns: IntArray, module: npt.NDArray[Any]) -> tuple[IntArray, IntArray]:
        """Per row: its position in :attr:`times` and its module - 1."""
        if self.block is not None:
            k = self.block[1]
            return (
                np.repeat(np.arange(self.times.size, dtype=np.int64), k),
                np.tile(np.arange(k, dtype=np.int64), self.times.size),
            )
        t_all = np.asarray(t_ns[self.rows], dtype=np.int64)
        ti = np.searchsorted(self.times, t_all).astype(np.int64)
        return ti, np.asarray(module[self.rows], dtype=np.int64) - 1


def _ring_rows(rows: IntArray, t_ns: npt.NDArray[Any], module: npt.NDArray[Any]) -> RingRows:
    """:class:`RingRows` of the rows ``rows`` (sorted) of one ring."""
    n = rows.size
    if n and rows[-1] - rows[0] + 1 == n:
        r0 = int(rows[0])
        mod = np.asarray(module[r0 : r0 + n])
        k = int(mod.max())
        if k >= 1 and n % k == 0:
            t2 = np.asarray(t_ns[r0 : r0 + n], dtype=np.int64).reshape(-1, k)
            times = t2[:, 0]
            if (
                np.array_equal(mod.reshape(-1, k), np.broadcast_to(np.arange(1, k + 1), t2.shape))
                and (t2 == times[:, None]).all()
                and bool((np.diff(times) > 0).all())
            ):
                return RingRows(times.copy(), rows, (r0, k))
    times = np.unique(np.asarray(t_ns[rows], dtype=np.int64))
    return RingRows(times, rows, None)


@dataclass
class DynamicTable(Columns):
    """A dynamic table (docs/contracts.md "dynamic"): long format, one row per sample and
    module; :meth:`matrix` reshapes one ring's column to (T, K)."""

    _rings: dict[str, RingRows] = field(default_factory=dict, repr=False)

    @classmethod
    def from_frame(cls, df: pd.DataFrame, source: str = "dynamic table") -> DynamicTable:
        """The table of a DataFrame (e.g. one read with pandas)."""
        data: dict[str, npt.NDArray[Any] | Labels] = {str(c): df[c].to_numpy() for c in df.columns}
        return cls(Path(source), data)

    def _index(self, ring: str) -> RingRows:
        if ring not in self._rings:
            lab = self.labels("ring")
            rows = np.flatnonzero(lab.codes == lab.code(ring)).astype(np.int64)
            self._rings[ring] = _ring_rows(rows, self["t_ns"], self["module"])
        return self._rings[ring]

    def ring_index(self, ring: str) -> tuple[IntArray, IntArray, IntArray]:
        """``(times, sample index, module index)`` of ``ring``'s rows: its sorted unique
        sample times [ns] and, per row, the row's position in them and its module - 1."""
        rr = self._index(ring)
        ti, mi = rr.index(self["t_ns"], self["module"])
        return rr.times, ti, mi

    def rows(self, ring: str) -> IntArray:
        """Row numbers of ``ring``'s rows, in file order."""
        return self._index(ring).rows

    def times(self, ring: str) -> IntArray:
        """``ring``'s sorted unique sample times [ns]."""
        return self._index(ring).times

    def matrix(self, ring: str, n_modules: int, column: str, fill: float = np.nan) -> FloatArray:
        """``column`` of ``ring`` as a float (T, K) array over its sorted unique times,
        ``fill`` where a sample has no row for a module (booleans become 1.0 / 0.0).

        For rows in the order ``dynamic`` writes them and a float column, a read-only view
        of the column (no copy); copy it to modify it."""
        rr = self._index(ring)
        values = self[column]
        if rr.block is not None and rr.block[1] == n_modules:
            r0, k = rr.block
            part = values[r0 : r0 + rr.rows.size]
            out: FloatArray
            if part.dtype == np.float64:
                out = part.reshape(-1, k).view()
                out.flags.writeable = False
                return out
            return np.array(part, dtype=np.float64).reshape(-1, k)
        ti, mi = rr.index(self["t_ns"], self["module"])
        out = np.full((rr.times.size, n_modules), fill)
        out[ti, mi] = np.asarray(values[rr.rows], dtype=np.float64)
        return out

    def samples(self, ring: str, column: str) -> FloatArray:
        """A per-sample float column of ``ring`` (the attitude: the same on every module's
        row) at its sorted unique times, from each sample's last row in file order; shape
        (T,)."""
        rr = self._index(ring)
        values = self[column]
        if rr.block is not None:
            r0, k = rr.block
            return np.array(values[r0 + k - 1 : r0 + rr.rows.size : k], dtype=np.float64)
        ti, _ = rr.index(self["t_ns"], self["module"])
        out = np.full(rr.times.size, np.nan)
        out[ti] = values[rr.rows]
        return out


def _read_parquet(
    path: Path, contract: str, columns: Sequence[str] | None, copy: bool = True
) -> dict[str, npt.NDArray[Any] | Labels]:
    """The columns of ``path`` (those of ``columns`` that it has, all when None); string
    columns as :class:`pipeline.io.labels.Labels` (read as dictionaries, no row decoded);
    ``copy=False``: number columns as views of the buffers pyarrow read (no copy)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from pipeline.io.parquet import labels_column

    if not path.is_file():
        raise StageError(f"{path}: missing input file ({contract})")
    try:
        schema = pq.read_schema(path)
        names = set(schema.names)
        if columns is not None:
            columns = [c for c in columns if c in names]
        strings = [
            f.name
            for f in schema
            if (pa.types.is_string(f.type) or pa.types.is_large_string(f.type))
            and (columns is None or f.name in columns)
        ]
        pf = pq.ParquetFile(path, read_dictionary=strings)
        table = pf.read(columns=columns, use_threads=False)
        if strings:
            table = table.unify_dictionaries()
    except Exception as err:  # pyarrow raises several types for a damaged file
        raise StageError(f"{path}: cannot read Parquet ({contract}): {err}") from err
    return {
        name: labels_column(_one_array(col), copy)
        for name, col in zip(table.column_names, table.columns, strict=True)
    }


def _one_array(col: Any) -> Any:
    """A column read from Parquet as one Arrow array: its chunk when it has one (a file of one
    row group; ``combine_chunks`` would copy it), else the chunks concatenated."""
    return col.chunk(0) if col.num_chunks == 1 else col.combine_chunks()


def _need(data: dict[str, Any], path: Path, contract: str, columns: Sequence[str]) -> None:
    missing = [c for c in columns if c not in data]
    if missing:
        raise StageError(f"{path}: missing column(s) {', '.join(map(repr, missing))} ({contract})")


def read_dynamic(
    path: str | Path,
    need: Sequence[str] = DYNAMIC_COLUMNS,
    optional: Sequence[str] | None = None,
) -> DynamicTable:
    """A dynamic table; every column of ``need`` must be there. With ``optional`` given,
    only ``need`` and those of ``optional`` the file has are read (else every column).
    Number columns are views of the buffers pyarrow read (no copy of the largest table).

    Raises:
        StageError: missing or unreadable file, or a missing column (names file and contract).
    """
    p = Path(path)
    columns = None if optional is None else [*need, *optional]
    data = _read_parquet(p, "dynamic table", columns, copy=False)
    _need(data, p, "dynamic table", need)
    return DynamicTable(p, data)


def read_forces(
    path: str | Path, need: Sequence[str] = FORCES_COLUMNS, columns: Sequence[str] | None = None
) -> Columns:
    """A forces table (only ``columns`` when given); every column of ``need`` must be there."""
    p = Path(path)
    data = _read_parquet(p, "forces table", columns)
    _need(data, p, "forces table", [c for c in need if columns is None or c in columns])
    return Columns(p, data)


def read_ingest_table(
    folder: str | Path,
    name: str,
    need: Sequence[str] = ("t_ns",),
    columns: Sequence[str] | None = None,
    copy: bool = True,
) -> Columns:
    """``<name>.parquet`` of an ingest folder (``ring1``, ``aligned``, ``pose``, ...).

    ``copy=False``: number columns as views of the buffers pyarrow read (for a reader that
    copies or only reads them)."""
    p = Path(folder) / f"{name}.parquet"
    data = _read_parquet(p, "ingest folder", columns, copy)
    _need(data, p, "ingest folder", need)
    return Columns(p, data)


def read_json_object(path: Path, contract: str, keys: Sequence[str] = ()) -> dict[str, Any]:
    """A JSON object file holding ``keys``; a missing, unreadable or other file stops with one
    line naming it and ``contract`` (what the file should be)."""
    if not path.is_file():
        raise StageError(f"{path}: missing input file ({contract})")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise StageError(f"{path}: cannot read JSON ({contract}): {err}") from err
    if not isinstance(doc, dict):
        raise StageError(f"{path}: expected a JSON object ({contract})")
    missing = [k for k in keys if k not in doc]
    if missing:
        raise StageError(f"{path}: missing key(s) {', '.join(missing)} ({contract})")
    return doc


def read_dynamic_sidecar(path: str | Path) -> dict[str, Any]:
    """The dynamic table's ``<trial>.offsets.json`` (keys: docs/dynamic-forces.md "Outputs")."""
    return read_json_object(Path(path), "dynamic sidecar", ("quiet_window", "offsets"))


def read_forces_sidecar(path: str | Path) -> dict[str, Any]:
    """The forces table's ``<trial>.forces.json`` (docs/contracts.md "forces")."""
    return read_json_object(Path(path), "forces sidecar", ("trial", "error_budget"))


def check_dynamic_ring(table: DynamicTable, ring: str, n_modules: int) -> None:
    """Check that ``ring`` of a dynamic table is complete: rows for it, modules exactly
    1..``n_modules`` (the manifest's K) and at most one row per sample and module
    (docs/contracts.md "dynamic": one row per sample and module).

    Raises:
        StageError: naming the file, the ring and the contract.
    """
    p, contract = table.path, "dynamic table"
    rows = table.rows(ring)
    if rows.size == 0:
        rings = ", ".join(sorted({str(r) for r in table["ring"]}))
        raise StageError(f"{p}: no rows for ring {ring!r} (rings: {rings}) ({contract})")
    found = np.unique(np.asarray(table["module"][rows], dtype=np.int64))
    if not np.array_equal(found, np.arange(1, n_modules + 1)):
        raise StageError(
            f"{p}: ring {ring!r} has modules {found.tolist()}, manifest has 1..{n_modules} "
            f"({contract})"
        )
    times, ti, mi = table.ring_index(ring)
    flat = ti * n_modules + mi
    if np.unique(flat).size != flat.size:
        dup = int(times[np.flatnonzero(np.bincount(flat) > 1)[0] // n_modules])
        raise StageError(f"{p}: ring {ring!r}: duplicate module rows at t_ns={dup} ({contract})")


def read_dynamic_ring(
    path: str | Path, ring: str, n_modules: int, need: Sequence[str] = DYNAMIC_COLUMNS
) -> DynamicTable:
    """A dynamic table read for one ring: only the columns of ``need`` (all required), with
    :func:`check_dynamic_ring` passed, so that :meth:`DynamicTable.matrix` of ``ring`` holds
    every module and no sample twice.

    Raises:
        StageError: missing or unreadable file, a missing column, or a ring that is absent,
            has other modules than 1..K or a duplicate row (names file and contract).
    """
    table = read_dynamic(path, need, optional=())
    check_dynamic_ring(table, ring, n_modules)
    return table
