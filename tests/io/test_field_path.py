"""Field paths into JSON objects and ROS 2 messages (pipeline/io/field_path.py)."""

from types import SimpleNamespace

import pytest

from pipeline.io.field_path import FieldPathError, get, parse


def test_paths_read_dicts_and_messages_alike() -> None:
    js = {"readings": [{"value": 1.5, "ok": True}, {"value": 2.5, "ok": False}], "h": {"x": 3}}
    ros = SimpleNamespace(
        readings=[SimpleNamespace(value=1.5, ok=True), SimpleNamespace(value=2.5, ok=False)],
        h=SimpleNamespace(x=3),
    )
    for msg in (js, ros):
        assert get(msg, parse("readings[].value")) == [1.5, 2.5]
        assert get(msg, parse("readings[].ok")) == [True, False]
        assert get(msg, parse("h.x")) == 3
    assert get({"data": (1, 2)}, parse("data[]")) == [1, 2]
    assert parse("readings[].value").has_array and not parse("h.x").has_array


@pytest.mark.parametrize("bad", ["", "a..b", "a.", "a[0]", "a b", "1a", "a[]b"])
def test_malformed_paths_are_refused(bad: str) -> None:
    with pytest.raises(ValueError, match="is not a field path"):
        parse(bad)


def test_missing_fields_and_non_arrays_say_which() -> None:
    with pytest.raises(FieldPathError, match="field 'value' missing"):
        get({"readings": [{"v": 1}]}, parse("readings[].value"))
    with pytest.raises(FieldPathError, match="field 'readings' is not an array"):
        get({"readings": "abc"}, parse("readings[].value"))
    with pytest.raises(FieldPathError, match="field 'y' missing"):
        get(SimpleNamespace(x=1), parse("y"))
