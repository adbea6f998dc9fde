"""The time stamps of the trial metrics: ISO 8601 UTC to the nanosecond, and back."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from pipeline.estimation.trial_metrics import iso_utc, parse_iso_utc, seconds_between

NS = 1_000_000_000


def test_iso_utc_and_exact_seconds() -> None:
    assert iso_utc(1_551_434_665_000_000_001) == "2019-03-01T10:04:25.000000001Z"
    assert iso_utc(1_551_434_665_250_000_000) == "2019-03-01T10:04:25.25Z"
    assert iso_utc(0) == "1970-01-01T00:00:00Z"
    t0 = 1_551_434_665_000_000_000
    assert seconds_between(t0, t0 + 18 * NS) == 18.0
    assert seconds_between(t0, t0 + 18 * NS - 1) == 17.999999999


@given(st.integers(min_value=0, max_value=4_000_000_000 * NS))
def test_parse_iso_utc_inverts_iso_utc(t_ns: int) -> None:
    assert parse_iso_utc(iso_utc(t_ns)) == t_ns


@pytest.mark.parametrize(
    "stamp", ["2019-03-01T10:04:25", "2019-03-01T10:04:25.1234567890Z", "2019-03-01 10:04:25Z"]
)
def test_parse_iso_utc_refuses_other_forms(stamp: str) -> None:
    with pytest.raises(ValueError):
        parse_iso_utc(stamp)
