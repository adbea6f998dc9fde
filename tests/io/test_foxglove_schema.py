"""Every JSON schema the project writes is one Foxglove's JSON-schema parser accepts.

The rules (``docs/reports.md``, "Foxglove"), as Foxglove and its open fork apply them to every
``json`` / ``jsonschema`` channel, skipping a channel whose schema breaks one:

- the root is ``"type": "object"``;
- every field has one ``type`` string: ``boolean``, ``string``, ``number``, ``integer``,
  ``object`` or ``array`` (no list of types, no ``null``);
- an array has one item schema, of one of those types other than ``array``;
- ``oneOf`` only for numeric enums (every alternative a numeric ``const``).

The checker below is written from those rules, checked first on schemas that break them (the
replay's and the raw logs' schemas before this was fixed), then applied to the schemas in the
code and to every schema inside files the project writes: the example campaign's raw logs
(JSON; the ROS 2 encoding has no JSON schema) and a replay.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader
from sim_campaigns import ros2_tiny

from pipeline.io.foxglove import FRAME_TRANSFORM, POSE_IN_FRAME
from pipeline.io.mcap_write import JSON_SCHEMAS
from pipeline.stages import export_mcap as em

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "stages"))
from test_trials import TrialSpec, build_campaign  # noqa: E402  (the stages' trial builder)

_SCALARS = {"boolean", "string", "number", "integer"}


def _field_problems(schema: Any, where: str, in_array: bool) -> list[str]:
    if not isinstance(schema, dict):
        return [f"{where}: schema is not an object"]
    if "oneOf" in schema:
        alts = schema["oneOf"]
        ok = isinstance(alts, list) and all(
            isinstance(a, dict)
            and isinstance(a.get("const"), int | float)
            and not isinstance(a.get("const"), bool)
            for a in alts
        )
        return [] if ok else [f"{where}: oneOf alternatives must all be numeric consts"]
    for bad in ("anyOf", "allOf"):
        if bad in schema:
            return [f"{where}: {bad} is not supported"]
    kind = schema.get("type")
    if not isinstance(kind, str):
        return [f"{where}: unsupported type {json.dumps(kind)}"]
    if kind in _SCALARS:
        return []
    if kind == "object":
        return _object_problems(schema, where)
    if kind == "array":
        if in_array:
            return [f"{where}: nested arrays are not supported"]
        items = schema.get("items")
        if not isinstance(items, dict):
            return [f"{where}: an array needs one item schema, has {json.dumps(items)}"]
        return _field_problems(items, f"{where}[]", in_array=True)
    return [f"{where}: unsupported type {json.dumps(kind)}"]


def _object_problems(schema: dict[str, Any], where: str) -> list[str]:
    props = schema.get("properties", {})
    if not isinstance(props, dict):
        return [f"{where}: properties is not an object"]
    out: list[str] = []
    for name, sub in props.items():
        out += _field_problems(sub, f"{where}.{name}" if where else name, in_array=False)
    return out


def foxglove_problems(schema: Any) -> list[str]:
    """Why Foxglove's JSON-schema parser would refuse ``schema`` (empty: it accepts it)."""
    if not isinstance(schema, dict) or schema.get("type") != "object":
        return ["root: the root schema must have type 'object'"]
    return _object_problems(schema, "")


# ---- the checker can fail --------------------------------------------------------------------

_OLD_FORCE = {
    "type": "object",
    "properties": {"fy_n": {"type": ["number", "null"]}},
}
_OLD_PRESSURE = {
    "type": "object",
    "properties": {
        "dp_pa": {"type": "array", "items": {"type": ["number", "boolean", "string", "null"]}}
    },
}
_OLD_RING = {
    "type": "object",
    "properties": {"counts": {"type": "array", "items": {"type": ["integer", "null"]}}},
}


@pytest.mark.parametrize(
    ("schema", "message"),
    [
        (_OLD_FORCE, 'fy_n: unsupported type ["number", "null"]'),
        (_OLD_PRESSURE, "dp_pa[]: unsupported type"),
        (_OLD_RING, 'counts[]: unsupported type ["integer", "null"]'),
        ({"type": "object", "properties": {"x": {"type": "null"}}}, 'x: unsupported type "null"'),
        ({"type": "object", "properties": {"x": {}}}, "x: unsupported type null"),
        ({"type": "array", "items": {"type": "number"}}, "root"),
        (
            {
                "type": "object",
                "properties": {"x": {"type": "array", "items": [{"type": "number"}]}},
            },
            "x: an array needs one item schema",
        ),
        (
            {
                "type": "object",
                "properties": {
                    "x": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}}
                },
            },
            "x[]: nested arrays",
        ),
        (
            {"type": "object", "properties": {"x": {"oneOf": [{"const": "a"}, {"const": "b"}]}}},
            "x: oneOf alternatives must all be numeric consts",
        ),
        (
            {"type": "object", "properties": {"x": {"anyOf": [{"type": "number"}]}}},
            "x: anyOf",
        ),
        (
            {
                "type": "object",
                "properties": {
                    "o": {"type": "object", "properties": {"y": {"type": ["string", "null"]}}}
                },
            },
            "o.y: unsupported type",
        ),
    ],
)
def test_checker_refuses_what_foxglove_refuses(schema: dict[str, Any], message: str) -> None:
    problems = foxglove_problems(schema)
    assert problems and any(message in p for p in problems), problems


def test_checker_accepts_what_foxglove_accepts() -> None:
    ok = {
        "type": "object",
        "properties": {
            "a": {"type": "boolean"},
            "b": {"type": "string", "contentEncoding": "base64"},
            "c": {"type": "integer"},
            "d": {"type": "array", "items": {"type": "object", "properties": {}}},
            "e": {"oneOf": [{"const": 0, "title": "OFF"}, {"const": 1, "title": "ON"}]},
            "f": {"type": "object", "properties": {"g": {"type": "number"}}},
        },
    }
    assert foxglove_problems(ok) == []


# ---- the project's schemas -------------------------------------------------------------------


def _code_schemas() -> dict[str, dict[str, Any]]:
    out = {name: schema for name, schema in JSON_SCHEMAS.values()}
    for s in (
        POSE_IN_FRAME,
        FRAME_TRANSFORM,
        em.RING_PRESSURE,
        em.RING_FORCE,
        em.VEHICLE_FORCE,
        em.PLATE_STATE,
    ):
        out[str(s["title"])] = s
    return out


@pytest.mark.parametrize("name", sorted(_code_schemas()))
def test_schema_in_code_is_foxglove_parsable(name: str) -> None:
    assert foxglove_problems(_code_schemas()[name]) == []


def _file_schemas(path: Path) -> dict[str, tuple[str, dict[str, Any]]]:
    """Topic -> (schema name, parsed JSON schema) of every ``jsonschema`` channel of a file."""
    out: dict[str, tuple[str, dict[str, Any]]] = {}
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    for ch in summary.channels.values():
        sc = summary.schemas[ch.schema_id]
        if sc.encoding == "jsonschema":
            out[ch.topic] = (sc.name, json.loads(sc.data))
    return out


def test_example_campaign_logs_are_foxglove_parsable(
    short_example_raw: Path, tmp_path_factory: pytest.TempPathFactory
) -> None:
    """Every log of the session's short example (JSON: both calibrations and every kind of
    trial); the simulator tests' tiny ROS 2 campaign (a calibration and the LLFF trial with a
    failing module), both built once per test run for the files that read them."""
    logs = sorted(short_example_raw.rglob("*.mcap"))
    assert len(logs) == 9
    seen = set()
    for log in logs:
        for topic, (name, schema) in _file_schemas(log).items():
            assert foxglove_problems(schema) == [], f"{log.name} {topic}"
            seen.add(name)
    assert "lateral_line.RingSample" in seen and "foxglove.PoseInFrame" in seen
    # the ROS 2 encoding carries no JSON schema at all (ros2msg, which Foxglove reads natively)
    ros2 = sorted(ros2_tiny(tmp_path_factory).rglob("*.mcap"))
    assert len(ros2) == 2
    for log in ros2:
        assert _file_schemas(log) == {}


def test_replay_is_foxglove_parsable(tmp_path: Path) -> None:
    sc = build_campaign(tmp_path, [TrialSpec("llff-low-1")])
    p = sc.processed
    out = tmp_path / "r.mcap"
    em.export_mcap(
        p / "ingest" / "llff-low-1",
        p / "dynamic" / "llff-low-1.parquet",
        p / "forces" / "llff-low-1.parquet",
        out,
    )
    schemas = _file_schemas(out)
    assert len(schemas) == 8
    for topic, (_, schema) in schemas.items():
        assert foxglove_problems(schema) == [], topic
