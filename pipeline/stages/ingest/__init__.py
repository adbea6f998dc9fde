"""Ingest: one MCAP log -> one Parquet table per stream, the aligned table and ingest.json.

Inputs: the log and the campaign manifest (topics, rings, ``vehicle.adc_bits``,
``vehicle.world_up``, ``vehicle.body_in_rigid_body``, ``processing.max_gap_s``). Outputs, in
``DIR`` (built in a temporary sibling and renamed at the end; nothing is left on error):
``<ring>.parquet`` per ring, ``pose.parquet``, ``plate.parquet``, ``controller.parquet``,
``events.parquet``, ``aligned.parquet`` and ``ingest.json`` (docs/contracts.md "ingest",
docs/ingest.md).

Memory is bounded: messages are decoded chunk by chunk, time-sorted through a bounded buffer
and written as Parquet row groups as they come; the statistics are gathered from those rows,
and the clock-step and stuck checks and the alignment then stream over the written rows batch
by batch, from memory while all streams fit :data:`HELD_BYTES`, else from the files. This
module orchestrates; the streaming statistics and failures are
:mod:`pipeline.stages.ingest.stats`, the alignment :mod:`pipeline.estimation.align` (streamed
into aligned.parquet by :mod:`pipeline.stages.ingest.aligned`).
"""

from __future__ import annotations

import gc
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from pipeline.config import Campaign, Ring
from pipeline.errors import IngestError
from pipeline.io.atomic import atomic_dir, write_json
from pipeline.io.mcap_decode import Layout
from pipeline.io.mcap_read import (
    Channel,
    DecodeError,
    McapScan,
    decode_json,
    decode_ros2,
    read_summary_count,
    ros2_decoder,
)
from pipeline.io.parquet import (
    DEFAULT_CAPACITY,
    BatchReader,
    RowGroupWriter,
    SortingWriter,
    iter_batches,
    merge_spans,
)
from pipeline.io.rosbag2 import BagScan, log_sha256, open_scan
from pipeline.progress import progress
from pipeline.stages.ingest.aligned import ALIGNED_SCHEMA, align_ring
from pipeline.stages.ingest.stats import (
    StreamStats,
    stream_stats,
    stuck_failures,
)

OPTIONAL_ROLES = ("plate", "controller", "events")
_FLOAT = pa.float64()
_INT = pa.int64()
_STR = pa.string()


def stream_schema(role: str, ring: Ring | None = None) -> pa.Schema:
    """Arrow schema of a stream's Parquet file (docs/contracts.md "ingest")."""
    if role == "ring":
        assert ring is not None
        return pa.schema(
            [("t_ns", _INT)] + [(f"m{k + 1}_counts", _FLOAT) for k in range(ring.n_modules)]
        )
    fields: dict[str, list[tuple[str, pa.DataType]]] = {
        "pose": [("t_ns", _INT), ("frame_id", _STR)]
        + [(c, _FLOAT) for c in ("x_m", "y_m", "z_m", "qx", "qy", "qz", "qw")],
        "plate": [("t_ns", _INT), ("position_m", _FLOAT)],
        "controller": [
            ("t_ns", _INT),
            ("mode", _STR),
            ("setpoint_y_m", _FLOAT),
            ("command_force_n", _FLOAT),
        ],
        "events": [("t_ns", _INT), ("label", _STR)],
    }
    return pa.schema(fields[role])


@dataclass
class _Stream:
    """One output stream while ingesting."""

    key: str  # ring name or role
    role: str
    topic: str
    path: Path
    ring: Ring | None = None
    writer: SortingWriter | None = None
    stats: StreamStats | None = None
    schemas: set[str] = field(default_factory=set)
    encodings: set[str] = field(default_factory=set)
    n_messages: int = 0
    clock_steps: list[tuple[int, int]] = field(default_factory=list)


#: the rows of all streams together are held in memory, for the statistics, the stuck check
#: and the alignment, while they take at most this much [bytes]; a larger log's streams are
#: read back from their files batch by batch (bounded memory, docs/ingest.md)
HELD_BYTES = 64 * 2**20
#: bytes counted per string value held (the object pointer and a short ``str``)
_STR_BYTES = 64


class _Held:
    """The rows written to each stream file, in memory while they fit :data:`HELD_BYTES`.

    :meth:`add` receives the rows as they are written (``SortingWriter.on_rows``, time
    order), converted as the file stores them; :meth:`read` then gives exactly the batches
    :func:`iter_batches` would read from the file, or reads the file once the budget was
    exceeded or the stream was re-sorted at its close (:meth:`drop`).
    """

    def __init__(self, budget: int | None = None) -> None:
        self.budget = HELD_BYTES if budget is None else budget
        self.used = 0
        self.rows: dict[Path, list[dict[str, np.ndarray[Any, Any]]]] = {}
        self.schemas: dict[Path, pa.Schema] = {}

    def hold(self, path: Path, schema: pa.Schema) -> Callable[[Mapping[str, Any]], None]:
        """Start holding ``path``'s rows; returns the ``on_rows`` hook that adds them."""
        self.rows[path] = []
        self.schemas[path] = schema
        return lambda cols: self.add(path, cols)

    def add(self, path: Path, cols: Mapping[str, Any]) -> None:
        """Keep a block of rows as written to ``path`` (nothing once over the budget)."""
        parts = self.rows.get(path)
        if parts is None:
            return
        block = {f.name: _as_stored(cols[f.name], f.type) for f in self.schemas[path]}
        self.used += sum(
            v.size * _STR_BYTES if v.dtype == object else v.nbytes for v in block.values()
        )
        if self.used > self.budget:  # a large log: every stream is read from its file
            self.rows.clear()
            return
        parts.append(block)

    def drop(self, path: Path) -> None:
        """Forget ``path``'s rows (its file was re-sorted: the rows seen are not its rows)."""
        self.rows.pop(path, None)

    def read(
        self, path: Path, columns: Sequence[str] | None = None, batch_size: int = DEFAULT_CAPACITY
    ) -> Iterator[dict[str, np.ndarray[Any, Any]]]:
        """``iter_batches(path, columns, batch_size)``, from memory where held."""
        parts = self.rows.get(path)
        if parts is None:
            yield from iter_batches(path, columns, batch_size)
            return
        names = list(columns) if columns else self.schemas[path].names
        if not parts:
            return
        whole = {c: np.concatenate([p[c] for p in parts]) for c in names}
        n = whole[names[0]].size
        for a in range(0, n, batch_size):
            yield {c: v[a : a + batch_size] for c, v in whole.items()}


def _as_stored(values: Any, type_: pa.DataType) -> np.ndarray[Any, Any]:
    """A column as its Parquet file gives it back (:func:`pipeline.io.parquet.numpy_column`
    of what :func:`pipeline.io.parquet.arrow_array` wrote): numbers in the field's dtype,
    strings as an object array of ``str``."""
    if pa.types.is_string(type_):
        items = values.tolist() if isinstance(values, np.ndarray) else list(values)
        out = np.empty(len(items), dtype=object)
        out[:] = items if set(map(type, items)) <= {str} else [str(v) for v in items]
        return out
    return np.ascontiguousarray(values, dtype=np.dtype(type_.to_pandas_dtype()))


@contextmanager
def _collector_paused() -> Iterator[None]:
    """Python's cyclic garbage collector off while the messages are decoded.

    Decoding creates and frees a few objects per message (JSON dicts, payload slices), all
    freed by reference counting as each batch is written; the collector would only walk them
    (some 0.01 s per reference log). It is back on, as it was, afterwards.
    """
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def _roles_by_topic(campaign: Campaign) -> dict[str, tuple[str, Ring | None]]:
    """Manifest topic -> (role, ring or None); a ring with ``module_topics`` is found by
    :func:`_modules_by_topic` instead."""
    topics: dict[str, tuple[str, Ring | None]] = {
        r.topic: ("ring", r) for r in campaign.vehicle.rings if not r.fields.module_topics
    }
    for role, topic in _role_topics(campaign):
        topics[topic] = (role, None)
    return topics


def _role_topics(campaign: Campaign) -> list[tuple[str, str]]:
    """(role, manifest topic) of the streams that are not rings, in output order."""
    tp = campaign.topics
    return [
        ("pose", tp.pose),
        ("plate", tp.plate),
        ("controller", tp.controller),
        ("events", tp.events),
    ]


def _modules_by_topic(campaign: Campaign) -> dict[str, tuple[Ring, int]]:
    """Module topic -> (ring, 0-based module index) for rings logged one topic per module."""
    return {
        topic: (r, k)
        for r in campaign.vehicle.rings
        for k, topic in enumerate(r.fields.module_topics)
    }


class _Decoders:
    """Per-channel decoder selection: JSON (jsonschema or schemaless) or ROS 2 CDR."""

    def __init__(self, file: str) -> None:
        self.file = file
        self._cdr: dict[int, Callable[[bytes], Any]] = {}

    def decode(
        self,
        ch: Channel,
        role: str,
        payloads: list[bytes],
        log_times: list[int],
        k: int,
        layout: Layout = None,
    ) -> dict[str, Any]:
        enc = ch.message_encoding
        try:
            if enc == "json":
                if ch.schema is not None and ch.schema.encoding not in ("jsonschema", ""):
                    raise DecodeError(
                        f"JSON messages need a jsonschema schema, not {ch.schema.encoding!r}"
                    )
                return decode_json(role, payloads, log_times, k, layout)
            if enc == "cdr":
                fn = self._cdr.get(ch.id)
                if fn is None:
                    fn = self._cdr[ch.id] = ros2_decoder(ch)
                return decode_ros2(role, fn, payloads, log_times, k, layout)
            raise DecodeError(f"unsupported message encoding {enc!r} (want json or cdr)")
        except DecodeError as err:
            at = f" at t = {err.t_ns} ns" if err.t_ns is not None else ""
            raise IngestError(f"{self.file}: topic {ch.topic}: {err.what}{at}") from err


def _both(
    first: Callable[[Mapping[str, Any]], None], second: Callable[[Mapping[str, Any]], None]
) -> Callable[[Mapping[str, Any]], None]:
    """One ``on_rows`` hook calling two."""

    def call(cols: Mapping[str, Any]) -> None:
        first(cols)
        second(cols)

    return call


def _ring_columns(cols: dict[str, Any], ring: Ring) -> dict[str, Any]:
    out: dict[str, Any] = {"t_ns": cols["t_ns"]}
    counts = cols["counts"]
    for k in range(ring.n_modules):
        out[f"m{k + 1}_counts"] = counts[:, k]
    return out


def _push_merged(s: _Stream, rows: list[list[tuple[Any, Any]]]) -> list[str]:
    """Merge a ring's per-module streams onto one time base (:mod:`.module_merge`) and write
    them as the ring's rows; returns the problem lines (duplicates within a group)."""
    from pipeline.estimation.module_merge import merge_modules

    assert s.ring is not None and s.writer is not None
    empty_t, empty_v = np.zeros(0, np.int64), np.zeros(0)
    times = [np.concatenate([a for a, _ in m]) if m else empty_t for m in rows]
    values = [np.concatenate([b for _, b in m]) if m else empty_v for m in rows]
    merged = merge_modules(times, values, [x * 1e9 for x in s.ring.read_stagger_s])
    if merged.t_ns.size:
        s.writer.push(_ring_columns({"t_ns": merged.t_ns, "counts": merged.values}, s.ring))
    topics = s.ring.fields.module_topics
    return [
        f"{topics[k]}: {d} samples share a ring sample with an earlier one of the same module "
        "(within half a sample period; the first kept)"
        for k, d in enumerate(merged.duplicates)
        if d
    ]


def lost_by_topic(scan: McapScan | BagScan) -> dict[str, int]:
    """Topic -> messages the summary's channel statistics list but the scan did not yield."""
    out: dict[str, int] = {}
    for cid, n in scan.lost_by_channel().items():
        ch = scan.channels.get(cid)
        topic = ch.topic if ch is not None else f"(channel id {cid}, definition lost)"
        out[topic] = out.get(topic, 0) + n
    return dict(sorted(out.items()))


def _recovery_report(
    log: Path, scan: McapScan | BagScan, problems: list[str]
) -> dict[str, Any] | None:
    """What ``--recover`` salvaged and lost (None for an intact file); adds problem lines.

    Every message the summary lists but the scan could not salvage is reported, also when no
    damage stopped the walk (a chunk whose opcode byte was damaged is skipped as an unknown
    record and is only seen in the summary's count), and per topic where the summary's channel
    statistics allow.
    """
    d = scan.damage
    expected = scan.summary_message_count
    if expected is None and log.is_file():
        expected = read_summary_count(log)
    missing = expected - scan.n_messages if expected is not None else 0
    if d is None and not scan.n_chunks_dropped and missing <= 0:
        return None
    by_topic = lost_by_topic(scan)
    rec: dict[str, Any] = {
        "damage": d.what if d else "damaged chunks",
        "damage_offset_bytes": d.offset if d else None,
        "file_bytes": scan.size,
        "bytes_lost_fraction": d.lost_fraction if d else 0.0,
        "messages_salvaged": scan.n_messages,
        "messages_in_summary": expected,
        "chunks_dropped_crc": scan.n_chunks_dropped,
        "messages_lost": max(missing, 0) if expected is not None else None,
        "messages_lost_by_topic": by_topic if scan.summary_channel_counts else None,
    }
    if d is None and not scan.n_chunks_dropped:
        rec["damage"] = "messages missing from the data section (a damaged record was skipped)"
    lost = f"; {expected - scan.n_messages} of {expected} messages lost" if expected else ""
    if by_topic:
        lost += " (" + ", ".join(f"{t}: {n}" for t, n in by_topic.items()) + ")"
    if d is not None:
        problems.append(
            f"damaged log: {d.what} at byte {d.offset}; salvaged {scan.n_messages} messages, "
            f"lost the last {100 * d.lost_fraction:.1f} % of the file{lost}"
        )
    if scan.n_chunks_dropped:
        problems.append(
            f"damaged log: {scan.n_chunks_dropped} damaged chunks dropped; salvaged "
            f"{scan.n_messages} messages{lost}"
        )
    if d is None and not scan.n_chunks_dropped:
        problems.append(
            f"damaged log: the summary lists {expected} messages but only {scan.n_messages} "
            f"were found (a record with a damaged opcode was skipped){lost}"
        )
    return rec


#: a span that late samples fell back into is a clock step when it holds this many times the
#: samples its length and the median period predict (a reordering keeps the density at 1)
STEP_DENSITY = 1.5


def _clock_steps(
    path: Path,
    spans: list[tuple[int, int]],
    median_dt: float | None,
    read: BatchReader = iter_batches,
) -> list[tuple[int, int]]:
    """The spans of a sorted stream file where its clock stepped back.

    ``spans`` are where late samples fell back (:attr:`SortingWriter.steps`); after a clock
    step two stretches of the stream share those times, so the sorted stream holds about twice
    the samples the median period predicts there, while mere disorder keeps the density.
    """
    if not spans or not median_dt:
        return []
    starts = np.array([a for a, _ in spans], dtype=np.int64)
    ends = np.array([b for _, b in spans], dtype=np.int64)
    n = np.zeros(len(spans), np.int64)
    for b in read(path, ["t_ns"], DEFAULT_CAPACITY):
        t = np.asarray(b["t_ns"], dtype=np.int64)
        n += np.searchsorted(t, ends, side="right") - np.searchsorted(t, starts, side="left")
    expected = (ends - starts) / median_dt + 1.0
    return [sp for sp, k, e in zip(spans, n, expected, strict=True) if k > STEP_DENSITY * e]


#: a ring starting later or stopping earlier than another by more than this is reported [s]
#: (loggers start their streams a few tenths of a second apart; docs/ingest.md)
RING_SPAN_TOLERANCE_S = 1.0


def _ring_span_problems(
    campaign: Campaign, stats: Mapping[str, Mapping[str, Any]], max_gap_ns: int
) -> list[str]:
    """A ring that starts later or stops earlier than another by more than
    max(:data:`RING_SPAN_TOLERANCE_S`, ``max_gap_ns``).

    Rings of one vehicle are logged together, so this is a sensor cable or logger dropping out
    (its ring force is NaN where it has no samples; this line says why).
    """
    tol = max(int(RING_SPAN_TOLERANCE_S * 1e9), max_gap_ns)
    spans = {
        r.topic: (stats[r.name]["t_start_ns"], stats[r.name]["t_end_ns"])
        for r in campaign.vehicle.rings
        if stats[r.name]["t_start_ns"] is not None
    }
    if len(spans) < 2:
        return []
    first = min(a for a, _ in spans.values())
    last = max(z for _, z in spans.values())
    out = []
    for topic, (a, z) in spans.items():
        if a - first > tol:
            out.append(
                f"{topic}: starts {(a - first) / 1e9:.3f} s after the first ring (first sample "
                f"at t = {a} ns); no pressure from this ring before it"
            )
        if last - z > tol:
            out.append(
                f"{topic}: stops {(last - z) / 1e9:.3f} s before the last ring (last sample "
                f"at t = {z} ns); no pressure from this ring after it"
            )
    return out


# --------------------------------------------------------------------------------------------
# The stage
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class IngestResult:
    """What :func:`ingest_log` wrote: the output folder and the ingest.json content."""

    output: Path
    summary: dict[str, Any]


def ingest_log(
    log: str | Path, campaign: Campaign, output: str | Path, recover: bool = False
) -> IngestResult:
    """Ingest one MCAP log into ``output`` (atomically).

    Args:
        log: the MCAP file or rosbag2 directory (never modified; docs/ingest.md).
        campaign: the loaded manifest.
        output: the folder to create or replace.
        recover: salvage the messages before damage instead of failing.

    Raises:
        IngestError: damaged or non-MCAP input, a required stream missing, a message that
            does not meet the contract ("<file>: <what>", with topic and time where relevant).
    """
    log = Path(log)
    output = Path(output)
    with atomic_dir(output) as tmp:
        summary = ingest_into(log, campaign, tmp, recover)
    return IngestResult(output, summary)


def ingest_into(log: Path, campaign: Campaign, out_dir: Path, recover: bool) -> dict[str, Any]:
    """The worker of :func:`ingest_log`: writes every output into an existing ``out_dir``.

    The log is read with its own layout where its manifest entry has one
    (:meth:`pipeline.config.Campaign.for_log`)."""
    name = log.name
    campaign = campaign.for_log(log)
    by_topic = _roles_by_topic(campaign)
    by_module = _modules_by_topic(campaign)
    module_rows: dict[str, list[list[tuple[Any, Any]]]] = {
        r.name: [[] for _ in range(r.n_modules)] for r in campaign.vehicle.rings
    }
    streams: dict[str, _Stream] = {}
    for r in campaign.vehicle.rings:
        topic = ", ".join(r.fields.module_topics) or r.topic
        streams[r.name] = _Stream(r.name, "ring", topic, out_dir / f"{r.name}.parquet", r)
    for role, topic in _role_topics(campaign):
        streams[role] = _Stream(role, role, topic, out_dir / f"{role}.parquet")
    max_gap_ns = int(round(campaign.processing.max_gap_s * 1e9))
    held = _Held()
    for s in streams.values():
        s.stats = StreamStats(s, max_gap_ns)
        schema = stream_schema(s.role, s.ring)
        s.writer = SortingWriter(
            s.path,
            schema,
            on_rows=_both(s.stats.feed, held.hold(s.path, schema)),
            step_ns=max_gap_ns,
            distinct=("label",) if s.role == "events" else (),  # events may share a time
        )

    scan = open_scan(log, recover=recover)
    decoders = _Decoders(name)
    other: dict[str, int] = {}
    with _collector_paused():  # the decoded messages hold no cycles
        for batch in progress(scan, label=f"ingest {log.name}"):
            for cid, (log_times, payloads) in batch.messages.items():
                ch = scan.channels[cid]
                hit = by_topic.get(ch.topic)
                if hit is None and ch.topic in by_module:
                    mr, mk = by_module[ch.topic]
                    ms = streams[mr.name]
                    ms.n_messages += len(payloads)
                    ms.encodings.add(ch.message_encoding)
                    ms.schemas.add(ch.schema.name if ch.schema else "")
                    mc = decoders.decode(ch, "ring", payloads, log_times, 0, mr.fields)
                    module_rows[mr.name][mk].append((mc["t_ns"], mc["counts"][:, 0]))
                    continue
                if hit is None:
                    other[ch.topic] = other.get(ch.topic, 0) + len(payloads)
                    continue
                role, ring = hit
                s = streams[ring.name] if ring is not None else streams[role]
                s.n_messages += len(payloads)
                s.encodings.add(ch.message_encoding)
                s.schemas.add(ch.schema.name if ch.schema else "")
                k = ring.n_modules if ring is not None else 0
                layout: Layout = ring.fields if ring is not None else None
                if role == "pose":
                    layout = campaign.topics.pose_fields
                elif ring is None:
                    layout = campaign.topics.fields_of(role)
                cols = decoders.decode(ch, role, payloads, log_times, k, layout)
                if ring is not None:
                    cols = _ring_columns(cols, ring)
                assert s.writer is not None
                s.writer.push(cols)

    problems: list[str] = []
    warnings: list[str] = []
    for r in campaign.vehicle.rings:
        if r.fields.module_topics:
            problems.extend(_push_merged(streams[r.name], module_rows.pop(r.name)))
    lost = lost_by_topic(scan)
    for s in streams.values():
        if s.n_messages == 0 and s.role in ("ring", "pose"):
            what = f"ring {s.key}" if s.role == "ring" else "pose"
            why = (
                f" (the summary lists {lost[s.topic]}, all lost to damage)"
                if s.topic in lost
                else ""
            )
            raise IngestError(f"{name}: required topic {s.topic} ({what}) has no messages{why}")
    for s in streams.values():
        if s.n_messages == 0 and s.topic in lost:
            problems.append(
                f"optional topic {s.topic} ({s.role}): all {lost[s.topic]} messages the "
                "summary lists were lost to damage"
            )
        elif s.n_messages == 0:
            warnings.append(f"optional topic {s.topic} ({s.role}) is absent")
        assert s.writer is not None
        s.writer.close()

    recovered = _recovery_report(log, scan, problems)
    stats: dict[str, Any] = {}
    failures: list[dict[str, Any]] = []
    for key, s in streams.items():
        assert s.writer is not None and s.stats is not None
        if s.writer.resorted:  # long disorder: rows were not seen in order, read them back
            held.drop(s.path)
            s.stats = StreamStats(s, max_gap_ns)
            for b in iter_batches(s.path):
                s.stats.feed(b)
        s.clock_steps = _clock_steps(s.path, s.writer.steps, s.stats.median_dt, held.read)
        st, fl, pr = stream_stats(s.stats)
        if s.ring is not None:
            window_s = campaign.processing.stuck_window_s
            stuck = stuck_failures(s.path, s.ring, window_s, read=held.read)
            fl.extend(stuck)
            for k in sorted({f["module"] for f in stuck}):
                n_k = sum(f["module"] == k for f in stuck)
                pr.append(
                    f"{s.topic}: module {k} stuck (counts unchanged while the others vary) "
                    f"in {n_k} interval(s)"
                )
        stats[key] = st
        failures.extend(fl)
        problems.extend(pr)

    problems.extend(_ring_span_problems(campaign, stats, max_gap_ns))

    aligned = RowGroupWriter(out_dir / "aligned.parquet", ALIGNED_SCHEMA)
    invalid_pose: dict[str, int] = {}

    def steps(key: str) -> list[tuple[int, int]]:
        return streams[key].clock_steps

    for r in campaign.vehicle.rings:
        ambiguous = {
            "pose": merge_spans(steps(r.name) + steps("pose")),
            "plate": steps("plate"),
            "controller": steps("controller"),
        }
        invalid_pose[r.name] = align_ring(
            r.name,
            streams[r.name].path,
            streams["pose"].path,
            streams["plate"].path,
            streams["controller"].path,
            campaign.vehicle,
            max_gap_ns,
            aligned,
            ambiguous,
            read=held.read,
        )
    aligned.close()
    for rn, nbad in invalid_pose.items():
        if nbad:
            problems.append(
                f"{rn}: {nbad} of {stats[rn]['count']} pressure samples have no valid pose "
                "(outside the pose stream, inside a gap or where a clock stepped back)"
            )

    summary: dict[str, Any] = {
        "log": name,
        "input_sha256": log_sha256(log),
        "encoding": sorted({e for s in streams.values() for e in s.encodings}),
        "max_gap_s": campaign.processing.max_gap_s,
        "n_messages": scan.n_messages,
        "streams": stats,
        "other_topics": dict(sorted(other.items())),
        "aligned": {
            rn: {"rows": stats[rn]["count"], "pose_invalid": invalid_pose[rn]}
            for rn in invalid_pose
        },
        "failures": failures,
        "problems": problems,
        "warnings": warnings,
        "recovered": recovered,
    }
    write_json(out_dir / "ingest.json", summary)
    return summary
