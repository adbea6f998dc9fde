"""The project's MCAP writer: whole streams as arrays in, one time-ordered log out.

Two encodings (docs/ingest.md):

- ``json``: ``message_encoding = "json"``, ``schema_encoding = "jsonschema"`` with the schemas
  below (Foxglove opens these logs: one ``type`` per field, one item type per array, no
  ``null``). Timestamps inside messages are ``{"sec", "nsec"}`` and are the sample times; MCAP
  ``log_time`` equals them. A ring message carries ``counts`` (integers) and a parallel
  ``valid`` array, as the ROS 2 message does: a silent module has ``valid = false`` and
  ``counts = 0``.
- ``ros2``: CDR messages with ``ros2msg`` schemas, encoded by ``mcap_ros2``:
  ``geometry_msgs/msg/PoseStamped`` (pose), ``lateral_line_msgs/msg/RingSample``
  (``std_msgs/Header header``, ``int32[] counts``, ``bool[] valid``; a silent module has
  ``valid = false`` and ``counts = 0``), ``std_msgs/msg/Float64`` (plate; its ``log_time`` is the
  sample time), ``lateral_line_msgs/msg/ControllerState`` and ``lateral_line_msgs/msg/Event``.

A ring may instead be written as a pressure driver publishes it (role ``ring_f32``):
``std_msgs/msg/Float32MultiArray`` with the module pressures in ``data`` [Pa] (float32; a
module without a value is NaN), no header: ``log_time`` is the sample time; ``ros2`` only.
Its manifest needs a ``[topics.fields.rings.<ring>]`` mapping (docs/manifest.md).

Every message of every stream is written merged in time order (ties in stream order). The
writer's options are fixed (zstd chunks of 1 MiB, CRCs on, a fixed library string) and nothing
depends on the wall clock, so the same streams give byte-identical files.
"""

from __future__ import annotations

import json
import struct
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import numpy.typing as npt
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

from pipeline.io.atomic import atomic_path

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

MCAP0_MAGIC = b"\x89MCAP0\r\n"
#: Library string in the MCAP header (fixed: no version, so files do not change with it).
LIBRARY = "llpipe-synth"
CHUNK_SIZE = 1 << 20

ROLES = ("ring", "ring_f32", "pose", "plate", "controller", "events")

_STAMP = {
    "type": "object",
    "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
    "required": ["sec", "nsec"],
}

#: JSON schemas of docs/ingest.md, by role: (schema name, schema).
JSON_SCHEMAS: dict[str, tuple[str, dict[str, Any]]] = {
    "ring": (
        "lateral_line.RingSample",
        {
            "type": "object",
            "title": "lateral_line.RingSample",
            "description": "One sample of a ring of differential pressure modules (ADC codes).",
            "properties": {
                "timestamp": _STAMP,
                "counts": {
                    "type": "array",
                    "description": "ADC code per module in manifest order (0 where valid is false)",
                    "items": {"type": "integer"},
                },
                "valid": {
                    "type": "array",
                    "description": "per module: false = the module gave no value",
                    "items": {"type": "boolean"},
                },
            },
            "required": ["timestamp", "counts", "valid"],
        },
    ),
    "pose": (
        "foxglove.PoseInFrame",
        {
            "type": "object",
            "title": "foxglove.PoseInFrame",
            "description": "A timestamped pose in a named coordinate frame",
            "properties": {
                "timestamp": _STAMP,
                "frame_id": {"type": "string"},
                "pose": {
                    "type": "object",
                    "properties": {
                        "position": {
                            "type": "object",
                            "properties": {k: {"type": "number"} for k in "xyz"},
                        },
                        "orientation": {
                            "type": "object",
                            "properties": {k: {"type": "number"} for k in "xyzw"},
                        },
                    },
                },
            },
            "required": ["timestamp", "frame_id", "pose"],
        },
    ),
    "plate": (
        "lateral_line.PlateState",
        {
            "type": "object",
            "title": "lateral_line.PlateState",
            "description": "Heave position of the wave generator's plate root [m]",
            "properties": {"timestamp": _STAMP, "position_m": {"type": "number"}},
            "required": ["timestamp", "position_m"],
        },
    ),
    "controller": (
        "lateral_line.ControllerState",
        {
            "type": "object",
            "title": "lateral_line.ControllerState",
            "description": "Sway controller state: mode, setpoint [m] and commanded force [N]",
            "properties": {
                "timestamp": _STAMP,
                "mode": {"type": "string"},
                "setpoint_y_m": {"type": "number"},
                "command_force_n": {"type": "number"},
            },
            "required": ["timestamp", "mode", "setpoint_y_m", "command_force_n"],
        },
    ),
    "events": (
        "lateral_line.Event",
        {
            "type": "object",
            "title": "lateral_line.Event",
            "description": "A labelled moment of the experiment (hold_start, quiet_start, ...)",
            "properties": {"timestamp": _STAMP, "label": {"type": "string"}},
            "required": ["timestamp", "label"],
        },
    ),
}

_HEADER_DEF = """================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec"""

#: ROS 2 message definitions by role: (type name, ros2msg text with dependencies).
ROS2_SCHEMAS: dict[str, tuple[str, str]] = {
    "ring": (
        "lateral_line_msgs/msg/RingSample",
        "# One sample of a ring of differential pressure modules.\n"
        "std_msgs/Header header\n"
        "int32[] counts  # ADC code per module, manifest order (0 where valid is false)\n"
        "bool[] valid    # false: the module gave no value\n" + _HEADER_DEF,
    ),
    "pose": (
        "geometry_msgs/msg/PoseStamped",
        "std_msgs/Header header\n"
        "Pose pose\n" + _HEADER_DEF + "\n"
        "================================================================================\n"
        "MSG: geometry_msgs/Pose\n"
        "Point position\n"
        "Quaternion orientation\n"
        "================================================================================\n"
        "MSG: geometry_msgs/Point\n"
        "float64 x\nfloat64 y\nfloat64 z\n"
        "================================================================================\n"
        "MSG: geometry_msgs/Quaternion\n"
        "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1",
    ),
    "ring_f32": (
        "std_msgs/msg/Float32MultiArray",
        "MultiArrayLayout layout\n"
        "float32[] data\n"
        "================================================================================\n"
        "MSG: std_msgs/MultiArrayLayout\n"
        "MultiArrayDimension[] dim\n"
        "uint32 data_offset\n"
        "================================================================================\n"
        "MSG: std_msgs/MultiArrayDimension\n"
        "string label\n"
        "uint32 size\n"
        "uint32 stride",
    ),
    "plate": ("std_msgs/msg/Float64", "float64 data"),
    "controller": (
        "lateral_line_msgs/msg/ControllerState",
        "std_msgs/Header header\n"
        "string mode\n"
        "float64 setpoint_y_m\n"
        "float64 command_force_n\n" + _HEADER_DEF,
    ),
    "events": (
        "lateral_line_msgs/msg/Event",
        "std_msgs/Header header\nstring label\n" + _HEADER_DEF,
    ),
}


@dataclass(frozen=True)
class Stream:
    """One topic's messages as arrays.

    Attributes:
        topic: MCAP topic.
        role: one of ``ring``, ``pose``, ``plate``, ``controller``, ``events``.
        t_ns: sample times [ns], shape (M,), int64.
        columns: the role's fields as arrays of length M:
            ring: ``counts`` (M, K) float (NaN = no value);
            ring_f32: ``values`` (M, K) float [Pa] (NaN = no value), written as float32
            (``ros2`` only);
            pose: ``position`` (M, 3) [m], ``orientation`` (M, 4) ``[x, y, z, w]``,
            ``frame_id`` (str);
            plate: ``position_m`` (M,);
            controller: ``mode`` (M,) str, ``setpoint_y_m`` (M,), ``command_force_n`` (M,);
            event: ``label`` (M,) str.
    """

    topic: str
    role: str
    t_ns: IntArray
    columns: dict[str, Any] = field(default_factory=dict)


def _stamp_parts(t_ns: IntArray) -> tuple[list[int], list[int]]:
    t = np.asarray(t_ns, dtype=np.int64)
    return (t // 1_000_000_000).tolist(), (t % 1_000_000_000).tolist()


def _json_payloads(s: Stream) -> list[bytes]:
    sec, nsec = _stamp_parts(s.t_ns)
    c = s.columns
    if s.role == "ring":
        counts = np.asarray(c["counts"], dtype=np.float64)
        ok = np.isfinite(counts)
        ints = np.where(ok, counts, 0).astype(np.int64).tolist()
        rows = [",".join(map(str, row)).encode() for row in ints]
        flags = [",".join("true" if v else "false" for v in row).encode() for row in ok.tolist()]
        return [
            b'{"timestamp":{"sec":%d,"nsec":%d},"counts":[%s],"valid":[%s]}' % (a, b, r, v)
            for a, b, r, v in zip(sec, nsec, rows, flags, strict=True)
        ]
    if s.role == "pose":
        p: list[list[float]] = np.asarray(c["position"], dtype=np.float64).tolist()
        q: list[list[float]] = np.asarray(c["orientation"], dtype=np.float64).tolist()
        fid = json.dumps(str(c.get("frame_id", "world"))).encode()
        return [
            b'{"timestamp":{"sec":%d,"nsec":%d},"frame_id":%s,"pose":{"position":'
            b'{"x":%r,"y":%r,"z":%r},"orientation":{"x":%r,"y":%r,"z":%r,"w":%r}}}'
            % (a, b, fid, x, y, z, qx, qy, qz, qw)
            for a, b, (x, y, z), (qx, qy, qz, qw) in zip(sec, nsec, p, q, strict=True)
        ]
    if s.role == "plate":
        pos = np.asarray(c["position_m"], dtype=np.float64).tolist()
        return [
            b'{"timestamp":{"sec":%d,"nsec":%d},"position_m":%r}' % (a, b, x)
            for a, b, x in zip(sec, nsec, pos, strict=True)
        ]
    if s.role == "controller":
        modes = [json.dumps(str(m)).encode() for m in c["mode"]]
        sp = np.asarray(c["setpoint_y_m"], dtype=np.float64).tolist()
        fc = np.asarray(c["command_force_n"], dtype=np.float64).tolist()
        return [
            b'{"timestamp":{"sec":%d,"nsec":%d},"mode":%s,"setpoint_y_m":%r,'
            b'"command_force_n":%r}' % (a, b, m, x, f)
            for a, b, m, x, f in zip(sec, nsec, modes, sp, fc, strict=True)
        ]
    if s.role == "events":
        return [
            b'{"timestamp":{"sec":%d,"nsec":%d},"label":%s}' % (a, b, json.dumps(str(lab)).encode())
            for a, b, lab in zip(sec, nsec, c["label"], strict=True)
        ]
    raise ValueError(f"unknown stream role {s.role!r}")


def _ros2_messages(s: Stream) -> list[dict[str, Any]]:
    sec, nsec = _stamp_parts(s.t_ns)
    c = s.columns
    frame = str(c.get("frame_id", ""))

    def header(a: int, b: int) -> dict[str, Any]:
        return {"stamp": {"sec": a, "nanosec": b}, "frame_id": frame}

    if s.role == "ring":
        counts = np.asarray(c["counts"], dtype=np.float64)
        valid = np.isfinite(counts)
        ints = np.where(valid, counts, 0).astype(np.int64).tolist()
        vl = valid.tolist()
        return [
            {"header": header(a, b), "counts": ci, "valid": vi}
            for a, b, ci, vi in zip(sec, nsec, ints, vl, strict=True)
        ]
    if s.role == "ring_f32":
        vals = np.asarray(c["values"], dtype=np.float32).astype(np.float64).tolist()
        layout = {"dim": [], "data_offset": 0}
        return [{"layout": layout, "data": row} for row in vals]
    if s.role == "pose":
        p: list[list[float]] = np.asarray(c["position"], dtype=np.float64).tolist()
        q: list[list[float]] = np.asarray(c["orientation"], dtype=np.float64).tolist()
        return [
            {
                "header": header(a, b),
                "pose": {
                    "position": {"x": pp[0], "y": pp[1], "z": pp[2]},
                    "orientation": {"x": qq[0], "y": qq[1], "z": qq[2], "w": qq[3]},
                },
            }
            for a, b, pp, qq in zip(sec, nsec, p, q, strict=True)
        ]
    if s.role == "plate":
        return [{"data": x} for x in np.asarray(c["position_m"], dtype=np.float64).tolist()]
    if s.role == "controller":
        sp = np.asarray(c["setpoint_y_m"], dtype=np.float64).tolist()
        fc = np.asarray(c["command_force_n"], dtype=np.float64).tolist()
        return [
            {"header": header(a, b), "mode": str(m), "setpoint_y_m": x, "command_force_n": f}
            for a, b, m, x, f in zip(sec, nsec, c["mode"], sp, fc, strict=True)
        ]
    if s.role == "events":
        return [
            {"header": header(a, b), "label": str(lab)}
            for a, b, lab in zip(sec, nsec, c["label"], strict=True)
        ]
    raise ValueError(f"unknown stream role {s.role!r}")


def _ros2_encoder(type_name: str, text: str) -> Callable[[Any], bytes]:
    from mcap_ros2._dynamic import serialize_dynamic

    enc = serialize_dynamic(type_name, text)[type_name]

    def encode(msg: Any) -> bytes:
        return bytes(enc(msg))

    return encode


def _encode_payloads(s: Stream, encoding: str) -> list[bytes]:
    if s.role not in ROLES:
        raise ValueError(f"{s.topic}: unknown stream role {s.role!r}")
    if s.role not in JSON_SCHEMAS and encoding == "json":
        raise ValueError(f"{s.topic}: role {s.role!r} is a ROS 2 message (encoding ros2)")
    if encoding == "json":
        return _json_payloads(s)
    name, text = ROS2_SCHEMAS[s.role]
    encode = _ros2_encoder(name, text)
    return [encode(m) for m in _ros2_messages(s)]


_MESSAGE_HEADER = np.dtype(
    [
        ("op", "u1"),
        ("length", "<u8"),
        ("channel", "<u2"),
        ("sequence", "<u4"),
        ("log_time", "<u8"),
        ("publish_time", "<u8"),
    ]
)


def _record(build: Callable[[RecordBuilder], None]) -> bytes:
    rb = RecordBuilder()
    build(rb)
    return bytes(rb.end())  # type: ignore[no-untyped-call]


def _message_index(channel: int, log_times: IntArray, offsets: IntArray) -> bytes:
    pairs = np.stack([log_times, offsets], axis=1).astype("<u8").tobytes()
    return (
        struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + len(pairs), channel, len(pairs)) + pairs
    )


def _write_container(
    f: BinaryIO,
    profile: str,
    schemas: list[Schema],
    channels: list[Channel],
    log_time: IntArray,
    channel_id: npt.NDArray[np.int64],
    sequence: npt.NDArray[np.int64],
    payloads: list[bytes],
    metadata: dict[str, str] | None,
) -> None:
    """Write a chunked, indexed MCAP file from messages already in time order.

    Equivalent to :class:`mcap.writer.Writer` with zstd chunks, CRCs and full indexes, but
    the message and message-index records are packed with numpy instead of one Python call
    per field, which is what makes a million-message campaign fast.
    """
    pos = 0

    def emit(b: bytes) -> None:
        nonlocal pos
        f.write(b)
        pos += len(b)

    emit(MCAP0_MAGIC)
    emit(_record(Header(profile, LIBRARY).write))
    for sc in schemas:
        emit(_record(sc.write))
    for ch in channels:
        emit(_record(ch.write))
    n = len(payloads)
    lengths = np.fromiter((len(p) for p in payloads), dtype=np.int64, count=n)
    head = np.zeros(n, dtype=_MESSAGE_HEADER)
    head["op"] = int(Opcode.MESSAGE)
    head["length"] = lengths + 22
    head["channel"] = channel_id
    head["sequence"] = sequence
    head["log_time"] = log_time
    head["publish_time"] = log_time
    head_bytes = head.tobytes()
    rec_size = lengths + 31
    ends = np.cumsum(rec_size)
    chunk_indexes: list[ChunkIndex] = []
    compressor = zstandard.ZstdCompressor()
    start = 0
    while start < n:
        base = int(ends[start - 1]) if start else 0
        stop = min(int(np.searchsorted(ends, base + CHUNK_SIZE, side="right")) + 1, n)
        parts: list[bytes] = []
        for i in range(start, stop):
            parts.append(head_bytes[31 * i : 31 * i + 31])
            parts.append(payloads[i])
        data = b"".join(parts)
        compressed = compressor.compress(data)
        lt = log_time[start:stop]
        chunk = Chunk(
            compression="zstd",
            data=compressed,
            message_start_time=int(lt.min()),
            message_end_time=int(lt.max()),
            uncompressed_crc=zlib.crc32(data),
            uncompressed_size=len(data),
        )
        chunk_start = pos
        chunk_bytes = _record(chunk.write)
        emit(chunk_bytes)
        offsets_in_chunk = np.concatenate([[0], ends[start:stop] - base])[:-1]
        chans = channel_id[start:stop]
        index_offsets: dict[int, int] = {}
        index_start = pos
        for c in sorted(set(chans.tolist())):
            m = chans == c
            index_offsets[c] = pos
            emit(_message_index(c, lt[m], offsets_in_chunk[m]))
        chunk_indexes.append(
            ChunkIndex(
                message_start_time=chunk.message_start_time,
                message_end_time=chunk.message_end_time,
                chunk_start_offset=chunk_start,
                chunk_length=len(chunk_bytes),
                message_index_offsets=index_offsets,
                message_index_length=pos - index_start,
                compression="zstd",
                compressed_size=len(compressed),
                uncompressed_size=len(data),
            )
        )
        start = stop
    metadata_indexes: list[MetadataIndex] = []
    if metadata:
        offset = pos
        rec = _record(Metadata(name="llpipe", metadata=dict(sorted(metadata.items()))).write)
        emit(rec)
        metadata_indexes.append(MetadataIndex(offset=offset, length=len(rec), name="llpipe"))
    emit(_record(DataEnd(0).write))
    summary_start = pos
    counts = np.bincount(channel_id, minlength=max([c.id for c in channels] + [0]) + 1)
    stats = Statistics(
        attachment_count=0,
        channel_count=len(channels),
        channel_message_counts={c.id: int(counts[c.id]) for c in channels},
        chunk_count=len(chunk_indexes),
        message_count=n,
        message_end_time=int(log_time.max()) if n else 0,
        message_start_time=int(log_time.min()) if n else 0,
        metadata_count=len(metadata_indexes),
        schema_count=len(schemas),
    )
    groups: list[tuple[int, list[Any]]] = [
        (Opcode.SCHEMA, list(schemas)),
        (Opcode.CHANNEL, list(channels)),
        (Opcode.STATISTICS, [stats]),
        (Opcode.CHUNK_INDEX, list(chunk_indexes)),
        (Opcode.METADATA_INDEX, list(metadata_indexes)),
    ]
    summary = bytearray()
    offsets: list[SummaryOffset] = []
    for opcode, records in groups:
        if not records:
            continue
        group_start = summary_start + len(summary)
        for r in records:
            summary += _record(r.write)
        offsets.append(
            SummaryOffset(opcode, group_start, summary_start + len(summary) - group_start)
        )
    summary_offset_start = summary_start + len(summary)
    for o in offsets:
        summary += _record(o.write)
    crc = zlib.crc32(bytes(summary))
    crc = zlib.crc32(
        struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, summary_offset_start), crc
    )
    emit(bytes(summary))
    emit(_record(Footer(summary_start, summary_offset_start, crc).write))
    emit(MCAP0_MAGIC)


def write_log(
    path: str | Path,
    streams: Sequence[Stream],
    encoding: str = "json",
    metadata: dict[str, str] | None = None,
) -> dict[str, int]:
    """Write streams into one MCAP file atomically; returns the message count per topic.

    Args:
        path: output ``.mcap`` file (written via a temporary sibling).
        streams: the topics to write; each topic appears once.
        encoding: ``"json"`` (default, docs/ingest.md) or ``"ros2"`` (CDR).
        metadata: optional string key/values written as an MCAP metadata record ``llpipe``.
    """
    if encoding not in ("json", "ros2"):
        raise ValueError(f"unknown encoding {encoding!r} (json or ros2)")
    payloads = [_encode_payloads(s, encoding) for s in streams]
    schemas: list[Schema] = []
    schema_of: dict[str, int] = {}
    channels: list[Channel] = []
    for s in streams:
        if s.role not in schema_of:
            sid = len(schemas) + 1
            if encoding == "json":
                name, schema = JSON_SCHEMAS[s.role]
                data = json.dumps(schema, sort_keys=True).encode()
                schemas.append(Schema(id=sid, name=name, encoding="jsonschema", data=data))
            else:
                name, text = ROS2_SCHEMAS[s.role]
                schemas.append(Schema(id=sid, name=name, encoding="ros2msg", data=text.encode()))
            schema_of[s.role] = sid
        channels.append(
            Channel(
                id=len(channels),
                topic=s.topic,
                message_encoding="json" if encoding == "json" else "cdr",
                metadata={},
                schema_id=schema_of[s.role],
            )
        )
    times = np.concatenate([np.asarray(s.t_ns, np.int64) for s in streams])
    which = np.concatenate([np.full(len(s.t_ns), i, np.int64) for i, s in enumerate(streams)])
    index = np.concatenate([np.arange(len(s.t_ns), dtype=np.int64) for s in streams])
    order = np.lexsort((index, which, times))
    ordered = [
        payloads[w][i] for w, i in zip(which[order].tolist(), index[order].tolist(), strict=True)
    ]
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        _write_container(
            f,
            "ros2" if encoding == "ros2" else "",
            schemas,
            channels,
            times[order],
            which[order],
            index[order],
            ordered,
            metadata,
        )
    return {s.topic: len(s.t_ns) for s in streams}
