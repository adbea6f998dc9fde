"""Decoding MCAP payloads: JSON and ROS 2 (CDR) messages of one channel -> numpy columns.

The payloads of one channel in one chunk (a :class:`pipeline.io.mcap_scan.Batch` entry) become
the columns of one stream role (ring, pose, plate, controller, events); the field mapping is
documented in docs/ingest.md. A message that does not meet the input contract raises
:class:`DecodeError` with its time where known; the caller names the file and the topic.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from operator import itemgetter
from typing import Any

import numpy as np
import numpy.typing as npt
import orjson

from pipeline.config import PoseFields, RingFields, StreamFields
from pipeline.io.json_fixed import decode_ring
from pipeline.io.mcap_scan import Channel

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

Columns = dict[str, Any]
#: appended where a ring or pose message lacks the default layout's fields
LAYOUT_HINT = (
    " (another message layout? name its fields in [topics.fields], docs/manifest.md; "
    "llpipe inspect LOG suggests them)"
)
#: a configured message layout (docs/manifest.md), or None for the default of docs/ingest.md
Layout = RingFields | PoseFields | StreamFields | None


class DecodeError(Exception):
    """A message does not meet the input contract; ``t_ns`` is its time where known."""

    def __init__(self, what: str, t_ns: int | None = None) -> None:
        super().__init__(what)
        self.what = what
        self.t_ns = t_ns


def _json_list(payloads: Sequence[bytes], log_times: Sequence[int]) -> list[Any]:
    """Parse JSON payloads; ``NaN`` / ``Infinity`` tokens (written by Python's json module, so
    found in real logs) are read as non-finite numbers, which later checks treat as missing."""
    try:
        objs = orjson.loads(b"[" + b",".join(payloads) + b"]")
        if isinstance(objs, list) and len(objs) == len(payloads):
            return objs
    except orjson.JSONDecodeError:
        pass
    out = []
    for p, lt in zip(payloads, log_times, strict=True):  # slow path: find the culprit
        try:
            out.append(orjson.loads(p))
            continue
        except orjson.JSONDecodeError as err:
            strict_err = err
        try:
            out.append(json.loads(p))  # the standard library also reads NaN and Infinity
        except (ValueError, RecursionError) as err:
            raise DecodeError(f"message is not valid JSON ({strict_err})", int(lt)) from err
    return out


#: largest ``timestamp.sec`` and ``nsec`` (in magnitude) :func:`_int_stamps` computes in int64:
#: 9e9 s * 1e9 + 1e17 ns stays below 2^63
_MAX_SEC = 9_000_000_000
_MAX_NSEC = 10**17


def _int_stamps(objs: Sequence[Any]) -> IntArray | None:
    """``timestamp.sec * 1e9 + timestamp.nsec`` [ns] of every message when all are plain
    ``int`` within :data:`_MAX_SEC` / :data:`_MAX_NSEC` (so the int64 sum is Python's exact
    one), read with C-level maps; None otherwise (the general code then decides)."""
    try:
        ts = list(map(itemgetter("timestamp"), objs))
        sec = list(map(itemgetter("sec"), ts))
        nsec = list(map(itemgetter("nsec"), ts))
    except (KeyError, TypeError, IndexError):
        return None
    if set(map(type, sec)) != {int} or set(map(type, nsec)) != {int}:
        return None
    try:
        s, n = np.array(sec, dtype=np.int64), np.array(nsec, dtype=np.int64)
    except OverflowError:
        return None
    if max(-int(s.min()), int(s.max())) > _MAX_SEC or max(-int(n.min()), int(n.max())) > _MAX_NSEC:
        return None
    out: IntArray = s * 1_000_000_000 + n
    return out


def _json_times(objs: Sequence[Any], log_times: Sequence[int]) -> IntArray:
    """Sample times [ns]: ``timestamp.{sec,nsec}``, else the MCAP log_time (docs/ingest.md)."""
    fast = _int_stamps(objs)
    if fast is not None:
        return fast
    try:
        return np.fromiter(
            (o["timestamp"]["sec"] * 1_000_000_000 + o["timestamp"]["nsec"] for o in objs),
            np.int64,
            len(objs),
        )
    except (KeyError, TypeError, OverflowError):
        pass
    out = np.empty(len(objs), np.int64)
    for i, (o, lt) in enumerate(zip(objs, log_times, strict=True)):
        ts = o.get("timestamp") if isinstance(o, dict) else None
        if ts is None:
            out[i] = lt
            continue
        try:
            sec, nsec = ts["sec"], ts["nsec"]
            if isinstance(sec, bool) or not isinstance(sec, int) or not isinstance(nsec, int):
                raise TypeError
            out[i] = sec * 1_000_000_000 + nsec
        except (KeyError, TypeError, OverflowError) as err:
            raise DecodeError(f"bad timestamp {ts!r} (want {{sec, nsec}})", int(lt)) from err
    return out


def _fields(objs: Sequence[Any], t: IntArray, names: Sequence[str]) -> dict[str, list[Any]]:
    """The values of the dotted field paths ``names`` (one or three keys), message by
    message; a path's common prefix (``pose.position``) is looked up once for its fields."""
    out: dict[str, list[Any]] = {}
    levels: dict[tuple[str, ...], list[Any]] = {(): list(objs)}
    for name in names:
        path = name.split(".")
        try:
            if len(path) not in (1, 3):
                raise ValueError(f"field path {name!r} has {len(path)} keys (want 1 or 3)")
            out[name] = _level(levels, tuple(path))
        except (KeyError, TypeError) as err:
            for i, o in enumerate(objs):
                cur = o
                try:
                    for p in path:
                        cur = cur[p]
                except (KeyError, TypeError):
                    raise DecodeError(f"field {name!r} missing", int(t[i])) from err
            raise
    return out


def _level(levels: dict[tuple[str, ...], list[Any]], path: tuple[str, ...]) -> list[Any]:
    """``[o[path[0]]...[path[-1]] for o in objs]``, each prefix's list kept in ``levels``."""
    got = levels.get(path)
    if got is None:
        got = levels[path] = list(map(itemgetter(path[-1]), _level(levels, path[:-1])))
    return got


def _floats(values: list[Any], name: str, t: IntArray) -> FloatArray:
    try:
        return np.array(values, dtype=np.float64)
    except (TypeError, ValueError) as err:
        for i, v in enumerate(values):
            if v is not None and not isinstance(v, int | float):
                raise DecodeError(f"field {name!r} is not a number: {v!r}", int(t[i])) from err
        raise DecodeError(f"field {name!r}: {err}") from err


def _strings(values: list[Any], name: str, t: IntArray) -> npt.NDArray[np.object_]:
    if set(map(type, values)) <= {str}:
        return np.array(values, dtype=object)
    for i, v in enumerate(values):
        if not isinstance(v, str):
            raise DecodeError(f"field {name!r} is not a string: {v!r}", int(t[i]))
    return np.array(values, dtype=object)


def _counts(rows: Sequence[Any], n_modules: int, t: IntArray) -> FloatArray:
    """(n, K) counts with NaN for null; error naming the time if a row has the wrong length."""
    if rows:
        try:
            out = np.array(rows, dtype=np.float64)
            if out.shape == (len(rows), n_modules):
                return out
        except (TypeError, ValueError):
            pass
    for i, r in enumerate(rows):
        if not isinstance(r, list) or len(r) != n_modules:
            got = len(r) if isinstance(r, list) else type(r).__name__
            raise DecodeError(
                f"counts has {got} values, the manifest's ring has {n_modules} modules", int(t[i])
            )
    if not rows:
        return np.empty((0, n_modules), np.float64)
    try:
        return np.array(rows, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise DecodeError(f"counts holds a value that is not an integer or null: {err}") from err


def _valid_flags(objs: Sequence[Any], shape: tuple[int, ...], t: IntArray) -> npt.NDArray[np.bool_]:
    """(n, K) ``valid`` flags of ring messages (all true where a message has none)."""
    try:
        fast = np.array([o["valid"] for o in objs])
        if fast.dtype == np.bool_ and fast.shape == shape:
            return fast
    except (KeyError, ValueError):
        pass
    out = np.ones(shape, dtype=bool)
    for i, o in enumerate(objs):
        v = o.get("valid")
        if v is None:
            continue
        if not isinstance(v, list) or len(v) != shape[1] or not all(isinstance(x, bool) for x in v):
            raise DecodeError(f"valid must be {shape[1]} booleans, one per module", int(t[i]))
        out[i] = v
    return out


def _custom_ring(layout: Layout) -> RingFields | None:
    """The ring layout when it is not the default one (values or flags configured)."""
    if isinstance(layout, RingFields) and (layout.values is not None or layout.valid is not None):
        return layout
    return None


def _custom_pose(layout: Layout) -> PoseFields | None:
    if isinstance(layout, PoseFields) and (
        layout.position or layout.orientation or layout.frame_id
    ):
        return layout
    return None


def _custom_stream(role: str, layout: Layout) -> StreamFields | None:
    """The plate's, controller's or events' layout when field paths are configured."""
    if role in ("plate", "controller", "events") and isinstance(layout, StreamFields):
        return layout if layout.paths else None
    return None


def _default_layout(role: str, layout: Layout) -> bool:
    """True when ``role`` is decoded by the default layout of docs/ingest.md (time included)."""
    if layout is None:
        return True
    if layout.stamp != "auto":
        return False
    if role == "ring":
        return _custom_ring(layout) is None
    return role != "pose" or _custom_pose(layout) is None


def _layout_times(
    objs: Sequence[Any], log_times: Sequence[int], layout: Layout, auto: Callable[[], IntArray]
) -> IntArray:
    if layout is None or layout.stamp == "auto":
        return auto()
    from pipeline.io.mcap_layout import stamps

    return stamps(objs, log_times, layout.stamp, auto)


def _layout_ring(objs: Sequence[Any], t: IntArray, layout: RingFields, k: int) -> FloatArray:
    from dataclasses import replace

    from pipeline.io.mcap_layout import ring_values

    if layout.values is None:
        layout = replace(layout, values="counts")
    return ring_values(objs, t, layout, k)


def decode_json(
    role: str,
    payloads: Sequence[bytes],
    log_times: Sequence[int],
    n_modules: int = 0,
    layout: Layout = None,
) -> Columns:
    """Columns of one role from JSON payloads (docs/ingest.md field names, or the configured
    ``layout`` of docs/manifest.md "Message layout"; ``n_modules = 0`` with a ring layout:
    one module's value per message, ``counts`` of shape (n, 1)).

    A ring batch in the default layout written key for key is read with numpy
    (:mod:`pipeline.io.json_fixed`, same values); any other batch is parsed with ``orjson``.

    Raises:
        DecodeError: a message does not meet the contract (with its time where known).
    """
    if role == "ring" and _default_layout(role, layout):
        fast = decode_ring(payloads, n_modules)
        if fast is not None:
            return fast
    objs = _json_list(payloads, log_times)
    if set(map(type, objs)) != {dict}:
        for i, o in enumerate(objs):
            if not isinstance(o, dict):
                raise DecodeError("message is not a JSON object", int(log_times[i]))
    t = _layout_times(objs, log_times, layout, lambda: _json_times(objs, log_times))
    ring_layout = _custom_ring(layout) if role == "ring" else None
    if ring_layout is not None:
        return {"t_ns": t, "counts": _layout_ring(objs, t, ring_layout, n_modules)}
    pose_layout = _custom_pose(layout) if role == "pose" else None
    if pose_layout is not None:
        from pipeline.io.mcap_layout import pose_columns

        return pose_columns(objs, t, pose_layout, "frame_id")
    stream_layout = _custom_stream(role, layout)
    if stream_layout is not None:
        from pipeline.io.mcap_layout import stream_columns

        return stream_columns(objs, t, role, stream_layout)
    if role == "ring":
        try:
            rows = _fields(objs, t, ["counts"])["counts"]
        except DecodeError as err:
            raise DecodeError(err.what + LAYOUT_HINT, err.t_ns) from err
        counts = _counts(rows, n_modules, t)
        if any("valid" in o for o in objs):  # parallel flags; other loggers write null counts
            counts[~_valid_flags(objs, counts.shape, t)] = np.nan
        return {"t_ns": t, "counts": counts}
    if role == "pose":
        names = [f"pose.position.{a}" for a in "xyz"] + [f"pose.orientation.{a}" for a in "xyzw"]
        fs = _fields(objs, t, names)
        frame = [o.get("frame_id", "") for o in objs]
        cols: Columns = {"t_ns": t, "frame_id": _strings(frame, "frame_id", t)}
        for n, c in zip(names, ["x_m", "y_m", "z_m", "qx", "qy", "qz", "qw"], strict=True):
            cols[c] = _floats(fs[n], n, t)
        return cols
    if role in ("plate", "controller", "events"):
        try:
            return _json_stream(objs, t, role)
        except DecodeError as err:  # another layout? [topics.fields.<role>] names it
            if "missing" not in err.what:
                raise
            raise DecodeError(err.what + LAYOUT_HINT, err.t_ns) from err
    raise ValueError(f"unknown role {role!r}")


def _json_stream(objs: Sequence[Any], t: IntArray, role: str) -> Columns:
    """The plate's, controller's or events' columns of JSON objects in the default layout."""
    if role == "plate":
        return {
            "t_ns": t,
            "position_m": _floats(_fields(objs, t, ["position_m"])["position_m"], "position_m", t),
        }
    if role == "controller":
        fs = _fields(objs, t, ["mode", "setpoint_y_m", "command_force_n"])
        return {
            "t_ns": t,
            "mode": _strings(fs["mode"], "mode", t),
            "setpoint_y_m": _floats(fs["setpoint_y_m"], "setpoint_y_m", t),
            "command_force_n": _floats(fs["command_force_n"], "command_force_n", t),
        }
    return {"t_ns": t, "label": _strings(_fields(objs, t, ["label"])["label"], "label", t)}


# ---- ROS 2 -----------------------------------------------------------------------------------


def ros2_decoder(channel: Channel) -> Callable[[bytes], Any]:
    """A CDR decoder for the channel's ``ros2msg`` schema (mcap_ros2's dynamic decoder)."""
    from mcap_ros2._dynamic import generate_dynamic

    s = channel.schema
    if s is None or s.encoding != "ros2msg":
        raise DecodeError(f"CDR channel needs a ros2msg schema, has {s.encoding if s else None!r}")
    try:
        types = generate_dynamic(s.name, s.data.decode("utf-8"))
    except Exception as err:  # the generator raises bare exceptions on bad schema text
        raise DecodeError(f"cannot parse ros2msg schema {s.name!r}: {err}") from err
    if s.name not in types:
        raise DecodeError(f"cannot parse ros2msg schema {s.name!r}")
    fn: Callable[[bytes], Any] = types[s.name]
    return fn


def _stamp(m: Any, log_time: int) -> int:
    h = getattr(m, "header", None)
    if h is None:
        return int(log_time)
    return int(h.stamp.sec) * 1_000_000_000 + int(h.stamp.nanosec)


def decode_ros2(
    role: str,
    decoder: Callable[[bytes], Any],
    payloads: Sequence[bytes],
    log_times: Sequence[int],
    n_modules: int = 0,
    layout: Layout = None,
) -> Columns:
    """Columns of one role from CDR payloads (mapping in docs/ingest.md, or the configured
    ``layout`` as for :func:`decode_json`).

    Raises:
        DecodeError: a message does not decode or lacks a field (with its time where known).
    """
    msgs = []
    for p, lt in zip(payloads, log_times, strict=True):
        try:
            msgs.append(decoder(p))
        except Exception as err:  # CDR reader raises struct/index/unicode errors
            raise DecodeError(f"message does not decode as CDR ({err})", int(lt)) from err

    def auto() -> IntArray:
        try:
            return np.fromiter(
                (_stamp(m, lt) for m, lt in zip(msgs, log_times, strict=True)),
                np.int64,
                len(msgs),
            )
        except AttributeError as err:
            raise DecodeError(f"header has no stamp: {err}") from err

    t = _layout_times(msgs, log_times, layout, auto)
    ring_layout = _custom_ring(layout) if role == "ring" else None
    if ring_layout is not None:
        return {"t_ns": t, "counts": _layout_ring(msgs, t, ring_layout, n_modules)}
    pose_layout = _custom_pose(layout) if role == "pose" else None
    if pose_layout is not None:
        from pipeline.io.mcap_layout import pose_columns

        return pose_columns(msgs, t, pose_layout, "header.frame_id")
    stream_layout = _custom_stream(role, layout)
    if stream_layout is not None:
        from pipeline.io.mcap_layout import stream_columns

        return stream_columns(msgs, t, role, stream_layout)
    try:
        if role == "ring":
            out = np.empty((len(msgs), n_modules), np.float64)
            for i, m in enumerate(msgs):
                c, v = list(m.counts), list(m.valid)
                if len(c) != n_modules:
                    raise DecodeError(
                        f"counts has {len(c)} values, the manifest's ring has {n_modules} modules",
                        int(t[i]),
                    )
                if len(v) != len(c):
                    raise DecodeError(
                        f"valid has {len(v)} values but counts has {len(c)}", int(t[i])
                    )
                out[i] = c
                out[i, ~np.asarray(v, dtype=bool)] = np.nan
            return {"t_ns": t, "counts": out}
        if role == "pose":
            return {
                "t_ns": t,
                "frame_id": np.array([m.header.frame_id for m in msgs], dtype=object),
                "x_m": np.array([m.pose.position.x for m in msgs], np.float64),
                "y_m": np.array([m.pose.position.y for m in msgs], np.float64),
                "z_m": np.array([m.pose.position.z for m in msgs], np.float64),
                "qx": np.array([m.pose.orientation.x for m in msgs], np.float64),
                "qy": np.array([m.pose.orientation.y for m in msgs], np.float64),
                "qz": np.array([m.pose.orientation.z for m in msgs], np.float64),
                "qw": np.array([m.pose.orientation.w for m in msgs], np.float64),
            }
        if role == "plate":
            vals = [m.position_m if hasattr(m, "position_m") else m.data for m in msgs]
            return {"t_ns": t, "position_m": np.array(vals, np.float64)}
        if role == "controller":
            return {
                "t_ns": t,
                "mode": np.array([str(m.mode) for m in msgs], dtype=object),
                "setpoint_y_m": np.array([m.setpoint_y_m for m in msgs], np.float64),
                "command_force_n": np.array([m.command_force_n for m in msgs], np.float64),
            }
        if role == "events":
            vals = [m.label if hasattr(m, "label") else m.data for m in msgs]
            return {"t_ns": t, "label": np.array([str(v) for v in vals], dtype=object)}
    except AttributeError as err:
        hint = LAYOUT_HINT
        raise DecodeError(f"message lacks a field the mapping needs: {err}{hint}") from err
    raise ValueError(f"unknown role {role!r}")
