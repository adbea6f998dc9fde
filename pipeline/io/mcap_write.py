"""The project's MCAP writer: whole streams as arrays in, one time-ordered log out.

Two encodings (SPEC 4.2):

- ``json``: ``message_encoding = "json"``, ``schema_encoding = "jsonschema"`` with the schemas
  below (Foxglove opens these logs). Timestamps inside messages are ``{"sec", "nsec"}`` and are
  the sample times; MCAP ``log_time`` equals them.
- ``ros2``: CDR messages with ``ros2msg`` schemas, encoded by ``mcap_ros2``:
  ``geometry_msgs/msg/PoseStamped`` (pose), ``lateral_line_msgs/msg/RingSample``
  (``std_msgs/Header header``, ``int32[] counts``, ``bool[] valid``; a silent module has
  ``valid = false`` and ``counts = 0``), ``std_msgs/msg/Float64`` (plate; its ``log_time`` is the
  sample time), ``lateral_line_msgs/msg/ControllerState`` and ``lateral_line_msgs/msg/Event``.

Every message of every stream is written merged in time order (ties in stream order). The
writer's options are fixed (zstd chunks of 1 MiB, CRCs on, a fixed library string) and nothing
depends on the wall clock, so the same streams give byte-identical files.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from mcap.writer import CompressionType, Writer

from pipeline.io.atomic import atomic_path

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: Library string in the MCAP header (fixed: no version, so files do not change with it).
LIBRARY = "llpipe-synth"
CHUNK_SIZE = 1 << 20

ROLES = ("ring", "pose", "plate", "controller", "event")

_STAMP = {
    "type": "object",
    "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
    "required": ["sec", "nsec"],
}

#: JSON schemas of SPEC 4.2, by role: (schema name, schema).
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
                    "description": "ADC code per module in manifest order; null = no answer",
                    "items": {"type": ["integer", "null"]},
                },
            },
            "required": ["timestamp", "counts"],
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
    "event": (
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
    "plate": ("std_msgs/msg/Float64", "float64 data"),
    "controller": (
        "lateral_line_msgs/msg/ControllerState",
        "std_msgs/Header header\n"
        "string mode\n"
        "float64 setpoint_y_m\n"
        "float64 command_force_n\n" + _HEADER_DEF,
    ),
    "event": (
        "lateral_line_msgs/msg/Event",
        "std_msgs/Header header\nstring label\n" + _HEADER_DEF,
    ),
}


@dataclass(frozen=True)
class Stream:
    """One topic's messages as arrays.

    Attributes:
        topic: MCAP topic.
        role: one of ``ring``, ``pose``, ``plate``, ``controller``, ``event``.
        t_ns: sample times [ns], shape (M,), int64.
        columns: the role's fields as arrays of length M:
            ring: ``counts`` (M, K) float (NaN = no value);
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
        rows = [",".join("null" if x != x else str(int(x)) for x in row) for row in counts.tolist()]
        return [
            b'{"timestamp":{"sec":%d,"nsec":%d},"counts":[%s]}' % (a, b, r.encode())
            for a, b, r in zip(sec, nsec, rows, strict=True)
        ]
    if s.role == "pose":
        p = np.asarray(c["position"], dtype=np.float64).tolist()
        q = np.asarray(c["orientation"], dtype=np.float64).tolist()
        fid = json.dumps(str(c.get("frame_id", "world"))).encode()
        return [
            b'{"timestamp":{"sec":%d,"nsec":%d},"frame_id":%s,"pose":{"position":'
            b'{"x":%r,"y":%r,"z":%r},"orientation":{"x":%r,"y":%r,"z":%r,"w":%r}}}'
            % (a, b, fid, *pp, *qq)
            for a, b, pp, qq in zip(sec, nsec, p, q, strict=True)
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
    if s.role == "event":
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
    if s.role == "pose":
        p = np.asarray(c["position"], dtype=np.float64).tolist()
        q = np.asarray(c["orientation"], dtype=np.float64).tolist()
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
    if s.role == "event":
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
        encoding: ``"json"`` (default, SPEC 4.2) or ``"ros2"`` (CDR).
        metadata: optional string key/values written as an MCAP metadata record ``llpipe``.
    """
    if encoding not in ("json", "ros2"):
        raise ValueError(f"unknown encoding {encoding!r} (json or ros2)")
    payloads: list[list[bytes]] = []
    for s in streams:
        if s.role not in ROLES:
            raise ValueError(f"{s.topic}: unknown stream role {s.role!r}")
        if encoding == "json":
            payloads.append(_json_payloads(s))
        else:
            name, text = ROS2_SCHEMAS[s.role]
            encode = _ros2_encoder(name, text)
            payloads.append([encode(m) for m in _ros2_messages(s)])
    times = np.concatenate([np.asarray(s.t_ns, np.int64) for s in streams])
    which = np.concatenate([np.full(len(s.t_ns), i, np.int64) for i, s in enumerate(streams)])
    index = np.concatenate([np.arange(len(s.t_ns), dtype=np.int64) for s in streams])
    order = np.lexsort((index, which, times))
    counts: dict[str, int] = {}
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        w = Writer(f, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        w.start(profile="ros2" if encoding == "ros2" else "", library=LIBRARY)
        schema_ids: dict[str, int] = {}
        channel_ids: list[int] = []
        for s in streams:
            if s.role not in schema_ids:
                if encoding == "json":
                    name, schema = JSON_SCHEMAS[s.role]
                    data = json.dumps(schema, sort_keys=True).encode()
                    schema_ids[s.role] = w.register_schema(name, "jsonschema", data)
                else:
                    name, text = ROS2_SCHEMAS[s.role]
                    schema_ids[s.role] = w.register_schema(name, "ros2msg", text.encode())
            channel_ids.append(
                w.register_channel(
                    topic=s.topic,
                    message_encoding="json" if encoding == "json" else "cdr",
                    schema_id=schema_ids[s.role],
                )
            )
            counts[s.topic] = len(s.t_ns)
        seq = [0] * len(streams)
        tl = times.tolist()
        wl = which.tolist()
        il = index.tolist()
        for k in order.tolist():
            i = wl[k]
            w.add_message(
                channel_id=channel_ids[i],
                log_time=tl[k],
                publish_time=tl[k],
                sequence=seq[i],
                data=payloads[i][il[k]],
            )
            seq[i] += 1
        if metadata:
            w.add_metadata("llpipe", dict(sorted(metadata.items())))
        w.finish()  # type: ignore[no-untyped-call]
    return counts
