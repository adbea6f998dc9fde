"""An ingest folder's rings read a stretch of samples at a time (docs/contracts.md "ingest"),
for ``dynamic`` on a long trial (:mod:`pipeline.estimation.dynamic_chunked`).

:func:`chunk_source` looks once at the times of every ring (``<ring>.parquet``'s ``t_ns``,
batch by batch: how many, first and last, the median spacing exactly,
:func:`pipeline.io.dynamic_chunks.exact_medians`) and at ``aligned.parquet``'s ``ring``
column (each ring's rows must be one block, in the ring file's order), then gives readers
that stream any ring forward, holding the stretch asked for and one Arrow batch. Each stretch
is the :class:`pipeline.estimation.dynamic.RingData` that
:func:`pipeline.io.ingest_rings.read_ingest` gives for those samples, value for value.
Where the folder is not so (rows interleaved, a count that differs, times not increasing, a
missing column) :func:`chunk_source` returns None and the caller reads the folder whole
(which names what is wrong).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from pipeline.config import Campaign, Ring
from pipeline.errors import StageError
from pipeline.estimation.dynamic import RingData
from pipeline.estimation.dynamic_chunked import ChunkReader, Opener, RingSpan
from pipeline.io.dynamic_chunks import (
    BATCH_ROWS,
    SPACING_BIN_NS,
    RingScan,
    exact_medians,
    row_batches,
)
from pipeline.io.ingest_rings import ALIGNED_COLUMNS
from pipeline.io.parquet import release_arrow_memory
from pipeline.physics.hydrostatics import height_m

FloatArray = npt.NDArray[np.float64]

CONTRACT = "ingest folder"


class _Stream:
    """Rows of a Parquet file read forward: :meth:`take` gives rows ``a .. b - 1`` (counted
    from ``first_row``; ``a`` and ``b`` never decrease), holding rows from the last ``a``
    on and one batch."""

    def __init__(self, path: Path, columns: Sequence[str], first_row: int, n_rows: int) -> None:
        self.columns = list(columns)
        self._it = row_batches(path, self.columns, first_row, n_rows, CONTRACT)
        self._held: dict[str, npt.NDArray[Any]] = {}
        self._lo = 0
        self._n = 0

    def take(self, a: int, b: int) -> dict[str, npt.NDArray[Any]]:
        if a < self._lo:
            raise ValueError("a stream reads forward only")
        drop = min(a - self._lo, self._n)
        if drop:
            self._held = {c: v[drop:] for c, v in self._held.items()}
            self._lo, self._n = self._lo + drop, self._n - drop
        parts = [self._held] if self._n else []
        while self._lo + self._n < b:
            try:
                batch = next(self._it)
            except StopIteration:
                break
            parts.append(batch)
            self._n += len(batch[self.columns[0]])
        if len(parts) > 1:
            self._held = {c: np.concatenate([p[c] for p in parts]) for c in self.columns}
        elif parts:
            self._held = parts[0]
        i, j = a - self._lo, b - self._lo
        return {c: np.array(v[i:j]) for c, v in self._held.items()}


def _times(path: Path) -> RingSpan | None:
    """The ring file's times (module docstring), or None when they do not increase."""
    rs = RingScan(path.stem, 1, row_start=0)
    prev: int | None = None
    for part in row_batches(path, ["t_ns"], 0, _rows(path), CONTRACT):
        t = np.asarray(part["t_ns"], dtype=np.int64)
        if not t.size:
            continue
        if prev is None:
            rs.t_first_ns = int(t[0])
        with_prev = t if prev is None else np.concatenate([[prev], t])
        steps = np.diff(with_prev)
        if (steps <= 0).any():
            return None
        secs = np.diff((with_prev - rs.t_first_ns) * 1e-9)
        for bins, keys in (
            (rs.spacing_bins, steps // SPACING_BIN_NS),
            (rs.spacing_s_bins, np.floor(secs * (1e9 / SPACING_BIN_NS)).astype(np.int64)),
        ):
            values, counts = np.unique(keys, return_counts=True)
            for v, c in zip(values.tolist(), counts.tolist(), strict=True):
                bins[int(v)] = bins.get(int(v), 0) + int(c)
        rs.n_samples += t.size
        prev = rs.t_last_ns = int(t[-1])
    exact_medians(path, [rs])
    return RingSpan(rs.n_samples, rs.t_first_ns, rs.t_last_ns, rs.period_ns)


def _rows(path: Path) -> int:
    import pyarrow.parquet as pq

    try:
        return int(pq.ParquetFile(path).metadata.num_rows)
    except Exception as err:  # pyarrow raises several types for a damaged file
        raise StageError(f"{path}: cannot read Parquet ({CONTRACT}): {err}") from err


def _schema(path: Path) -> set[str]:
    import pyarrow.parquet as pq

    try:
        return set(pq.read_schema(path).names)
    except Exception as err:
        raise StageError(f"{path}: cannot read Parquet ({CONTRACT}): {err}") from err


def _blocks(path: Path, names: Sequence[str]) -> dict[str, tuple[int, int]] | None:
    """Each ring's rows of ``aligned.parquet`` as ``(first row, rows)``, or None when a
    ring's rows are not one block."""
    import pyarrow.parquet as pq

    from pipeline.io.dynamic_chunks import _ring_names

    out: dict[str, list[int]] = {}
    row = 0
    last: str | None = None
    try:
        pf = pq.ParquetFile(path, read_dictionary=["ring"], buffer_size=1 << 20, pre_buffer=False)
        for batch in pf.iter_batches(batch_size=BATCH_ROWS, columns=["ring"]):
            col = _ring_names(batch)
            edges = np.concatenate([[0], np.flatnonzero(col[1:] != col[:-1]) + 1, [col.size]])
            for a, b in zip(edges[:-1].tolist(), edges[1:].tolist(), strict=True):
                name = str(col[a])
                if name == last:
                    out[name][1] += b - a
                elif name in out:
                    return None  # a ring in two blocks
                else:
                    out[name] = [row + a, b - a]
                last = name
            row += col.size
    except Exception as err:
        raise StageError(f"{path}: cannot read Parquet ({CONTRACT}): {err}") from err
    if any(n not in out for n in names):
        return None
    return {n: (out[n][0], out[n][1]) for n in names}


def chunk_source(ingest_dir: Path, campaign: Campaign) -> tuple[list[RingSpan], Opener] | None:
    """Every ring's :class:`RingSpan` and an :data:`Opener` of forward readers (module
    docstring), or None where the folder is not read so (the caller reads it whole)."""
    ingest_dir = Path(ingest_dir)
    aligned = ingest_dir / "aligned.parquet"
    rings = campaign.vehicle.rings
    paths = [ingest_dir / f"{r.name}.parquet" for r in rings]
    if not aligned.is_file() or not all(p.is_file() for p in paths):
        return None
    have = _schema(aligned)
    need = {"ring", "t_ns", "pose_valid", "gx", "gy", "gz"}
    if any(r.absolute for r in rings):
        need |= {"x_m", "y_m", "z_m"}
    if not need <= have:
        return None
    for r, p in zip(rings, paths, strict=True):
        if not {"t_ns", *(f"m{k + 1}_counts" for k in range(r.n_modules))} <= _schema(p):
            return None
    blocks = _blocks(aligned, [r.name for r in rings])
    if blocks is None:
        return None
    spans: list[RingSpan] = []
    for r, p in zip(rings, paths, strict=True):
        span = _times(p)
        if span is None or span.n_samples != blocks[r.name][1]:
            return None
        plate = _has_plate(aligned, have, *blocks[r.name])
        spans.append(RingSpan(span.n_samples, span.t_first_ns, span.t_last_ns,
                              span.period_ns, plate))  # fmt: skip
    columns = [c for c in (*ALIGNED_COLUMNS, "x_m", "y_m", "z_m") if c in have]

    def open_ring(r: int, counts_only: bool) -> ChunkReader:
        release_arrow_memory()  # what the last pass's streams read
        ring = rings[r]
        return _Reader(ring, paths[r], aligned, blocks[ring.name][0], spans[r], columns,
                       counts_only, campaign).read  # fmt: skip

    return spans, open_ring


def _has_plate(path: Path, have: set[str], first: int, n: int) -> bool:
    """A finite, valid plate position on one of a ring's rows at least."""
    if "plate_position_m" not in have:
        return False
    cols = ["plate_position_m", *(["plate_valid"] if "plate_valid" in have else [])]
    for part in row_batches(path, cols, first, n, CONTRACT):
        p = np.asarray(part["plate_position_m"], dtype=np.float64)
        ok = np.isfinite(p)
        if "plate_valid" in part:
            ok &= np.asarray(part["plate_valid"]).astype(bool)
        if ok.any():
            return True
    return False


class _Reader:
    """One ring's samples, stretch by stretch (:data:`ChunkReader`)."""

    def __init__(
        self, ring: Ring, path: Path, aligned: Path, row0: int, span: RingSpan,
        columns: Sequence[str], counts_only: bool, campaign: Campaign,
    ) -> None:  # fmt: skip
        self.ring, self.span, self.aligned_path = ring, span, aligned
        self.counts_cols = [f"m{k + 1}_counts" for k in range(ring.n_modules)]
        self.own = _Stream(path, ["t_ns", *self.counts_cols], 0, span.n_samples)
        self.counts_only = counts_only
        self.world_up = campaign.vehicle.world_up
        self.columns = [c for c in columns if c != "ring"]
        self.al = None if counts_only else _Stream(aligned, self.columns, row0, span.n_samples)

    def read(self, a: int, b: int) -> RingData:
        own = self.own.take(a, b)
        t = np.asarray(own["t_ns"], dtype=np.int64)
        counts = np.column_stack([np.asarray(own[c], dtype=np.float64) for c in self.counts_cols])
        if self.al is None:
            empty = np.zeros(0)
            return RingData(self.ring, t, counts, np.zeros((0, 3)), np.zeros(0, bool), empty,
                            empty, None)  # fmt: skip
        al = self.al.take(a, b)
        if not np.array_equal(np.asarray(al["t_ns"], dtype=np.int64), t):
            raise StageError(
                f"{self.aligned_path}: rows of ring {self.ring.name!r} do not match "
                f"{self.ring.name}.parquet (samples {a}..{b - 1})"
            )

        def col(name: str) -> FloatArray:
            return np.array(al[name], dtype=np.float64)

        g = np.column_stack([col("gx"), col("gy"), col("gz")])
        pose_valid = np.asarray(al["pose_valid"]).astype(bool) & np.isfinite(g).all(axis=1)
        roll = col("roll_rad") if "roll_rad" in al else np.arctan2(g[:, 1], g[:, 2])
        pitch = (
            col("pitch_rad")
            if "pitch_rad" in al
            else np.arctan2(-g[:, 0], np.hypot(g[:, 1], g[:, 2]))
        )
        plate: FloatArray | None = None
        if self.span.has_plate:
            plate = col("plate_position_m")
            if "plate_valid" in al:
                plate[~np.asarray(al["plate_valid"]).astype(bool)] = np.nan
        height = None
        if self.ring.absolute:
            pos = np.column_stack([col("x_m"), col("y_m"), col("z_m")])
            height = np.where(pose_valid, height_m(pos, self.world_up), np.nan)
        return RingData(self.ring, t, counts, g, pose_valid, roll, pitch, plate, height)


#: the pose stream's columns the trial clock check reads: needed, and where present
POSE_COLUMNS = ("t_ns", "qx", "qy", "qz", "qw")
POSE_OPTIONAL = ("x_m", "y_m", "z_m")


def pose_span(ingest_dir: Path, span_ns: tuple[int, int]) -> dict[str, npt.NDArray[Any]]:
    """The rows of ``pose.parquet`` stamped inside ``span_ns`` ``[first, last]`` [ns], read
    batch by batch (:data:`POSE_COLUMNS`, and :data:`POSE_OPTIONAL` where it has them): what
    :func:`pipeline.estimation.latency.pose_track` reads, in bounded memory, for a stretch
    of a long log (:func:`pipeline.estimation.latency.pose_from_columns` of them gives the
    whole stream's poses there).

    Raises:
        StageError: missing or unreadable file, or a missing column (naming the file).
    """
    path = Path(ingest_dir) / "pose.parquet"
    if not path.is_file():
        raise StageError(f"{path}: missing (run ingest first)")
    names = _schema(path)
    missing = [c for c in POSE_COLUMNS if c not in names]
    if missing:
        raise StageError(f"{path}: missing column(s) {', '.join(missing)} ({CONTRACT})")
    columns = [*POSE_COLUMNS, *(c for c in POSE_OPTIONAL if c in names)]
    kept: dict[str, list[npt.NDArray[Any]]] = {c: [] for c in columns}
    for part in row_batches(path, columns, 0, _rows(path), CONTRACT):
        t = np.asarray(part["t_ns"], dtype=np.int64)
        keep = (t >= span_ns[0]) & (t <= span_ns[1])
        if keep.any():
            for c in columns:
                kept[c].append(np.asarray(part[c])[keep])
    return {
        c: np.concatenate(v) if v else np.zeros(0, np.int64 if c == "t_ns" else np.float64)
        for c, v in kept.items()
    }
