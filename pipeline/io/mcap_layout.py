"""Decoding by a configured message layout (``[topics.fields]``, docs/manifest.md).

Works on messages already parsed (JSON objects or ``mcap_ros2`` messages): the sample time from
the configured stamp rule, a ring's values and validity flags from their field paths, the
pose's position, orientation and frame from theirs, and the plate's, controller's and events'
values from theirs. The default layouts of docs/ingest.md stay
in :mod:`pipeline.io.mcap_decode` (fast paths); this module is used only for a configured one.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from pipeline.config import STREAM_FIELD_KEYS, PoseFields, RingFields, StreamFields
from pipeline.io import field_path
from pipeline.io.mcap_decode import DecodeError

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


def _stamp_value(v: Any) -> int:
    """Nanoseconds of a stamp value: ``{sec, nsec | nanosec}`` (dict or message) or an integer
    [ns]; TypeError otherwise."""
    if isinstance(v, bool):
        raise TypeError
    if isinstance(v, int):
        return int(v)
    get: Callable[[str], Any]
    if isinstance(v, dict):
        get = v.get
    else:

        def get(k: str) -> Any:
            return getattr(v, k, None)

    sec = get("sec")
    nsec = get("nanosec")
    if nsec is None:
        nsec = get("nsec")
    if isinstance(sec, bool) or not isinstance(sec, int) or not isinstance(nsec, int):
        raise TypeError
    return int(sec) * 1_000_000_000 + int(nsec)


_HEADER = field_path.parse("header.stamp")


def stamps(
    objs: Sequence[Any],
    log_times: Sequence[int],
    rule: str,
    auto: Callable[[], IntArray],
) -> IntArray:
    """Sample times [ns] by a stamp rule: ``auto`` (the encoding's default, ``auto()``),
    ``log`` (MCAP log time), ``header`` (``header.stamp``) or a field path.

    Raises:
        DecodeError: the stamp field is missing or not a stamp (with the message's log time).
    """
    if rule == "auto":
        return auto()
    if rule == "log":
        return np.asarray(log_times, dtype=np.int64)
    path = _HEADER if rule == "header" else field_path.parse(rule)
    out = np.empty(len(objs), np.int64)
    for i, (o, lt) in enumerate(zip(objs, log_times, strict=True)):
        try:
            out[i] = _stamp_value(field_path.get(o, path))
        except field_path.FieldPathError as err:
            raise DecodeError(f"stamp {path.text!r}: {err}", int(lt)) from err
        except (TypeError, OverflowError) as err:
            raise DecodeError(
                f"stamp {path.text!r} is not {{sec, nsec}} or integer nanoseconds", int(lt)
            ) from err
    return out


def _row(v: Any, n: int, what: str, t: int) -> list[Any]:
    if n == 0:  # one value per message (module_topics)
        v = [v]
    elif isinstance(v, str | bytes | dict) or not hasattr(v, "__len__"):
        raise DecodeError(f"{what!r} is not an array", t)
    row = list(v)
    if n and len(row) != n:
        raise DecodeError(f"{what!r} has {len(row)} values, the manifest's ring has {n} modules", t)
    return row


def ring_values(objs: Sequence[Any], t: IntArray, fields: RingFields, n_modules: int) -> FloatArray:
    """(n, K) values of ring messages by ``fields`` (NaN where null, non-finite or flagged
    invalid); with ``n_modules = 0`` each message holds one module's value: shape (n, 1).

    Raises:
        DecodeError: a path is missing, a row has the wrong length, a value is not a number.
    """
    assert fields.values is not None
    vp = field_path.parse(fields.values)
    fp = field_path.parse(fields.valid) if fields.valid is not None else None
    width = n_modules or 1
    out = np.empty((len(objs), width), np.float64)
    for i, o in enumerate(objs):
        ti = int(t[i])
        try:
            row = _row(field_path.get(o, vp), n_modules, fields.values, ti)
        except field_path.FieldPathError as err:
            raise DecodeError(f"{fields.values!r}: {err}", ti) from err
        try:
            out[i] = [np.nan if x is None else x for x in row]
        except (TypeError, ValueError) as err:
            raise DecodeError(f"{fields.values!r} holds a value that is not a number", ti) from err
        if fp is None:
            continue
        try:
            flags = _row(field_path.get(o, fp), n_modules, str(fields.valid), ti)
        except field_path.FieldPathError as err:
            raise DecodeError(f"{fields.valid!r}: {err}", ti) from err
        if not all(isinstance(x, bool | np.bool_) for x in flags):
            raise DecodeError(f"{fields.valid!r} must hold booleans", ti)
        out[i, ~np.asarray(flags, dtype=bool)] = np.nan
    return out


_POSE_DEFAULT = {"position": "pose.position", "orientation": "pose.orientation"}


def pose_columns(
    objs: Sequence[Any], t: IntArray, fields: PoseFields, frame_default: str
) -> dict[str, Any]:
    """Pose columns (``frame_id``, ``x_m`` .. ``qw``) by ``fields``; unset paths take the
    default layout (``frame_default`` is the encoding's frame path).

    Raises:
        DecodeError: a path is missing or a component is not a number.
    """
    pos = field_path.parse(fields.position or _POSE_DEFAULT["position"])
    ori = field_path.parse(fields.orientation or _POSE_DEFAULT["orientation"])
    frame = field_path.parse(fields.frame_id or frame_default)
    vals = np.empty((len(objs), 7), np.float64)
    frames = []
    for i, o in enumerate(objs):
        ti = int(t[i])
        try:
            p = field_path.get(o, pos)
            q = field_path.get(o, ori)
            comps = [field_path.get(p, field_path.parse(a)) for a in "xyz"]
            comps += [field_path.get(q, field_path.parse(a)) for a in "xyzw"]
        except field_path.FieldPathError as err:
            raise DecodeError(f"pose: {err}", ti) from err
        try:
            vals[i] = [np.nan if c is None else c for c in comps]
        except (TypeError, ValueError) as err:
            raise DecodeError("pose: a position or orientation value is not a number", ti) from err
        try:
            f = field_path.get(o, frame)
        except field_path.FieldPathError:
            f = ""
        frames.append(str(f))
    cols: dict[str, Any] = {"t_ns": t, "frame_id": np.array(frames, dtype=object)}
    for j, c in enumerate(["x_m", "y_m", "z_m", "qx", "qy", "qz", "qw"]):
        cols[c] = vals[:, j].copy()
    return cols


#: the default layout's field of a column where the messages' type has it under another name
#: (docs/ingest.md: ``std_msgs/msg/Float64`` plate, ``std_msgs/msg/String`` events)
_STREAM_FALLBACK = {"position_m": "data", "label": "data"}


def stream_columns(
    objs: Sequence[Any], t: IntArray, role: str, fields: StreamFields
) -> dict[str, Any]:
    """The columns of ``plate``, ``controller`` or ``events`` messages by ``fields``
    (``position_m``; ``mode``, ``setpoint_y_m``, ``command_force_n``; ``label``): a column
    whose path is not given is read from the default layout's field (docs/ingest.md).

    Raises:
        DecodeError: a path is missing in a message, or a value is not a number (not a string
            for ``mode`` and ``label``), naming the manifest key and the path.
    """
    given = dict(fields.paths)
    cols: dict[str, Any] = {"t_ns": t}
    for key, (col, numeric) in STREAM_FIELD_KEYS[role].items():
        text = given.get(col, col)
        path = field_path.parse(text)
        fallback = _STREAM_FALLBACK.get(col) if col not in given else None
        what = f"{role}.{key} = {text!r}" if col in given else f"{role} field {text!r}"
        vals: list[Any] = []
        for i, o in enumerate(objs):
            try:
                v = field_path.get(o, path)
            except field_path.FieldPathError as err:
                if fallback is None:
                    raise DecodeError(f"{what}: {err}", int(t[i])) from err
                try:
                    v = field_path.get(o, field_path.parse(fallback))
                except field_path.FieldPathError:
                    raise DecodeError(f"{what}: {err}", int(t[i])) from err
            vals.append(v)
        if numeric:
            bad = next((i for i, v in enumerate(vals) if not _is_number(v)), None)
            if bad is not None:
                raise DecodeError(f"{what} is not a number", int(t[bad]))
            cols[col] = np.array([np.nan if v is None else v for v in vals], np.float64)
        else:
            bad = next((i for i, v in enumerate(vals) if not isinstance(v, str)), None)
            if bad is not None:
                raise DecodeError(f"{what} is not a string", int(t[bad]))
            cols[col] = np.array(vals, dtype=object)
    return cols


def _is_number(v: Any) -> bool:
    """A number or null (JSON null is NaN), never a boolean."""
    if v is None:
        return True
    if isinstance(v, bool | np.bool_):
        return False
    return isinstance(v, int | float | np.integer | np.floating)
