"""A suggested ``[topics]`` / ``[topics.fields]`` block from the first message of each topic.

Looks at a topic's first message as plain data (JSON object, or a ROS 2 message turned into
one) and finds the fields docs/manifest.md "Message layout and units" asks for:

- ring values: a numeric array (the one whose name says value, pressure, data or counts; never
  one whose name says channel, id or index, nor a run of consecutive integers), integers
  suggesting ADC ``counts``, floats a pressure unit (the one a name such as ``pressure_hpa``
  or ``kpa`` says, else hPa or kPa when every value is an absolute pressure near the surface
  in that unit, else Pa);
- validity flags: a boolean array of the same length;
- the time stamp: ``header.stamp``, a field holding ``{sec, nsec}`` / ``{sec, nanosec}``, an
  integer field named like ``stamp_ns`` / ``t_ns`` (integer nanoseconds), else the log time;
- a pose: a ``position`` struct with ``x, y, z`` beside an ``orientation`` with ``x, y, z, w``;
- topics carrying one pressure each (a scalar field whose name contains ``pressure``): one
  topic per module, grouped into one ring per parent topic (``/ll/bow/p1`` .. ``/ll/bow/p5``).

The block is valid TOML that ``ingest`` accepts unchanged for the log it came from when it
replaces the manifest's ``[topics]`` tables: ring names are unique (the campaign's own names
when ``inspect`` has a campaign, else the shortest distinguishing tail of each topic), every
string is TOML-escaped and only paths :func:`pipeline.io.field_path.parse` accepts are used.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from pipeline.config import DEFAULT_TOPICS, STAMP_WORDS, Campaign

#: the default ring layouts of docs/ingest.md (values, valid, stamp): no mapping needed
_DEFAULT_RINGS: dict[str, set[tuple[str | None, str | None, str]]] = {
    "cdr": {("counts", "valid", "header")},
    "json": {("counts", v, t) for v in (None, "valid") for t in ("timestamp", "log")},
}
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
#: name words of ring values, and of arrays that are not (channel numbers, temperatures, ...)
_VALUE_WORDS = {"value", "pressure", "data", "count", "reading", "raw", "adc", "sample", "p"}
_OTHER_WORDS = {
    "channel", "id", "index", "idx", "seq", "addr", "address", "module", "num", "port",
    "sensor", "temp", "temperature", "variance", "covariance", "std", "sigma", "error",
}  # fmt: skip
#: name words of a unit: the unit they say (checked in this order)
_UNIT_WORDS = (
    ({"hpa", "hectopascal", "hectopascals"}, "hPa"),
    ({"mbar", "millibar", "mb"}, "mbar"),
    ({"kpa", "kilopascal", "kilopascals"}, "kPa"),
    ({"pa", "pascal", "pascals"}, "Pa"),
    ({"count", "adc", "raw", "code", "lsb"}, "counts"),
)
#: ``sensor_msgs/msg/FluidPressure`` states its unit: Pa
_PA_SCHEMAS = ("sensor_msgs/msg/FluidPressure", "sensor_msgs/FluidPressure")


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


def _words(path: str) -> set[str]:
    """Lower-case words of a path: split at non-letters, and also at camel case (``p_hPa``:
    p, hpa, h, pa); plurals also singular."""
    text = path.replace("[]", "")
    out = set()
    for w in re.split(r"[^A-Za-z]+", text + "_" + re.sub(r"([a-z])([A-Z])", r"\1_\2", text)):
        w = w.lower()
        if w:
            out.add(w)
            if len(w) > 3 and w.endswith("s"):
                out.add(w[:-1])
    return out


def _is_stamp(v: Any) -> bool:
    return (
        isinstance(v, Mapping)
        and isinstance(v.get("sec"), int)
        and (isinstance(v.get("nsec"), int) or isinstance(v.get("nanosec"), int))
    )


def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _is_number(x: Any) -> bool:
    return (isinstance(x, int | float) and not isinstance(x, bool)) or x is None


def _walk(obj: Any, prefix: str = "") -> list[tuple[str, Any]]:
    """(path, value) of every field whose name a field path can hold, arrays of structs as
    ``name[].field``."""
    out: list[tuple[str, Any]] = []
    if not isinstance(obj, Mapping):
        return out
    for k, v in obj.items():
        if not _NAME.match(k):
            continue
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
                if len(vals) == len(v) and _NAME.match(kk):
                    out.append((f"{path}[].{kk}", vals))
    return out


@dataclass(frozen=True)
class Suggestion:
    """What one topic looks like (None where not found)."""

    topic: str
    kind: str  # "ring", "module", "pose" or ""
    values: str | None = None
    n_values: int = 0
    unit: str = "counts"
    valid: str | None = None
    stamp: str = "log"
    position: str | None = None
    orientation: str | None = None
    frame_id: str | None = None
    encoding: str = "json"

    @property
    def integers(self) -> bool:
        """True when the values are ADC counts."""
        return self.unit == "counts"


def _stamp_rule(fields: list[tuple[str, Any]]) -> str:
    """``header``, the path of a ``{sec, nsec}`` field or of an integer-ns field, else ``log``."""
    paths = dict(fields)
    if _is_stamp(paths.get("header.stamp")):
        return "header"
    ok = [(p, v) for p, v in fields if "[]" not in p and p not in STAMP_WORDS]
    for p, v in ok:
        if _is_stamp(v):
            return p
    for p, v in ok:
        w = _words(p.rsplit(".", 1)[-1])
        timeish = w & {"stamp", "timestamp", "time", "t"}
        if _is_int(v) and timeish and w & {"ns", "nsec", "nanosec", "nanos", "nanoseconds"}:
            return p
    return "log"


def _unit(path: str, values: Sequence[Any], schema: str) -> str:
    """The unit the field's name says (else its parents' names, then the schema), else counts
    for integers and Pa for floats."""
    parts = path.split(".")
    for words in (_words(parts[-1]), _words(".".join(parts[:-1]))):
        for names, unit in _UNIT_WORDS:
            if words & names:
                return unit
    if schema in _PA_SCHEMAS:
        return "Pa"
    if all(_is_int(x) for x in values if x is not None):
        return "counts"
    return _unit_by_size([float(x) for x in values if x is not None])


#: absolute pressures near the surface (atmosphere plus a tank's depth, 80-140 kPa) in each unit
_ABSOLUTE_RANGES = (
    ((80_000.0, 140_000.0), "Pa"),
    ((800.0, 1_400.0), "hPa"),
    ((80.0, 140.0), "kPa"),
)


def _unit_by_size(values: Sequence[float]) -> str:
    """A float ring's unit from its values when every one is an absolute pressure near the
    surface in hPa or kPa (``readings[].value`` of 1013.2); else Pa (differential readings
    scatter about zero)."""
    for (lo, hi), unit in _ABSOLUTE_RANGES:
        if values and all(lo <= v <= hi for v in values):
            return unit
    return "Pa"


def _value_score(path: str, v: Sequence[Any]) -> tuple[int, int]:
    """How much an array looks like the ring's values (higher is more), then its length."""
    words = _words(path.rsplit(".", 1)[-1])
    score = 2 if words & _VALUE_WORDS else 0
    score -= 3 if words & _OTHER_WORDS else 0
    ints = [x for x in v if _is_int(x)]
    if len(ints) == len(v) and all(b - a == 1 for a, b in zip(ints, ints[1:], strict=False)):
        score -= 3  # 0, 1, 2, ... or 1, 2, 3, ...: module numbers
    return score, len(v)


def suggest_topic(topic: str, msg: Any, schema: str = "", encoding: str = "json") -> Suggestion:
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
                    encoding=encoding,
                )
    arrays = [
        (p, v)
        for p, v in fields
        if isinstance(v, list)
        and len(v) >= 2
        and all(_is_number(x) for x in v)
        and any(x is not None for x in v)
        and not p.startswith("layout")
        and "covariance" not in p
    ]
    if arrays:
        p, v = max(arrays, key=lambda pv: _value_score(*pv))
        flags = [
            q
            for q, w in fields
            if isinstance(w, list)
            and len(w) == len(v)
            and w
            and all(isinstance(x, bool) for x in w)
        ]
        valid = flags[0] if flags else None
        return Suggestion(
            topic, "ring", p, len(v), _unit(p, v, schema), valid, stamp, encoding=encoding
        )
    scalars = [
        (p, v)
        for p, v in fields
        if "pressure" in _words(p) and _is_number(v) and v is not None and "[]" not in p
    ]
    if scalars:
        p, v = scalars[0]
        return Suggestion(
            topic, "module", p, 1, _unit(p, [v], schema), None, stamp, encoding=encoding
        )
    return Suggestion(topic, "", encoding=encoding)


# -- the TOML block -------------------------------------------------------------------------


def _q(text: str) -> str:
    """A TOML basic string (JSON's escapes are TOML's)."""
    return json.dumps(text)


def _key(name: str) -> str:
    """A TOML key: bare when it can be, else quoted."""
    return name if re.fullmatch(r"[A-Za-z0-9_-]+", name) else _q(name)


def _natural(topic: str) -> list[Any]:
    """Sort key putting ``p2`` before ``p10``."""
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", topic)]


def _sanitise(text: str) -> str:
    name = re.sub(r"[^A-Za-z0-9_]", "_", text) or "ring"
    return name if name[0].isalpha() else f"r_{name}"


def _derived_names(topics: Sequence[str]) -> dict[str, str]:
    """Each topic's ring name: the shortest tail of its path that no other topic shares."""
    parts = {t: [p for p in t.strip("/").split("/") if p] or ["ring"] for t in topics}
    out: dict[str, str] = {}
    for t, ps in parts.items():
        for n in range(1, len(ps) + 1):
            name = _sanitise("_".join(ps[-n:]))
            others = {_sanitise("_".join(q[-n:])) for u, q in parts.items() if u != t}
            if name not in others:
                break
        out[t] = name
    taken: set[str] = set()
    for t in topics:  # topics that sanitise alike ("/a-b", "/a_b"): numbered
        base, i = out[t], 2
        while out[t] in taken:
            out[t], i = f"{base}_{i}", i + 1
        taken.add(out[t])
    return out


def _group_modules(modules: Sequence[Suggestion]) -> dict[str, list[Suggestion]]:
    """Module topics grouped by parent topic (``/ll/bow/p1`` -> ``/ll/bow``), natural order."""
    groups: dict[str, list[Suggestion]] = {}
    for m in modules:
        parent = m.topic.rstrip("/").rsplit("/", 1)[0] or "/modules"
        groups.setdefault(parent, []).append(m)
    return {k: sorted(v, key=lambda m: _natural(m.topic)) for k, v in groups.items()}


def _ring_names(
    rings: Sequence[Suggestion],
    groups: Mapping[str, Sequence[Suggestion]],
    campaign: Campaign | None,
) -> dict[str, str]:
    """Name per ring topic and per module group (the campaign's ring names where it has them)."""
    keys = [s.topic for s in rings] + list(groups)
    names = _derived_names(keys)
    if campaign is None:
        return names
    own: dict[str, str] = {}
    free = list(campaign.vehicle.rings)
    for s in rings:
        r = next((r for r in free if not r.fields.module_topics and r.topic == s.topic), None)
        if r is not None:
            own[s.topic] = r.name
            free.remove(r)
    for parent, ms in groups.items():
        topics = {m.topic for m in ms}
        r = next((r for r in free if set(r.fields.module_topics) == topics), None)
        r = r or next((r for r in free if r.n_modules == len(ms)), None)
        if r is not None:
            own[parent] = r.name
            free.remove(r)
    for k in keys:  # a derived name must not take a campaign ring's name
        if k not in own:
            base, i, name = names[k], 2, names[k]
            while name in own.values() or any(r.name == name for r in campaign.vehicle.rings):
                name, i = f"{base}_{i}", i + 1
            own[k] = name
    return own


def _unit_line(s: Suggestion) -> str:
    why = {
        "counts": "integers: ADC codes",
        "Pa": "floats: check the driver's unit",
    }.get(s.unit, "from the field's name or the values' size")
    return f"unit = {_q(s.unit)}  # {why} (counts, Pa, hPa, mbar or kPa)"


def _is_default(s: Suggestion) -> bool:
    rule = (s.values, s.valid, s.stamp)
    return s.unit == "counts" and rule in _DEFAULT_RINGS.get(s.encoding, set())


def format_suggestion(found: Sequence[Suggestion], campaign: Campaign | None = None) -> str:
    """The suggested manifest block (TOML with comments); empty when nothing was found.

    Args:
        found: one classification per topic (:func:`suggest_topic`).
        campaign: the manifest ``inspect`` was given (its ring names and non-ring topics are
            kept), or None.
    """
    rings = [s for s in found if s.kind == "ring"]
    modules = [s for s in found if s.kind == "module"]
    poses = [s for s in found if s.kind == "pose"]
    if not (rings or modules or poses):
        return ""
    groups = _group_modules(modules)
    names = _ring_names(rings, groups, campaign)
    lines = ["# suggested [topics] / [topics.fields] (docs/manifest.md); check names and units"]
    top: list[str] = []
    if campaign is not None:
        pose = next((p for p in poses if p.topic == campaign.topics.pose), None)
        poses = [pose] if pose else poses
    if poses:
        top.append(f"pose = {_q(poses[0].topic)}")
    if campaign is not None:
        for k in ("plate", "controller", "events"):
            v = getattr(campaign.topics, k)
            if v != DEFAULT_TOPICS[k]:
                top.append(f"{k} = {_q(v)}")
    if rings:
        top.append(
            "rings = { "
            + ", ".join(f"{_key(names[s.topic])} = {_q(s.topic)}" for s in rings)
            + " }"
        )
    lines += ["[topics]", *top]
    for s in rings:
        lines += ["", f"# {s.topic}: {s.n_values} values per message"]
        if _is_default(s):
            lines.append("# default layout (counts, valid): no mapping needed")
            continue
        lines += [f"[topics.fields.rings.{_key(names[s.topic])}]", f"values = {_q(str(s.values))}"]
        if s.valid:
            lines.append(f"valid = {_q(s.valid)}")
        lines += [f"stamp = {_q(s.stamp)}", _unit_line(s)]
    for parent, ms in groups.items():
        first = ms[0]
        lines += [
            "",
            f"# {len(ms)} topics under {parent} with one pressure each: one ring, one topic per "
            "module (check the module order against [[vehicle.rings]])",
            f"[topics.fields.rings.{_key(names[parent])}]",
            "module_topics = [" + ", ".join(_q(m.topic) for m in ms) + "]",
            f"values = {_q(str(first.values))}",
            f"stamp = {_q(first.stamp)}",
            _unit_line(first),
        ]
    for p in poses[:1]:
        if p.position == "pose.position" and p.stamp in ("header", "timestamp"):
            continue
        lines += ["", "[topics.fields.pose]", f"position = {_q(str(p.position))}"]
        lines.append(f"orientation = {_q(str(p.orientation))}")
        if p.frame_id:
            lines.append(f"frame_id = {_q(p.frame_id)}")
        lines.append(f"stamp = {_q(p.stamp)}")
    return "\n".join(lines)
