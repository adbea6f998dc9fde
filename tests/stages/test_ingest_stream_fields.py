"""Field mapping of the plate, controller and events streams (``[topics.fields.plate]``,
``.controller``, ``.events``; docs/manifest.md): a log whose messages have other field names
ingests with a mapping, per campaign or per log, and is refused with one line without."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest
from logs import JSON_SCHEMAS, LogSpec, records, write_campaign
from mcap.writer import Writer

from pipeline.config import Campaign, StreamFields, load_campaign
from pipeline.errors import ConfigError, IngestError
from pipeline.stages.ingest import ingest_log

MAPPING = """
[topics.fields.plate]
position = "paddle.x_m"

[topics.fields.controller]
mode = "state.name"
setpoint = "state.target_m"
command = "effort.y_n"

[topics.fields.events]
label = "text"
stamp = "t_ns"
"""


def _lab_fields(key: str, f: dict[str, Any], t_ns: int) -> dict[str, Any]:
    """A lab's own messages: the plate, controller and events under other field names, the
    events stamped by integer nanoseconds of their own (the others by ``timestamp``)."""
    ts = {"timestamp": {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}}
    if key == "plate":
        return {**ts, "paddle": {"x_m": f["position_m"]}}
    if key == "controller":
        return {
            **ts,
            "state": {"name": f["mode"], "target_m": f["setpoint_y_m"]},
            "effort": {"y_n": f["command_force_n"]},
        }
    if key == "events":
        return {"t_ns": t_ns - 5_000_000, "text": f["label"]}  # 5 ms before the log time
    if key == "pose":
        p, q = f["pos"], f["q"]
        return {
            **ts,
            "frame_id": "mocap",
            "pose": {
                "position": dict(zip("xyz", p, strict=True)),
                "orientation": dict(zip("xyzw", q, strict=True)),
            },
        }
    return {**ts, "counts": f["counts"]}


def _write(path: Path, c: Campaign, spec: LogSpec) -> list[tuple[int, str, dict[str, Any]]]:
    recs = records(spec, c)
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="llpipe-tests")
        chans: dict[str, int] = {}
        for t_ns, key, f in recs:
            if key not in chans:
                role = key if key in JSON_SCHEMAS else "ring"
                sid = w.register_schema(
                    name=JSON_SCHEMAS[role], encoding="jsonschema", data=b'{"type": "object"}'
                )
                topics = c.topics
                topic = getattr(topics, key) if role != "ring" else c.vehicle.ring(key).topic
                chans[key] = w.register_channel(topic=topic, message_encoding="json", schema_id=sid)
            data = json.dumps(_lab_fields(key, f, t_ns)).encode()
            w.add_message(chans[key], log_time=t_ns, data=data, publish_time=t_ns)
        w.finish()
    return recs


LAB_LOG = LogSpec(duration_s=2.0, events=[(0.5, "quiet_start"), (1.2, "disturbance_start")])


def _campaign(tmp_path: Path, extra: str) -> Campaign:
    write_campaign(tmp_path)
    path = tmp_path / "campaign.toml"
    path.write_text(path.read_text() + extra)
    return load_campaign(path, check_logs=False)


def test_a_log_with_its_own_stream_fields_ingests_by_the_mapping(tmp_path: Path) -> None:
    c = _campaign(tmp_path, MAPPING)
    assert c.topics.plate_fields == StreamFields((("position_m", "paddle.x_m"),))
    assert c.topics.events_fields.stamp == "t_ns"
    recs = _write(tmp_path / "a.mcap", c, LAB_LOG)
    ingest_log(tmp_path / "a.mcap", c, tmp_path / "out")
    plate = pq.read_table(tmp_path / "out" / "plate.parquet").to_pandas()
    want = [(t, f["position_m"]) for t, k, f in recs if k == "plate"]
    assert plate["t_ns"].tolist() == [t for t, _ in want]
    np.testing.assert_array_equal(plate["position_m"].to_numpy(), [v for _, v in want])
    ctl = pq.read_table(tmp_path / "out" / "controller.parquet").to_pandas()
    want_c = [f for _, k, f in recs if k == "controller"]
    assert ctl["mode"].tolist() == [f["mode"] for f in want_c]
    np.testing.assert_array_equal(ctl["setpoint_y_m"], [f["setpoint_y_m"] for f in want_c])
    np.testing.assert_array_equal(ctl["command_force_n"], [f["command_force_n"] for f in want_c])
    ev = pq.read_table(tmp_path / "out" / "events.parquet").to_pandas()
    want_e = [(t - 5_000_000, f["label"]) for t, k, f in recs if k == "events"]
    assert list(zip(ev["t_ns"], ev["label"], strict=True)) == want_e


def test_without_the_mapping_the_log_is_refused_in_one_line(tmp_path: Path) -> None:
    c = _campaign(tmp_path, "")
    _write(tmp_path / "a.mcap", c, LAB_LOG)
    with pytest.raises(IngestError) as err:
        ingest_log(tmp_path / "a.mcap", c, tmp_path / "out")
    msg = str(err.value)
    assert "\n" not in msg
    assert "a.mcap: topic /wave_generator/plate" in msg or "topic /controller/state" in msg
    assert " at t = " in msg


def test_a_mapping_that_misses_the_messages_names_key_path_and_time(tmp_path: Path) -> None:
    c = _campaign(tmp_path, MAPPING.replace('"paddle.x_m"', '"paddle.y_m"'))
    _write(tmp_path / "a.mcap", c, LAB_LOG)
    with pytest.raises(IngestError) as err:
        ingest_log(tmp_path / "a.mcap", c, tmp_path / "out")
    msg = str(err.value)
    assert "\n" not in msg
    assert "topic /wave_generator/plate: plate.position = 'paddle.y_m': field 'y_m' missing" in msg
    assert " at t = " in msg


def test_a_trial_log_maps_its_own_plate(tmp_path: Path) -> None:
    """The campaign's plate is the default layout; one trial's log has the lab's."""
    own = MAPPING.replace("[topics.fields.", "[trial.topics.fields.")
    extra = (
        '\n[[calibration]]\nname = "cal"\nlog = "cal.mcap"\n'
        '\n[[trial]]\nname = "t"\nlog = "a.mcap"\ncalibration = "cal"\n' + own
    )
    c = _campaign(tmp_path, extra)
    assert c.topics.plate_fields.is_default
    log = c.for_log(tmp_path / "a.mcap")
    assert log.topics.controller_fields.paths[0] == ("mode", "state.name")
    recs = _write(tmp_path / "a.mcap", log, LAB_LOG)
    ingest_log(tmp_path / "a.mcap", log, tmp_path / "out")
    plate = pq.read_table(tmp_path / "out" / "plate.parquet").to_pandas()
    assert len(plate) == sum(k == "plate" for _, k, _ in recs)


@pytest.mark.parametrize(
    ("table", "message"),
    [
        (
            '[topics.fields.plate]\npostion = "x"\n',
            "topics.fields.plate.postion: unknown key; did you mean 'position'?",
        ),
        (
            '[topics.fields.controller]\nmode = "state..name"\n',
            "topics.fields.controller.mode: 'state..name' is not a field path",
        ),
        (
            '[topics.fields.events]\nlabel = "text"\nstamp = "when it happened"\n',
            "topics.fields.events.stamp: expected 'auto', 'header', 'log' or a field path",
        ),
        ('[topics.fields]\nplate = "x"\n', "topics.fields.plate: expected a table"),
        ("[topics.fields.plate]\nposition = 3\n", "topics.fields.plate.position"),
        (
            '[topics.fields.wave]\nposition = "x"\n',
            "topics.fields.wave: unknown key",
        ),
    ],
)
def test_each_mistake_is_one_line_naming_the_key(tmp_path: Path, table: str, message: str) -> None:
    with pytest.raises(ConfigError) as err:
        _campaign(tmp_path, "\n" + table)
    assert message in str(err.value) and "\n" not in str(err.value), str(err.value)


def test_a_ros2_log_reads_its_streams_by_the_same_mapping(tmp_path: Path) -> None:
    """ROS 2 messages (a Float64 plate without a header, a controller and an event type with
    one) read by field paths: the same columns as by the default layout."""
    from logs import write_ros2_log

    base = _campaign(tmp_path, "")
    write_ros2_log(tmp_path / "a.mcap", base, LAB_LOG)
    ingest_log(tmp_path / "a.mcap", base, tmp_path / "default")
    mapped = (
        '\n[topics.fields.plate]\nposition = "data"\nstamp = "log"\n'
        '\n[topics.fields.controller]\nmode = "mode"\ncommand = "command_force_n"\n'
        'stamp = "header.stamp"\n'
        '\n[topics.fields.events]\nlabel = "label"\nstamp = "header"\n'
    )
    c = _campaign(tmp_path, mapped)
    ingest_log(tmp_path / "a.mcap", c, tmp_path / "mapped")
    for table in ("plate", "controller", "events"):
        want = pq.read_table(tmp_path / "default" / f"{table}.parquet").to_pandas()
        got = pq.read_table(tmp_path / "mapped" / f"{table}.parquet").to_pandas()
        assert len(got) > 0 and got.equals(want), table
    bad = _campaign(tmp_path, mapped.replace('command = "command_force_n"', 'command = "effort"'))
    with pytest.raises(IngestError, match="controller.command = 'effort': field 'effort' missing"):
        ingest_log(tmp_path / "a.mcap", bad, tmp_path / "bad")
