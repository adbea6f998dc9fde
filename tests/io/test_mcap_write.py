"""The MCAP writer: JSON and ROS 2 round trips, time order, determinism, CRCs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from pipeline.io.mcap_write import JSON_SCHEMAS, Stream, write_log

T0 = 1_700_000_000_000_000_000


def _streams() -> list[Stream]:
    rng = np.random.default_rng(0)
    t_ring = T0 + np.arange(7, dtype=np.int64) * 5_000_000
    counts = rng.integers(200, 3800, (7, 3)).astype(float)
    counts[2, 1] = np.nan
    t_pose = T0 + 1_000_000 + np.arange(4, dtype=np.int64) * 8_333_333
    q = rng.normal(size=(4, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return [
        Stream("/lateral_line/ring1", "ring", t_ring, {"counts": counts}),
        Stream(
            "/mocap/pose",
            "pose",
            t_pose,
            {"position": rng.normal(size=(4, 3)), "orientation": q, "frame_id": "mocap"},
        ),
        Stream("/wave_generator/plate", "plate", t_pose + 3, {"position_m": rng.normal(size=4)}),
        Stream(
            "/controller/state",
            "controller",
            t_ring[:3] + 7,
            {
                "mode": ["llff"] * 3,
                "setpoint_y_m": np.full(3, 1.5),
                "command_force_n": np.array([0.0, -1.25, 3.5]),
            },
        ),
        Stream("/events", "events", t_ring[:1], {"label": ["quiet_start"]}),
    ]


def _read(path: Path, decode_ros2: bool = False) -> list[tuple[str, int, object]]:
    out: list[tuple[str, int, object]] = []
    with open(path, "rb") as f:
        factories = [DecoderFactory()] if decode_ros2 else []
        reader = make_reader(f, validate_crcs=True, decoder_factories=factories)
        if decode_ros2:
            for _, channel, message, decoded in reader.iter_decoded_messages():
                out.append((channel.topic, message.log_time, decoded))
        else:
            for schema, channel, message in reader.iter_messages():
                assert schema is not None and channel.message_encoding == "json"
                assert schema.encoding == "jsonschema"
                out.append((channel.topic, message.log_time, json.loads(message.data)))
    return out


def test_json_round_trip_in_time_order(tmp_path: Path) -> None:
    streams = _streams()
    path = tmp_path / "a.mcap"
    counts = write_log(path, streams)
    assert counts == {s.topic: len(s.t_ns) for s in streams}
    msgs = _read(path)
    times = [t for _, t, _ in msgs]
    assert times == sorted(times)
    assert len(msgs) == sum(len(s.t_ns) for s in streams)
    ring = [m for topic, _, m in msgs if topic == "/lateral_line/ring1"]
    assert isinstance(ring[2], dict)
    assert ring[2]["counts"][1] == 0 and ring[2]["valid"][1] is False  # type: ignore[index]
    got = np.array(
        [
            [c if ok else np.nan for c, ok in zip(m["counts"], m["valid"], strict=True)]  # type: ignore[index]
            for m in ring
        ]
    )
    np.testing.assert_array_equal(got, streams[0].columns["counts"])
    for topic, log_time, m in msgs:
        assert isinstance(m, dict)
        stamp = m["timestamp"]
        assert stamp["sec"] * 1_000_000_000 + stamp["nsec"] == log_time, topic
    pose = [m for topic, _, m in msgs if topic == "/mocap/pose"]
    q = np.array([[m["pose"]["orientation"][k] for k in "xyzw"] for m in pose])  # type: ignore[index]
    np.testing.assert_array_equal(q, streams[1].columns["orientation"])


def test_json_messages_carry_every_required_schema_field(tmp_path: Path) -> None:
    streams = _streams()
    path = tmp_path / "a.mcap"
    write_log(path, streams)
    role = {s.topic: s.role for s in streams}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            name, js = JSON_SCHEMAS[role[channel.topic]]
            assert schema is not None and schema.name == name
            assert json.loads(schema.data) == js
            data = json.loads(message.data)
            assert set(js["required"]) <= set(data)


def test_ros2_round_trip_decodes_with_mcap_ros2(tmp_path: Path) -> None:
    streams = _streams()
    path = tmp_path / "r.mcap"
    write_log(path, streams, encoding="ros2")
    msgs = _read(path, decode_ros2=True)
    ring = [m for topic, _, m in msgs if topic == "/lateral_line/ring1"]
    assert len(ring) == 7
    r2 = ring[2]
    assert list(r2.valid) == [True, False, True]  # type: ignore[attr-defined]
    assert r2.counts[0] == int(streams[0].columns["counts"][2, 0])  # type: ignore[attr-defined]
    stamp = r2.header.stamp  # type: ignore[attr-defined]
    assert stamp.sec * 1_000_000_000 + stamp.nanosec == int(streams[0].t_ns[2])
    pose = [m for topic, _, m in msgs if topic == "/mocap/pose"]
    assert pose[1].pose.orientation.w == streams[1].columns["orientation"][1, 3]  # type: ignore[attr-defined]
    plate = [(t, m) for topic, t, m in msgs if topic == "/wave_generator/plate"]
    assert plate[0][0] == int(streams[2].t_ns[0])  # log_time is the sample time
    assert plate[0][1].data == streams[2].columns["position_m"][0]  # type: ignore[attr-defined]
    ctrl = [m for topic, _, m in msgs if topic == "/controller/state"]
    assert ctrl[1].mode == "llff" and ctrl[1].command_force_n == -1.25  # type: ignore[attr-defined]
    ev = [m for topic, _, m in msgs if topic == "/events"]
    assert ev[0].label == "quiet_start"  # type: ignore[attr-defined]


@pytest.mark.parametrize("encoding", ["json", "ros2"])
def test_same_streams_same_bytes(tmp_path: Path, encoding: str) -> None:
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    write_log(a, _streams(), encoding=encoding)
    write_log(b, _streams(), encoding=encoding)
    assert a.read_bytes() == b.read_bytes()


def test_unknown_role_and_encoding_are_refused(tmp_path: Path) -> None:
    bad = Stream("/x", "sonar", np.zeros(1, dtype=np.int64), {})
    with pytest.raises(ValueError, match="sonar"):
        write_log(tmp_path / "x.mcap", [bad])
    with pytest.raises(ValueError, match="encoding"):
        write_log(tmp_path / "x.mcap", _streams(), encoding="protobuf")
    assert not (tmp_path / "x.mcap").exists()


def test_data_section_reads_without_the_summary(tmp_path: Path) -> None:
    """A streaming reader (no seeking, no indexes) sees the same messages, CRCs checked."""
    from mcap.records import Chunk, Footer, Message
    from mcap.stream_reader import StreamReader

    streams = _streams()
    path = tmp_path / "a.mcap"
    write_log(path, streams)
    with open(path, "rb") as f:
        records = list(
            StreamReader(f, skip_magic=False, emit_chunks=False, validate_crcs=True).records
        )
    messages = [r for r in records if isinstance(r, Message)]
    assert len(messages) == sum(len(s.t_ns) for s in streams)
    assert [m.log_time for m in messages] == sorted(m.log_time for m in messages)
    assert isinstance(records[-1], Footer)
    with open(path, "rb") as f:
        chunks = [
            r
            for r in StreamReader(f, emit_chunks=True, validate_crcs=True).records
            if isinstance(r, Chunk)
        ]
    assert chunks and all(c.compression == "zstd" for c in chunks)
    with open(path, "rb") as f:
        summary = make_reader(f, validate_crcs=True).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == len(messages)
    assert {
        summary.channels[k].topic: v for k, v in summary.statistics.channel_message_counts.items()
    } == {s.topic: len(s.t_ns) for s in streams}


def test_many_messages_span_several_chunks(tmp_path: Path) -> None:
    n = 40_000
    t = T0 + np.arange(n, dtype=np.int64) * 5_000_000
    counts = np.tile(np.arange(6, dtype=float) + 2000, (n, 1))
    path = tmp_path / "big.mcap"
    write_log(path, [Stream("/lateral_line/ring1", "ring", t, {"counts": counts})])
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and len(summary.chunk_indexes) > 1
        got = [m.log_time for _, _, m in reader.iter_messages()]
    assert got == t.tolist()
