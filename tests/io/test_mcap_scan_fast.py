"""The scanner's fast paths against the plain construction: the message starts of a chunk
from its MessageIndex records against the record walk, and the one-call zstd decompression
against the piecewise read."""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zstandard
from hypothesis import given, settings
from hypothesis import strategies as st
from logs import LogSpec, write_campaign, write_json_log
from mcap.writer import CompressionType

from pipeline.io import mcap_scan
from pipeline.io.mcap_scan import (
    OP_CHANNEL,
    OP_MESSAGE,
    OP_SCHEMA,
    Channel,
    McapScan,
    _Bad,
    _decompress,
    _indexed_starts,
)


def _rec(op: int, body: bytes) -> bytes:
    return struct.pack("<BQ", op, len(body)) + body


def _string(s: str) -> bytes:
    b = s.encode()
    return struct.pack("<I", len(b)) + b


def _message(cid: int, t: int, payload: bytes) -> bytes:
    return _rec(OP_MESSAGE, struct.pack("<HIQQ", cid, 0, t, t) + payload)


def _channel(cid: int) -> bytes:
    return _rec(
        OP_CHANNEL, struct.pack("<HH", cid, 0) + _string(f"/c{cid}") + _string("json") + b"\0" * 4
    )


def _schema(sid: int) -> bytes:
    return _rec(
        OP_SCHEMA, struct.pack("<H", sid) + _string("s") + _string("jsonschema") + _string("")
    )


#: a record of a chunk: a message (channel 1, 2 or 7 = defined in the chunk), a schema or
#: channel record, a record of an opcode the walk skips (>= 0x80) or one it refuses
_RECORD = st.one_of(
    st.tuples(st.just("msg"), st.sampled_from([1, 2, 7]), st.binary(max_size=12)),
    st.tuples(st.just("schema"), st.integers(1, 3), st.just(b"")),
    st.tuples(st.just("channel"), st.just(7), st.just(b"")),
    st.tuples(st.just("skip"), st.integers(0x80, 0xFF), st.binary(max_size=5)),
    st.tuples(st.just("bad"), st.integers(0x10, 0x7F), st.just(b"")),
)


def _chunk(records: list[tuple[str, int, bytes]]) -> tuple[bytes, list[int]]:
    """The chunk's bytes and the offsets of its messages (what a MessageIndex lists)."""
    out, offsets = b"", []
    for i, (kind, a, payload) in enumerate(records):
        if kind == "msg":
            offsets.append(len(out))
            out += _message(a, i, payload)
        elif kind == "schema":
            out += _schema(a)
        elif kind == "channel":
            out += _channel(a)
        else:
            out += _rec(a, payload)
    return out, offsets


def _result(data: bytes, index: np.ndarray | None) -> Any:
    scan = McapScan(Path("x.mcap"))
    scan.channels = {c: Channel(c, f"/c{c}", "json", None) for c in (1, 2)}
    try:
        batch = scan._chunk_records(data, partial=False, index=index)
    except _Bad as err:
        return ("bad", str(err), scan.n_messages)
    return (batch.messages, scan.n_messages, scan.channel_counts, scan.channels, scan.schemas)


@settings(max_examples=300, deadline=None)
@given(
    st.lists(_RECORD, max_size=12),
    st.sampled_from(["all", "drop", "extra", "shift", "repeat", "tail"]),
    st.data(),
)
def test_index_gives_the_walks_result(records: list, how: str, data: st.DataObject) -> None:
    chunk, offsets = _chunk(records)
    index = list(offsets)
    if how == "drop" and index:  # a message the index misses: found in its stretch
        del index[data.draw(st.integers(0, len(index) - 1))]
    elif how == "extra":  # an offset that is no message start
        index.append(data.draw(st.integers(0, len(chunk) + 40)))
    elif how == "shift" and index:
        j = data.draw(st.integers(0, len(index) - 1))
        index[j] += data.draw(st.integers(-3, 3))
    elif how == "repeat" and index:
        index.append(index[0])
    elif how == "tail":  # a torn last record
        chunk = chunk[: max(0, len(chunk) - data.draw(st.integers(1, 5)))]
    arr = np.asarray(index, dtype=np.int64)
    assert _result(chunk, arr) == _result(chunk, None)


def test_index_is_used_for_a_writers_chunks(tmp_path: Path, monkeypatch) -> None:
    c = write_campaign(tmp_path)
    write_json_log(tmp_path / "a.mcap", c, LogSpec(duration_s=1.0), 8192, CompressionType.ZSTD)
    seen: list[bool] = []
    real = mcap_scan._indexed_starts

    def spy(data: bytes, index: np.ndarray) -> Any:
        got = real(data, index)
        seen.append(got is not None)
        return got

    monkeypatch.setattr(mcap_scan, "_indexed_starts", spy)
    fast = [b.messages for b in McapScan(tmp_path / "a.mcap")]
    assert seen and all(seen)
    monkeypatch.setattr(mcap_scan, "_peek_message_index", lambda *a: None)
    assert [b.messages for b in McapScan(tmp_path / "a.mcap")] == fast


def test_indexed_starts_refuses_what_does_not_tile() -> None:
    chunk, offsets = _chunk([("msg", 1, b"ab"), ("msg", 2, b"c")])
    assert _indexed_starts(chunk, np.asarray(offsets)) is not None
    assert _indexed_starts(chunk, np.asarray([offsets[0] + 1])) is None
    assert _indexed_starts(chunk + b"\x05", np.asarray(offsets)) is None
    assert _indexed_starts(chunk, np.zeros(0, np.int64)) is None


def _piecewise(data: bytes, size: int) -> bytes | str:
    saved = mcap_scan._zstd_whole
    mcap_scan._zstd_whole = lambda d, s: None  # type: ignore[assignment]
    try:
        return _decompress("zstd", data, size, partial=False)
    except Exception as err:
        return f"{type(err).__name__}: {err}"
    finally:
        mcap_scan._zstd_whole = saved


def _one_call(data: bytes, size: int) -> bytes | str:
    try:
        return _decompress("zstd", data, size, partial=False)
    except Exception as err:
        return f"{type(err).__name__}: {err}"


@settings(max_examples=100, deadline=None)
@given(st.binary(max_size=3000), st.booleans(), st.integers(-2, 2), st.booleans())
def test_one_call_zstd_matches_the_piecewise_read(
    raw: bytes, with_size: bool, off: int, damage: bool
) -> None:
    comp = zstandard.ZstdCompressor(write_content_size=with_size).compress(raw)
    if damage and len(comp) > 8:
        comp = comp[:-4] + bytes(b ^ 0x5A for b in comp[-4:])
    size = max(0, len(raw) + off)
    assert _one_call(comp, size) == _piecewise(comp, size)


def test_a_frame_declaring_more_than_the_chunk_is_refused() -> None:
    comp = zstandard.ZstdCompressor().compress(b"x" * 100_000)
    with pytest.raises(_Bad, match="header says 1000"):
        _decompress("zstd", comp, 1000, partial=False)
