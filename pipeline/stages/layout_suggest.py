"""A suggested ``[topics.fields]`` block from the first message of each topic (``inspect``).

Looks at a topic's first message as plain data (JSON object, or a ROS 2 message turned into
one) and finds the fields docs/manifest.md "Message layout and units" asks for: a numeric array
(ring values; integers suggest ADC ``counts``, floats a pressure unit to confirm), a boolean
array of the same length (validity flags), the time stamp (``header.stamp``, a field holding
``{sec, nsec}`` / ``{sec, nanosec}``, else the log time), a pose (a ``position`` struct with
``x, y, z`` beside an ``orientation`` with ``x, y, z, w``), and topics carrying one pressure
each (a scalar field whose name contains ``pressure``: one topic per module). The output is a
starting point in TOML with comments; a person confirms the ring names and the units.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

#: the layout of docs/ingest.md: such a ring needs no mapping
_DEFAULT_RING = ("counts", "valid")


def plain(msg: Any, depth: int = 0) -> Any:
    """A decoded message as dicts, lists and scalars (ROS 2 messages have ``__slots__``)."""
    if depth > 32:
        return None
    if isinstance(msg, dict):
        return {str(k): plain(v, depth + 1) for k, v in msg.items()}
    slots = getattr(type(msg), "__slots__", None)
    if slots and not isinstance(msg, str | bytes):
        return {k: plain(getattr(msg, k, None), depth + 1) for k in slots}
    if isinstance(msg, str | bytes | bool | int | float) or msg is None:
        return msg
    if isinstance(msg, Sequence) or hasattr(msg, "tolist"):
        seq = msg.tolist() if hasattr(msg, "tolist") else list(msg)
        return [plain(x, depth + 1) for x in seq]
    return None


def _is_stamp(v: Any) -> bool:
    return (
        isinstance(v, Mapping)
        and isinstance(v.get("sec"), int)
        and (isinstance(v.get("nsec"), int) or isinstance(v.get("nanosec"), int))
    )


def _is_number(x: Any) -> bool:
    return (isinstance(x, int | float) and not isinstance(x, bool)) or x is None


def _walk(obj: Any, prefix: str = "") -> list[tuple[str, Any]]:
    """(path, value) of every field, arrays of structs as ``name[].field``."""
    out: list[tuple[str, Any]] = []
    if not isinstance(obj, Mapping):
        return out
    for k, v in obj.items():
        path = f"{prefix}{k}"
        out.append((path, v))
        if isinstance(v, Mapping):
            out += _walk(v, path + ".")
        elif isinstance(v, list) and v and all(isinstance(x, Mapping) for x in v):
            fields: dict[str, list[Any]] = {}
            for x in v:
                for kk, vv in x.items():
                    fields.setdefault(kk, []).append(vv)
            for kk, vals in fields.items():
                if len(vals) == len(v):
                    out.append((f"{path}[].{kk}", vals))
    return out


@dataclass(frozen=True)
class Suggestion:
    """What one topic looks like (None where not found)."""

    topic: str
    kind: str  # "ring", "module", "pose" or ""
    values: str | None = None
    n_values: int = 0
    integers: bool = False
    valid: str | None = None
    stamp: str = "log"
    position: str | None = None
    orientation: str | None = None
    frame_id: str | None = None


def _stamp_rule(fields: list[tuple[str, Any]]) -> str:
    paths = dict(fields)
    if _is_stamp(paths.get("header.stamp")):
        return "header"
    for p, v in fields:
        if _is_stamp(v) and "[]" not in p:
            return p
    return "log"


def suggest_topic(topic: str, msg: Any) -> Suggestion:
    """Classify one topic by its first message (plain data, :func:`plain`)."""
    fields = _walk(msg)
    stamp = _stamp_rule(fields)
    paths = dict(fields)
    for p, v in fields:
        if p.endswith("position") and isinstance(v, Mapping) and set("xyz") <= set(v):
            base = p[: -len("position")]
            q = paths.get(base + "orientation")
            if isinstance(q, Mapping) and set("xyzw") <= set(q):
                frame = "header.frame_id" if "header.frame_id" in paths else None
                frame = frame or ("frame_id" if "frame_id" in paths else None)
                return Suggestion(
                    topic,
                    "pose",
                    stamp=stamp,
                    position=p,
                    orientation=base + "orientation",
                    frame_id=frame,
                )
    arrays = [
        (p, v)
        for p, v in fields
        if isinstance(v, list)
        and len(v) >= 2
        and all(_is_number(x) for x in v)
        and not p.startswith("layout")
        and "covariance" not in p
    ]
    if arrays:
        p, v = max(arrays, key=lambda pv: len(pv[1]))
        flags = [
            q
            for q, w in fields
            if isinstance(w, list)
            and len(w) == len(v)
            and w
            and all(isinstance(x, bool) for x in w)
        ]
        ints = all(isinstance(x, int) for x in v if x is not None)
        return Suggestion(topic, "ring", p, len(v), ints, flags[0] if flags else None, stamp)
    for p, v in fields:
        if "pressure" in p.lower() and _is_number(v) and v is not None and "[]" not in p:
            return Suggestion(topic, "module", p, 1, isinstance(v, int), None, stamp)
    return Suggestion(topic, "")


def _ring_name(topic: str) -> str:
    name = re.sub(r"[^A-Za-z0-9_]", "_", topic.strip("/").split("/")[-1]) or "ring"
    return name if name[0].isalpha() else f"r_{name}"


def _unit_line(s: Suggestion) -> str:
    if s.integers:
        return 'unit = "counts"      # integers: ADC codes (else Pa, hPa, mbar or kPa)'
    return 'unit = "Pa"          # floats: check the driver\'s unit (Pa, hPa, mbar, kPa)'


def format_suggestion(found: Sequence[Suggestion]) -> str:
    """The suggested manifest block (TOML with comments); empty when nothing was found."""
    rings = [s for s in found if s.kind == "ring"]
    modules = [s for s in found if s.kind == "module"]
    poses = [s for s in found if s.kind == "pose"]
    if not (rings or modules or poses):
        return ""
    lines = ["# suggested [topics] / [topics.fields] (docs/manifest.md); check names and units"]
    top: list[str] = []
    if poses:
        top.append(f'pose = "{poses[0].topic}"')
    names = {s.topic: _ring_name(s.topic) for s in rings}
    if rings:
        top.append("rings = { " + ", ".join(f'{n} = "{t}"' for t, n in names.items()) + " }")
    lines += ["[topics]", *top]
    for s in rings:
        lines += [
            "",
            f"# {s.topic}: {s.n_values} values per message",
        ]
        if (s.values, s.valid) == _DEFAULT_RING and s.stamp in ("header", "timestamp"):
            lines.append("# default layout (counts, valid): no mapping needed")
            continue
        lines += [f"[topics.fields.rings.{names[s.topic]}]", f'values = "{s.values}"']
        if s.valid:
            lines.append(f'valid = "{s.valid}"')
        lines += [f'stamp = "{s.stamp}"', _unit_line(s)]
    if modules:
        first = modules[0]
        lines += [
            "",
            f"# {len(modules)} topics with one pressure each: one ring, one topic per module",
            "# (put them in module order and name the ring as in [[vehicle.rings]])",
            "[topics.fields.rings.RING]",
            "module_topics = [" + ", ".join(f'"{m.topic}"' for m in modules) + "]",
            f'values = "{first.values}"',
            f'stamp = "{first.stamp}"',
            _unit_line(first),
        ]
    for p in poses[:1]:
        if p.position == "pose.position" and p.stamp in ("header", "timestamp"):
            continue
        lines += ["", "[topics.fields.pose]", f'position = "{p.position}"']
        lines.append(f'orientation = "{p.orientation}"')
        if p.frame_id:
            lines.append(f'frame_id = "{p.frame_id}"')
        lines.append(f'stamp = "{p.stamp}"')
    return "\n".join(lines)
