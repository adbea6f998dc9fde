"""Typed readers of the stage outputs of ``docs/contracts.md``: pyarrow and numpy, no pandas.

One reader per contract, so a missing, damaged or incomplete output gives the same one-line
:class:`pipeline.errors.StageError` wherever it is read, naming the file and the contract:

- :func:`read_dynamic`: ``PROCESSED/dynamic/<trial>.parquet`` (contract "dynamic") as a
  :class:`DynamicTable`, whose :meth:`DynamicTable.matrix` gives one ring's column as a
  (samples, modules) array without a pandas pivot;
- :func:`read_dynamic_sidecar`: its ``<trial>.offsets.json``;
- :func:`read_forces`: ``PROCESSED/forces/<trial>.parquet`` (contract "forces") as a
  :class:`Columns` table;
- :func:`read_forces_sidecar`: its ``<trial>.forces.json``;
- :func:`read_ingest_table`: one table of an ingest folder (contract "ingest").

The calibration JSON has its own reader, :mod:`pipeline.io.calibration_json`. The writers are
:func:`pipeline.io.parquet.write_frame` (Parquet, with the missing-value convention) and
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
    names, in file order), the parts of a DataFrame the stages use.
    """

    path: Path
    data: dict[str, npt.NDArray[Any]]

    @property
    def columns(self) -> list[str]:
        """Column names in file order."""
        return list(self.data)

    def __contains__(self, name: object) -> bool:
        return name in self.data

    def __getitem__(self, name: str) -> npt.NDArray[Any]:
        return self.data[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self.data)

    def __len__(self) -> int:
        return len(next(iter(self.data.values()))) if self.data else 0

    def to_frame(self) -> pd.DataFrame:
        """A pandas DataFrame of the same columns (for the reports)."""
        import pandas as pd

        return pd.DataFrame(self.data, columns=list(self.data))


@dataclass
class DynamicTable(Columns):
    """A dynamic table (docs/contracts.md "dynamic"): long format, one row per sample and
    module; :meth:`matrix` reshapes one ring's column to (T, K)."""

    _rings: dict[str, tuple[IntArray, IntArray, IntArray, IntArray]] = field(
        default_factory=dict, repr=False
    )

    @classmethod
    def from_frame(cls, df: pd.DataFrame, source: str = "dynamic table") -> DynamicTable:
        """The table of a DataFrame (e.g. :func:`pipeline.stages.dynamic.compute_dynamic`'s)."""
        data = {str(c): df[c].to_numpy() for c in df.columns}
        return cls(Path(source), data)

    def _index(self, ring: str) -> tuple[IntArray, IntArray, IntArray, IntArray]:
        if ring not in self._rings:
            rows = np.flatnonzero(self.data["ring"] == ring).astype(np.int64)
            t_all = np.asarray(self.data["t_ns"][rows], dtype=np.int64)
            times = np.unique(t_all)
            ti = np.searchsorted(times, t_all).astype(np.int64)
            mi = np.asarray(self.data["module"][rows], dtype=np.int64) - 1
            self._rings[ring] = (times, ti, mi, rows)
        return self._rings[ring]

    def ring_index(self, ring: str) -> tuple[IntArray, IntArray, IntArray]:
        """``(times, sample index, module index)`` of ``ring``'s rows: its sorted unique
        sample times [ns] and, per row, the row's position in them and its module - 1."""
        times, ti, mi, _ = self._index(ring)
        return times, ti, mi

    def rows(self, ring: str) -> IntArray:
        """Row numbers of ``ring``'s rows, in file order."""
        return self._index(ring)[3]

    def matrix(self, ring: str, n_modules: int, column: str, fill: float = np.nan) -> FloatArray:
        """``column`` of ``ring`` as a float (T, K) array over its sorted unique times,
        ``fill`` where a sample has no row for a module (booleans become 1.0 / 0.0)."""
        times, ti, mi = self.ring_index(ring)
        out = np.full((times.size, n_modules), fill)
        out[ti, mi] = np.asarray(self.data[column][self.rows(ring)], dtype=np.float64)
        return out


def _read_parquet(path: Path, contract: str, columns: Sequence[str] | None) -> dict[str, Any]:
    """The columns of ``path`` (those of ``columns`` that it has, all when None)."""
    import pyarrow.parquet as pq

    from pipeline.io.parquet import numpy_column

    if not path.is_file():
        raise StageError(f"{path}: missing input file ({contract})")
    try:
        if columns is not None:
            names = set(pq.read_schema(path).names)
            columns = [c for c in columns if c in names]
        table = pq.read_table(path, columns=columns)
    except Exception as err:  # pyarrow raises several types for a damaged file
        raise StageError(f"{path}: cannot read Parquet ({contract}): {err}") from err
    return {
        name: numpy_column(col.combine_chunks())
        for name, col in zip(table.column_names, table.columns, strict=True)
    }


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

    Raises:
        StageError: missing or unreadable file, or a missing column (names file and contract).
    """
    p = Path(path)
    columns = None if optional is None else [*need, *optional]
    data = _read_parquet(p, "dynamic table", columns)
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
) -> Columns:
    """``<name>.parquet`` of an ingest folder (``ring1``, ``aligned``, ``pose``, ...)."""
    p = Path(folder) / f"{name}.parquet"
    data = _read_parquet(p, "ingest folder", columns)
    _need(data, p, "ingest folder", need)
    return Columns(p, data)


def _read_json(path: Path, contract: str, keys: Sequence[str]) -> dict[str, Any]:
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
    return _read_json(Path(path), "dynamic sidecar", ("quiet_window", "offsets"))


def read_forces_sidecar(path: str | Path) -> dict[str, Any]:
    """The forces table's ``<trial>.forces.json`` (docs/contracts.md "forces")."""
    return _read_json(Path(path), "forces sidecar", ("trial", "error_budget"))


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
