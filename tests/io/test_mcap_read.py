"""The validating MCAP scanner and the JSON decoder."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from logs import LogSpec, write_campaign, write_json_log, write_ros2_log
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from pipeline.errors import IngestError
from pipeline.io.mcap_read import DecodeError, McapScan, decode_json


def _scan(path: Path, recover: bool = False) -> tuple[McapScan, int]:
    scan = McapScan(path, recover=recover)
    return scan, sum(b.count() for b in scan)


def _reference_count(path: Path) -> int:
    with open(path, "rb") as f:
        return sum(1 for _ in make_reader(f).iter_messages())


@pytest.mark.parametrize("comp", [CompressionType.ZSTD, CompressionType.LZ4, CompressionType.NONE])
def test_scan_reads_every_message(tmp_path: Path, comp: CompressionType) -> None:
    c = write_campaign(tmp_path)
    n = write_json_log(tmp_path / "a.mcap", c, LogSpec(duration_s=1.0), 8192, comp)
    scan, got = _scan(tmp_path / "a.mcap")
    assert got == n == _reference_count(tmp_path / "a.mcap") == scan.n_messages
    assert scan.summary_message_count == n and scan.damage is None
    topics = {ch.topic for ch in scan.channels.values()}
    assert "/lateral_line/ring1" in topics and "/mocap/pose" in topics


def test_scan_ros2(tmp_path: Path) -> None:
    c = write_campaign(tmp_path)
    n = write_ros2_log(tmp_path / "a.mcap", c, LogSpec(duration_s=1.0))
    scan, got = _scan(tmp_path / "a.mcap")
    assert got == n
    pose = [ch for ch in scan.channels.values() if ch.topic == "/mocap/pose"][0]
    assert pose.message_encoding == "cdr" and pose.schema is not None
    assert pose.schema.name == "geometry_msgs/msg/PoseStamped" and pose.schema.encoding == "ros2msg"


def test_unchunked_log(tmp_path: Path) -> None:
    p = tmp_path / "u.mcap"
    with open(p, "wb") as f:
        w = Writer(f, use_chunking=False)
        w.start()
        sid = w.register_schema("s", "jsonschema", b"{}")
        cid = w.register_channel("/x", "json", sid)
        for i in range(50):
            w.add_message(cid, log_time=i, data=b'{"label": "a"}', publish_time=i)
        w.finish()
    _, got = _scan(p)
    assert got == 50


def _first_chunk(path: Path) -> int:
    with open(path, "rb") as f:
        s = make_reader(f).get_summary()
    assert s is not None
    return int(s.chunk_indexes[0].chunk_start_offset)


def test_hostile_uncompressed_size_is_refused_before_decompressing(tmp_path: Path) -> None:
    c = write_campaign(tmp_path)
    write_json_log(tmp_path / "a.mcap", c, LogSpec(duration_s=1.0))
    data = bytearray((tmp_path / "a.mcap").read_bytes())
    off = _first_chunk(tmp_path / "a.mcap") + 9 + 16  # opcode, length, start/end times
    struct.pack_into("<Q", data, off, 1 << 40)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(IngestError, match=r"bad.mcap: .*implausible"):
        _scan(bad)
    scan, got = _scan(bad, recover=True)
    assert scan.n_chunks_dropped == 1 and 0 < got < scan.summary_message_count  # type: ignore


def test_a_vanished_chunk_is_caught_by_the_summary_count(tmp_path: Path) -> None:
    c = write_campaign(tmp_path)
    write_json_log(tmp_path / "a.mcap", c, LogSpec(duration_s=1.0))
    data = bytearray((tmp_path / "a.mcap").read_bytes())
    data[_first_chunk(tmp_path / "a.mcap")] = 0x07  # chunk -> message index
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(IngestError, match="bad.mcap: .*(summary lists|unknown channel)"):
        _scan(bad)


@pytest.mark.parametrize(
    ("data", "what"),
    [
        (b"", "empty file"),
        (b"PAR1xxxxxxxxxxxx", "not an MCAP file"),
        (b"\x89MCAP0\r\n", "file is truncated"),
    ],
)
def test_not_mcap(tmp_path: Path, data: bytes, what: str) -> None:
    p = tmp_path / "x.mcap"
    p.write_bytes(data)
    with pytest.raises(IngestError, match=f"x.mcap: {what}"):
        _scan(p)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(IngestError, match="cannot open"):
        _scan(tmp_path / "nope.mcap")


def test_decode_json_nulls_and_errors() -> None:
    msgs = [
        b'{"timestamp": {"sec": 1, "nsec": 5}, "counts": [1, null, 3]}',
        b'{"counts": [4, 5, 6]}',
    ]
    cols = decode_json("ring", msgs, [100, 200], 3)
    assert cols["t_ns"].tolist() == [1_000_000_005, 200]
    np.testing.assert_array_equal(cols["counts"], [[1, np.nan, 3], [4, 5, 6]])
    with pytest.raises(DecodeError, match="counts has 2 values") as e:
        decode_json("ring", [b'{"counts": [1, 2]}'], [7], 3)
    assert e.value.t_ns == 7
    with pytest.raises(DecodeError, match="not valid JSON"):
        decode_json("ring", [b'{"counts": [1, 2, 3]}', b"{oops"], [1, 2], 3)
    with pytest.raises(DecodeError, match="field 'position_m' missing"):
        decode_json("plate", [b'{"x": 1}'], [1])
    with pytest.raises(DecodeError, match="bad timestamp"):
        decode_json("events", [b'{"timestamp": {"sec": "a"}, "label": "x"}'], [1])
    with pytest.raises(DecodeError, match="not a string"):
        decode_json("events", [b'{"label": 3}'], [1])


def test_decode_json_valid_flags() -> None:
    """The project's own ring messages: counts with a parallel ``valid`` array (0 = no value);
    null counts from other loggers and messages without flags still read."""
    msgs = [
        b'{"timestamp": {"sec": 1, "nsec": 0}, "counts": [1, 0, 3], "valid": [true, false, true]}',
        b'{"timestamp": {"sec": 2, "nsec": 0}, "counts": [4, 5, 6], "valid": [true, true, true]}',
    ]
    cols = decode_json("ring", msgs, [0, 0], 3)
    np.testing.assert_array_equal(cols["counts"], [[1, np.nan, 3], [4, 5, 6]])
    mixed = [msgs[0], b'{"timestamp": {"sec": 3, "nsec": 0}, "counts": [null, 8, 9]}']
    cols = decode_json("ring", mixed, [0, 0], 3)
    np.testing.assert_array_equal(cols["counts"], [[1, np.nan, 3], [np.nan, 8, 9]])
    with pytest.raises(DecodeError, match="valid must be 3 booleans") as e:
        decode_json("ring", [b'{"counts": [1, 2, 3], "valid": [true, 1, true]}'], [9], 3)
    assert e.value.t_ns == 9
    with pytest.raises(DecodeError, match="valid must be 3 booleans"):
        decode_json("ring", [b'{"counts": [1, 2, 3], "valid": [true]}'], [9], 3)


def test_data_section_crc(tmp_path: Path) -> None:
    p = tmp_path / "u.mcap"
    with open(p, "wb") as f:
        w = Writer(f, use_chunking=False, enable_data_crcs=True)
        w.start()
        sid = w.register_schema("s", "jsonschema", b"{}")
        cid = w.register_channel("/x", "json", sid)
        for i in range(20):
            w.add_message(cid, log_time=i, data=b'{"label": "abc"}', publish_time=i)
        w.finish()
    assert _scan(p)[1] == 20
    data = bytearray(p.read_bytes())
    at = data.index(b'"abc"')
    data[at + 1] ^= 0x01  # still valid JSON: only the CRC can tell
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(IngestError, match="bad.mcap: data section CRC mismatch"):
        _scan(bad)


_STAMP = st.one_of(
    st.integers(-(10**19), 10**19),
    st.integers(0, 2_000_000_000),
    st.booleans(),
    st.floats(allow_nan=False, allow_infinity=False),
    st.none(),
)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(_STAMP, _STAMP), min_size=1, max_size=8))
def test_integer_stamps_fast_path_is_exact_or_declines(pairs: list) -> None:
    """``_int_stamps`` gives Python's exact ``sec * 1e9 + nsec`` or None, never another value;
    the general code takes over on None (so decode_json's times and errors are unchanged)."""
    from pipeline.io import mcap_decode

    objs = [{"timestamp": {"sec": s, "nsec": n}} for s, n in pairs]
    got = mcap_decode._int_stamps(objs)
    plain = all(type(s) is int and type(n) is int for s, n in pairs)
    if got is not None:
        assert plain
        assert got.dtype == np.int64
        assert got.tolist() == [s * 1_000_000_000 + n for s, n in pairs]
    elif plain and all(abs(s) <= 9 * 10**9 and abs(n) <= 10**17 for s, n in pairs):
        raise AssertionError("in range, yet declined")


@settings(max_examples=150, deadline=None)
@given(
    st.lists(
        st.fixed_dictionaries(
            {},
            optional={
                "pose": st.fixed_dictionaries(
                    {},
                    optional={
                        "position": st.fixed_dictionaries(
                            {}, optional={k: st.floats(-2, 2) for k in "xyz"}
                        ),
                        "orientation": st.one_of(
                            st.fixed_dictionaries({k: st.floats(-1, 1) for k in "xyzw"}),
                            st.lists(st.integers(), max_size=2),
                        ),
                    },
                ),
                "position_m": st.floats(-1, 1),
            },
        ),
        min_size=1,
        max_size=6,
    )
)
def test_field_paths_are_the_plain_lookups(objs: list) -> None:
    """``_fields``: each dotted path looked up message by message, or the DecodeError naming
    the first message without it."""
    from functools import reduce
    from operator import getitem

    from pipeline.io import mcap_decode

    names = ["position_m"] + [f"pose.position.{a}" for a in "xyz"]
    names += [f"pose.orientation.{a}" for a in "xyzw"]
    t = np.arange(len(objs), dtype=np.int64) + 100
    want: dict[str, list] = {}
    error = None
    for name in names:
        path = name.split(".")
        try:
            want[name] = [reduce(getitem, path, o) for o in objs]
        except (KeyError, TypeError):
            for i, o in enumerate(objs):
                try:
                    reduce(getitem, path, o)
                except (KeyError, TypeError):
                    error = (f"field {name!r} missing", int(t[i]))
                    break
            break
    if error is None:
        assert mcap_decode._fields(objs, t, names) == want
    else:
        with pytest.raises(DecodeError) as e:
            mcap_decode._fields(objs, t, names)
        assert (e.value.what, e.value.t_ns) == error
