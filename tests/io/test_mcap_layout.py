"""Decoding by a configured message layout (pipeline/io/mcap_layout.py via mcap_decode)."""

import json
from pathlib import Path

import numpy as np
import pytest

from pipeline.config import PoseFields, RingFields
from pipeline.io.mcap_decode import DecodeError, decode_json, decode_ros2
from pipeline.io.mcap_write import ROS2_SCHEMAS, Stream, _ros2_encoder, write_log

LT = [1_000, 2_000]


def _json(objs: list[dict]) -> list[bytes]:  # type: ignore[type-arg]
    return [json.dumps(o).encode() for o in objs]


def test_readings_array_with_flags_and_own_stamp() -> None:
    msgs = [
        {
            "t": {"sec": 5, "nsec": 7},
            "readings": [{"value": 1.5, "ok": True}, {"value": 2.0, "ok": False}],
        },
        {"t": 6_000_000_000, "readings": [{"value": None, "ok": True}, {"value": 4.0, "ok": True}]},
    ]
    f = RingFields(values="readings[].value", valid="readings[].ok", stamp="t", unit="mbar")
    cols = decode_json("ring", _json(msgs), LT, 2, f)
    assert cols["t_ns"].tolist() == [5_000_000_007, 6_000_000_000]
    c = cols["counts"]
    assert c[0, 0] == 1.5 and np.isnan(c[0, 1]) and np.isnan(c[1, 0]) and c[1, 1] == 4.0


@pytest.mark.parametrize(
    ("msg", "fields", "what"),
    [
        (
            {"data": [1.0]},
            RingFields(values="data"),
            "'data' has 1 values, the manifest's ring has 2",
        ),
        ({"dat": [1.0, 2.0]}, RingFields(values="data"), "'data': field 'data' missing"),
        ({"data": [1.0, "x"]}, RingFields(values="data"), "holds a value that is not a number"),
        ({"data": 3.0}, RingFields(values="data"), "'data' is not an array"),
        (
            {"data": [1, 2], "ok": [1, 0]},
            RingFields(values="data", valid="ok"),
            "must hold booleans",
        ),
        ({"data": [1, 2]}, RingFields(values="data", stamp="t"), "stamp 't': field 't' missing"),
        ({"data": [1, 2], "t": 1.5}, RingFields(values="data", stamp="t"), "stamp 't' is not"),
    ],
)
def test_layout_mistakes_name_the_field_and_time(msg: dict, fields: RingFields, what: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(DecodeError) as err:
        decode_json("ring", _json([msg]), [LT[0]], 2, fields)
    assert what in err.value.what and err.value.t_ns == LT[0]


def test_float32_multiarray_in_cdr_with_log_time() -> None:
    name, text = ROS2_SCHEMAS["ring_f32"]
    enc = _ros2_encoder(name, text)
    from mcap_ros2._dynamic import generate_dynamic

    dec = generate_dynamic(name, text)[name]
    payloads = [
        enc({"layout": {"dim": [], "data_offset": 0}, "data": [1.25, float("nan"), -3.5]}),
        enc({"layout": {"dim": [], "data_offset": 0}, "data": [2.0, 0.5, 7.0]}),
    ]
    cols = decode_ros2(
        "ring", dec, payloads, LT, 3, RingFields(values="data", stamp="log", unit="Pa")
    )
    assert cols["t_ns"].tolist() == LT
    assert cols["counts"][0, 0] == 1.25 and np.isnan(cols["counts"][0, 1])
    assert cols["counts"][1].tolist() == [2.0, 0.5, 7.0]
    # the default layout still wants counts: a clear error, not a crash
    with pytest.raises(DecodeError, match=r"lacks a field .*name its fields in \[topics.fields\]"):
        decode_ros2("ring", dec, payloads, LT, 3)
    with pytest.raises(DecodeError, match=r"field 'counts' missing \(another message layout\?"):
        decode_json("ring", _json([{"data": [1.0, 2.0, 3.0]}]), [LT[0]], 3)


def test_the_driver_message_is_ros2_only(tmp_path: Path) -> None:
    s = Stream("/r", "ring_f32", np.array([1, 2]), {"values": np.zeros((2, 3))})
    with pytest.raises(ValueError, match="is a ROS 2 message"):
        write_log(tmp_path / "a.mcap", [s], "json")
    assert write_log(tmp_path / "b.mcap", [s], "ros2") == {"/r": 2}


def test_one_value_per_message_for_module_topics() -> None:
    msgs = [{"header": {"stamp": {"sec": 1, "nanosec": 2}}, "fluid_pressure": 101325.0}] * 2
    cols = decode_json(
        "ring", _json(msgs), LT, 0, RingFields(values="fluid_pressure", stamp="header")
    )
    assert cols["counts"].shape == (2, 1) and cols["counts"][0, 0] == 101325.0
    assert cols["t_ns"].tolist() == [1_000_000_002] * 2


def test_pose_layout_of_an_odometry_message() -> None:
    msg = {
        "header": {"stamp": {"sec": 2, "nanosec": 0}, "frame_id": "odom"},
        "pose": {
            "pose": {
                "position": {"x": 1, "y": 2, "z": 3},
                "orientation": {"x": 0, "y": 0, "z": 0, "w": 1},
            }
        },
    }
    f = PoseFields(
        position="pose.pose.position",
        orientation="pose.pose.orientation",
        frame_id="header.frame_id",
        stamp="header",
    )
    cols = decode_json("pose", _json([msg]), [LT[0]], 0, f)
    assert cols["t_ns"].tolist() == [2_000_000_000] and cols["frame_id"].tolist() == ["odom"]
    assert [cols[c][0] for c in ("x_m", "y_m", "z_m", "qw")] == [1.0, 2.0, 3.0, 1.0]
    with pytest.raises(DecodeError, match="pose: field 'pose' missing"):
        decode_json("pose", _json([{"header": msg["header"], "pose": {}}]), [LT[0]], 0, f)


def test_no_layout_is_the_default_layout() -> None:
    msgs = [{"timestamp": {"sec": 1, "nsec": 0}, "counts": [10, 20], "valid": [True, False]}]
    a = decode_json("ring", _json(msgs), [LT[0]], 2)
    b = decode_json("ring", _json(msgs), [LT[0]], 2, RingFields(unit="Pa"))
    assert a["t_ns"].tolist() == b["t_ns"].tolist() == [1_000_000_000]
    assert np.array_equal(a["counts"], b["counts"], equal_nan=True) and np.isnan(a["counts"][0, 1])
