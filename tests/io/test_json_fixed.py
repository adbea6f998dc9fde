"""The fast ring decoder: same columns as the general JSON decoder, or None (never a guess)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.io import mcap_decode
from pipeline.io.json_fixed import decode_ring
from pipeline.io.mcap_read import DecodeError, decode_json


def _msg(sec: int, nsec: int, counts: list[int], valid: list[bool] | None = None) -> bytes:
    m: dict[str, object] = {"timestamp": {"sec": sec, "nsec": nsec}, "counts": counts}
    m["valid"] = valid if valid is not None else [True] * len(counts)
    return json.dumps(m, separators=(",", ":")).encode()


def _general(payloads: list[bytes], k: int) -> dict[str, np.ndarray]:
    """The general decoder's columns (the fast path switched off)."""
    saved = mcap_decode.decode_ring
    mcap_decode.decode_ring = lambda p, n: None  # type: ignore[assignment]
    try:
        return decode_json("ring", payloads, list(range(len(payloads))), k)
    finally:
        mcap_decode.decode_ring = saved


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.integers(0, 9_000_000_000),
            st.integers(0, 10**15 - 1),
            st.lists(st.integers(0, 10**15 - 1), min_size=3, max_size=3),
        ),
        min_size=1,
        max_size=40,
    )
)
def test_same_bits_as_the_general_decoder(rows: list[tuple[int, int, list[int]]]) -> None:
    payloads = [_msg(s, ns, c) for s, ns, c in rows]
    fast = decode_ring(payloads, 3)
    assert fast is not None
    ref = _general(payloads, 3)
    assert fast["t_ns"].dtype == ref["t_ns"].dtype == np.int64
    assert fast["t_ns"].tobytes() == ref["t_ns"].tobytes()
    assert fast["counts"].shape == ref["counts"].shape
    assert fast["counts"].tobytes() == ref["counts"].tobytes()


OK = _msg(1551434724, 107592407, [1844, 0, 1902])


@pytest.mark.parametrize(
    "bad",
    [
        OK.replace(b"1844", b"01844"),  # leading zero: not JSON
        OK.replace(b"1844", b"-1844"),
        OK.replace(b"1844", b"null"),
        OK.replace(b"1844", b""),  # empty value
        OK.replace(b"1844", b"1844.0"),
        OK.replace(b"1844", b"1" * 16),  # too long to be exact
        OK.replace(b"true]", b"false]"),
        OK.replace(b'"counts":', b'"counts": '),
        OK.replace(b"1551434724", b"9999999999"),  # sec * 1e9 would overflow int64
        _msg(1, 2, [1, 2]),  # wrong module count
        json.dumps({"counts": [1, 2, 3], "timestamp": {"sec": 1, "nsec": 2}}).encode(),
    ],
)
def test_anything_else_is_left_to_the_general_decoder(bad: bytes) -> None:
    assert decode_ring([OK, bad, OK], 3) is None


def test_general_decoder_still_reports_errors() -> None:
    with pytest.raises(DecodeError, match="not valid JSON"):
        decode_json("ring", [OK, OK.replace(b"1844", b"01844")], [1, 2], 3)
    with pytest.raises(DecodeError, match="counts has 2 values"):
        decode_json("ring", [OK, _msg(1, 2, [1, 2])], [1, 2], 3)


def test_false_flags_and_nulls_through_the_general_decoder() -> None:
    m = _msg(1, 5, [7, 8, 9], [True, False, True])
    cols = decode_json("ring", [OK, m], [1, 2], 3)
    assert np.isnan(cols["counts"][1, 1]) and cols["counts"][1, 2] == 9.0
    assert cols["t_ns"].tolist() == [1551434724_107592407, 1_000_000_005]
