"""A dynamic table read in bounded memory: one cheap scan, then each ring's samples in order.

The dynamic table (docs/contracts.md "dynamic") is written ring-major, then time, then module:
ring r's rows are one contiguous run of T_r x K_r rows. :func:`scan` reads only ``t_ns``,
``ring``, ``module``, ``valid`` and ``dynamic_dp_pa``, batch by batch, checks that layout, and
keeps per ring what the whole trial decides (:class:`RingScan`: where its rows are, how many
samples, the distribution of its sample spacings and of its validity patterns, where the quiet
window lies). :class:`SampleReader` then streams one ring's samples forward from its first
row, batch by batch, keeping only the samples asked for; :func:`read_samples` reads one range
of samples (the quiet window) on its own. Nothing here holds more than a batch and what the
caller asks to keep, whatever the table's length.

A table in another layout (rows shuffled, a ring in two runs, a missing module) makes
:func:`scan` return None: the caller falls back to reading the table whole.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from pipeline.errors import StageError

IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

#: The longest trial a stage computes whole [samples of one ring] (5 min at 200 Hz: about the
#: chunked computation's peak memory, docs/reliability.md "Long logs"), so that the trials of
#: an experiment (minutes) keep the whole-trial arithmetic bit for bit; a longer one is worked
#: through :data:`CHUNK_SAMPLES` at a time. The samples counted differ by stage: ``dynamic``
#: (:mod:`pipeline.stages.dynamic`) counts the samples of the trial's longest ring (it reads
#: the ingest rings, which may differ in length); ``forces`` (:mod:`pipeline.stages.forces`)
#: counts the dynamic table's rows per module of the vehicle (its rows over the sum of K over
#: the rings: the samples per ring where the rings share their clock, the reference ring's
#: samples, its time base, otherwise nearly so).
WHOLE_SAMPLES = 60_000

#: Samples per chunk of a long trial [samples of one ring] (100 s at 200 Hz): ``dynamic``
#: writes each ring's rows this many of its samples at a time (one Parquet row group each);
#: ``forces`` computes and writes this many reference-ring samples (its time base) per chunk.
CHUNK_SAMPLES = 20_000

#: rows per Arrow batch while reading (about 0.5 MB per 8-byte column)
BATCH_ROWS = 65536

SCAN_COLUMNS = ("t_ns", "ring", "module", "valid", "dynamic_dp_pa")


@dataclass
class RingScan:
    """One ring of a dynamic table, as :func:`scan` found it.

    Attributes:
        name: the ring's name.
        n_modules: K.
        row_start: its first row in the file.
        n_samples: T (its rows are ``row_start .. row_start + T K - 1``).
        t_first_ns, t_last_ns: its first and last sample time [ns].
        spacing_bins, spacing_s_bins: how many sample spacings fall in each
            :data:`SPACING_BIN_NS` bin, in ns and of the times in seconds from the first
            sample (``np.diff((t - t_first) * 1e-9)``, the float differences a whole-trial
            computation takes the median of); bounded by the spread of the spacings, not by
            the trial's length.
        period_ns, period_s: the medians of both (:func:`exact_medians`, ``inf`` until
            then or with fewer than two samples).
        patterns: validity pattern (bit k: module k + 1 valid with a finite reading) -> samples.
        quiet: ``(first, end)`` sample indices of the quiet window (end exclusive).
    """

    name: str
    n_modules: int
    row_start: int = -1
    n_samples: int = 0
    t_first_ns: int = 0
    t_last_ns: int = 0
    spacing_bins: dict[int, int] = field(default_factory=dict)
    spacing_s_bins: dict[int, int] = field(default_factory=dict)
    period_ns: float = float("inf")
    period_s: float = float("inf")
    patterns: dict[int, int] = field(default_factory=dict)
    quiet: tuple[int, int] = (0, 0)

    def pattern_masks(self) -> tuple[BoolArray, IntArray]:
        """The validity patterns (P, K) and how many samples have each (P,)."""
        codes = np.array(sorted(self.patterns), dtype=np.int64)
        masks = ((codes[:, None] >> np.arange(self.n_modules)) & 1).astype(bool)
        counts = np.array([self.patterns[int(c)] for c in codes], dtype=np.int64)
        return masks, counts


#: bin width of the spacing histograms of :func:`scan` [ns]
SPACING_BIN_NS = 1000


def _middle_ranks(n: int) -> tuple[int, int]:
    """0-based ranks of the values ``np.median`` averages (one value twice for odd ``n``)."""
    return (n // 2, n // 2) if n % 2 else (n // 2 - 1, n // 2)


def _bin_of(bins: Mapping[int, int], rank: int) -> tuple[int, int]:
    """The bin holding the ``rank``-th smallest value and its rank inside the bin."""
    below = 0
    for key in sorted(bins):
        if rank < below + bins[key]:
            return key, rank - below
        below += bins[key]
    raise ValueError("rank beyond the histogram")


def exact_medians(path: Path, scans: Sequence[RingScan]) -> None:
    """Fill each scan's :attr:`RingScan.period_ns` and :attr:`RingScan.period_s`: exactly
    ``np.median`` of its spacings, from the histograms of :func:`scan` and a second pass over
    ``t_ns`` alone that keeps only the spacings in the bins of the middle ranks."""
    for rs in scans:
        n = rs.n_samples - 1
        if n < 1:
            continue
        ranks = _middle_ranks(n)
        want_ns = {_bin_of(rs.spacing_bins, r)[0] for r in ranks}
        want_s = {_bin_of(rs.spacing_s_bins, r)[0] for r in ranks}
        kept_ns: list[npt.NDArray[Any]] = []
        kept_s: list[npt.NDArray[Any]] = []
        prev: int | None = None
        k = rs.n_modules
        seen = 0
        for part in _batches(path, ["t_ns"], rs.row_start, rs.n_samples * k):
            rows = part["t_ns"]
            t = np.asarray(rows[(-seen) % k :: k], dtype=np.int64)  # one row per sample
            seen += rows.size
            if t.size == 0:
                continue
            d_ns, d_s = _spacings(t, prev, rs.t_first_ns)
            prev = int(t[-1])
            kept_ns.append(d_ns[np.isin(d_ns // SPACING_BIN_NS, list(want_ns))])
            kept_s.append(d_s[np.isin(_s_bin(d_s), list(want_s))])
        for attr, bins, kept_vals, binner in (
            ("period_ns", rs.spacing_bins, kept_ns, lambda v: v // SPACING_BIN_NS),
            ("period_s", rs.spacing_s_bins, kept_s, _s_bin),
        ):
            vals = np.concatenate(kept_vals) if kept_vals else np.zeros(0)
            picked = []
            for r in ranks:
                key, inner = _bin_of(bins, r)
                in_bin = np.sort(vals[binner(vals) == key])
                picked.append(in_bin[inner])
            value = float(picked[0]) if n % 2 else float(np.mean([float(x) for x in picked]))
            setattr(rs, attr, value)


def _spacings(
    t: npt.NDArray[np.int64], prev: int | None, t_first: int
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    """Spacings of sample times ``t`` (after ``prev``, the last one before them, if any) in
    ns and of the times in seconds from ``t_first``, as a whole-trial ``np.diff`` gives them."""
    with_prev = t if prev is None else np.concatenate([[prev], t])
    return np.diff(with_prev), np.diff((with_prev - t_first) * 1e-9)


def _s_bin(d_s: npt.NDArray[Any]) -> npt.NDArray[np.int64]:
    """The :data:`SPACING_BIN_NS` bin of spacings in seconds."""
    out: npt.NDArray[np.int64] = np.floor(np.asarray(d_s) * (1e9 / SPACING_BIN_NS)).astype(np.int64)
    return out


def _row_groups(path: Path) -> tuple[Any, IntArray]:
    """The Parquet file and the first row of each row group (with the total at the end)."""
    import pyarrow.parquet as pq

    pf = pq.ParquetFile(path, buffer_size=1 << 20, pre_buffer=False)
    if "ring" in pf.schema_arrow.names:  # the dynamic table's (an ingest ring file has none)
        pf = pq.ParquetFile(path, read_dictionary=["ring"], buffer_size=1 << 20, pre_buffer=False)
    sizes = [pf.metadata.row_group(i).num_rows for i in range(pf.metadata.num_row_groups)]
    return pf, np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)


def _numpy(batch: Any, name: str) -> npt.NDArray[Any]:
    from pipeline.io.parquet import numpy_column

    return numpy_column(batch.column(name))


def _ring_names(batch: Any) -> npt.NDArray[np.object_]:
    col = batch.column("ring")
    if hasattr(col, "dictionary"):
        labels = np.array(col.dictionary.to_pylist(), dtype=object)
        return np.asarray(labels[_numpy_indices(col)], dtype=object)
    return np.asarray(_numpy(batch, "ring"), dtype=object)


def _numpy_indices(col: Any) -> IntArray:
    from pipeline.io.parquet import numpy_column

    return np.asarray(numpy_column(col.indices), dtype=np.int64)


def scan(
    path: Path,
    rings: Sequence[tuple[str, int]],
    quiet_ns: tuple[int, int] | None,
) -> list[RingScan] | None:
    """The rings of a dynamic table in ``dynamic``'s layout (module docstring), or None.

    Args:
        path: the dynamic table.
        rings: ``(name, K)`` of each ring of the manifest, in order.
        quiet_ns: the quiet window ``(t_start_ns, t_end_ns)`` (inclusive) or None.

    Raises:
        StageError: unreadable file or a missing column (naming the file).
    """
    try:
        pf, _ = _row_groups(path)
        names = set(pf.schema_arrow.names)
    except Exception as err:  # pyarrow raises several types for a damaged file
        raise StageError(f"{path}: cannot read Parquet (dynamic table): {err}") from err
    missing = [c for c in SCAN_COLUMNS if c not in names]
    if missing:
        raise StageError(
            f"{path}: missing column(s) {', '.join(map(repr, missing))} (dynamic table)"
        )
    out = {name: RingScan(name, k) for name, k in rings}
    order = [name for name, _ in rings]
    done: set[str] = set()
    current: str | None = None
    carry: dict[str, npt.NDArray[Any]] | None = None
    row = 0
    last_t: dict[str, int] = {}
    try:
        batches = pf.iter_batches(batch_size=BATCH_ROWS, columns=list(SCAN_COLUMNS))
        for batch in batches:
            cols = {
                "t_ns": np.asarray(_numpy(batch, "t_ns"), dtype=np.int64),
                "module": np.asarray(_numpy(batch, "module"), dtype=np.int64),
                "valid": np.asarray(_numpy(batch, "valid"), dtype=bool),
                "dyn": np.asarray(_numpy(batch, "dynamic_dp_pa"), dtype=np.float64),
                "ring": _ring_names(batch),
            }
            n_new = cols["t_ns"].size
            if carry is not None:
                cols = {k: np.concatenate([carry[k], v]) for k, v in cols.items()}
            start_row = row - (0 if carry is None else carry["t_ns"].size)
            row += n_new
            carry = None
            ring_col = cols["ring"]
            edges = np.concatenate(
                [[0], np.flatnonzero(ring_col[1:] != ring_col[:-1]) + 1, [ring_col.size]]
            )
            for a, b in zip(edges[:-1], edges[1:], strict=True):
                name = str(ring_col[a])
                if name not in out:
                    return None
                rs = out[name]
                if name != current:
                    if name in done:  # a ring in two runs
                        return None
                    if current is not None:
                        done.add(current)
                    current = name
                    rs.row_start = start_row + int(a)
                k = rs.n_modules
                whole = (int(b) - int(a)) // k * k
                if int(b) == ring_col.size and whole < int(b) - int(a):
                    carry = {key: v[a + whole : b] for key, v in cols.items()}
                elif whole < int(b) - int(a):
                    return None  # a sample cut short by the next ring
                if whole and not _add_samples(
                    rs, {key: v[a : a + whole] for key, v in cols.items()}, last_t, quiet_ns
                ):
                    return None
    except StageError:
        raise
    except Exception as err:
        raise StageError(f"{path}: cannot read Parquet (dynamic table): {err}") from err
    if carry is not None:
        return None
    scans = [out[name] for name in order]
    if any(rs.n_samples == 0 for rs in scans):
        return None
    return scans


def _add_samples(
    rs: RingScan,
    cols: dict[str, npt.NDArray[Any]],
    last_t: dict[str, int],
    quiet_ns: tuple[int, int] | None,
) -> bool:
    """Add whole samples of one ring to its scan; False where the layout is not ``dynamic``'s."""
    k = rs.n_modules
    t2 = cols["t_ns"].reshape(-1, k)
    mod = cols["module"].reshape(-1, k)
    if not np.array_equal(mod, np.broadcast_to(np.arange(1, k + 1), mod.shape)):
        return False
    times = t2[:, 0]
    if not (t2 == times[:, None]).all():
        return False
    prev = last_t.get(rs.name)
    if prev is None:
        rs.t_first_ns = int(times[0])
    steps, secs = _spacings(times, prev, rs.t_first_ns)
    if (steps <= 0).any():
        return False
    for bins, keys in (
        (rs.spacing_bins, steps // SPACING_BIN_NS),
        (rs.spacing_s_bins, _s_bin(secs)),
    ):
        values, counts = np.unique(keys, return_counts=True)
        for v, c in zip(values.tolist(), counts.tolist(), strict=True):
            bins[int(v)] = bins.get(int(v), 0) + int(c)
    ok = cols["valid"].reshape(-1, k) & np.isfinite(cols["dyn"].reshape(-1, k))
    code = (ok.astype(np.int64) << np.arange(k)).sum(axis=1)
    values, counts = np.unique(code, return_counts=True)
    for v, c in zip(values.tolist(), counts.tolist(), strict=True):
        rs.patterns[int(v)] = rs.patterns.get(int(v), 0) + int(c)
    if quiet_ns is not None:
        q0, q1 = rs.quiet
        below = int(np.searchsorted(times, quiet_ns[0], side="left"))
        upto = int(np.searchsorted(times, quiet_ns[1], side="right"))
        rs.quiet = (q0 + below, q1 + upto)
    rs.n_samples += times.size
    rs.t_last_ns = int(times[-1])
    last_t[rs.name] = int(times[-1])
    return True


def _batches(
    path: Path,
    columns: Sequence[str],
    first_row: int,
    n_rows: int,
    contract: str = "dynamic table",
) -> Iterator[dict[str, npt.NDArray[Any]]]:
    """Rows ``first_row .. first_row + n_rows - 1`` of ``columns``, batch by batch, as numpy
    (read from the row group holding the first row on).

    Raises:
        StageError: the file cannot be read (naming it and the contract).
    """
    try:
        yield from _batches_unchecked(path, columns, first_row, n_rows)
    except StageError:
        raise
    except Exception as err:  # pyarrow raises several types for a damaged file
        raise StageError(f"{path}: cannot read Parquet ({contract}): {err}") from err


row_batches = _batches  # the same reader for other tables (pipeline.io.ingest_chunks)


def _batches_unchecked(
    path: Path, columns: Sequence[str], first_row: int, n_rows: int
) -> Iterator[dict[str, npt.NDArray[Any]]]:
    if n_rows <= 0:
        return
    pf, starts = _row_groups(path)
    g0 = int(np.searchsorted(starts, first_row, side="right")) - 1
    g1 = int(np.searchsorted(starts, first_row + n_rows, side="left"))
    row = int(starts[g0])
    end = first_row + n_rows
    for batch in pf.iter_batches(
        batch_size=BATCH_ROWS,
        columns=list(columns),
        row_groups=list(range(g0, g1)),
        use_threads=False,
    ):
        n = batch.num_rows
        lo, hi = max(first_row - row, 0), min(end - row, n)
        row += n
        if hi <= lo:
            if row >= end:
                return
            continue
        yield {c: np.asarray(_numpy(batch, c))[lo:hi] for c in columns}
        if row >= end:
            return


def read_samples(
    path: Path, rs: RingScan, columns: Sequence[str], first: int, end: int
) -> dict[str, npt.NDArray[Any]]:
    """Samples ``first .. end - 1`` of one ring: its rows of ``columns`` (flat, T x K)."""
    k = rs.n_modules
    parts = list(_batches(path, columns, rs.row_start + first * k, (end - first) * k))
    if not parts:
        return {c: np.zeros(0) for c in columns}
    return {c: np.concatenate([p[c] for p in parts]) for c in columns}


class SampleReader:
    """One ring's samples in time order, streamed forward: :meth:`upto` reads on until a
    sample index or a time is covered; :meth:`rows` gives the rows of a range of samples held;
    :meth:`drop` forgets the samples before one. Holds only the samples between the last
    :meth:`drop` and the furthest :meth:`upto`, plus one batch."""

    def __init__(self, path: Path, rs: RingScan, columns: Sequence[str]) -> None:
        self.rs = rs
        self.columns = tuple(columns)
        self._it = _batches(path, self.columns, rs.row_start, rs.n_samples * rs.n_modules)
        self._parts: list[dict[str, npt.NDArray[Any]]] = []
        self._rows = 0
        self.first = 0  # sample index of the first sample held

    @property
    def end(self) -> int:
        """One past the last sample held."""
        return self.first + self._rows // self.rs.n_modules

    def _held(self) -> dict[str, npt.NDArray[Any]]:
        if len(self._parts) > 1:
            self._parts = [{c: np.concatenate([p[c] for p in self._parts]) for c in self.columns}]
        return self._parts[0] if self._parts else {c: np.zeros(0) for c in self.columns}

    def _pull(self) -> bool:
        try:
            part = next(self._it)
        except StopIteration:
            return False
        self._parts.append(part)
        self._rows += part[self.columns[0]].size
        return True

    def upto(self, sample: int | None = None, t_ns: int | None = None) -> None:
        """Read on until sample ``sample - 1`` is held, or a sample later than ``t_ns`` (or
        the ring's last one)."""
        while True:
            if sample is not None and self.end >= min(sample, self.rs.n_samples):
                return
            if t_ns is not None and self._rows:
                last = self._parts[-1]["t_ns"]
                if last.size and int(last[-1]) > t_ns:
                    return
            if self.end >= self.rs.n_samples or not self._pull():
                return

    def times(self) -> IntArray:
        """The sample times held [ns]."""
        return np.asarray(self._held()["t_ns"][:: self.rs.n_modules], dtype=np.int64)

    def rows(self, first: int, end: int) -> dict[str, npt.NDArray[Any]]:
        """The rows of samples ``first .. end - 1`` (held) as flat columns."""
        k = self.rs.n_modules
        first, end = max(first, self.first), min(end, self.end)
        held = self._held()
        a, b = (first - self.first) * k, (max(end, first) - self.first) * k
        return {c: held[c][a:b] for c in self.columns}

    def drop(self, before: int) -> None:
        """Forget the samples before index ``before``."""
        k = self.rs.n_modules
        n = min(max(before - self.first, 0), self._rows // k)
        if n == 0:
            return
        held = self._held()
        self._parts = [{c: held[c][n * k :].copy() for c in self.columns}]
        self._rows -= n * k
        self.first += n
