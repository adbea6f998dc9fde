"""The number rules of every page and Markdown table (pipeline/io/numbers.py)."""

from __future__ import annotations

import math
from fractions import Fraction

import pandas as pd
import pytest
from hypothesis import given
from hypothesis import strategies as st

from pipeline.io.numbers import (
    SIG_FIGS,
    degrees,
    format_cell,
    format_float,
    format_spec,
    format_timestamp,
    over_precise,
    significant_digits,
)
from pipeline.io.tables import to_markdown
from pipeline.report.index import csv_to_html


@pytest.mark.parametrize(
    ("token", "n"),
    [("0.0012", 2), ("1.200", 4), ("3e-5", 1), ("-12.5", 3), ("1200", 2), ("0.9992", 4), ("0", 0)],
)
def test_significant_digits(token: str, n: int) -> None:
    assert significant_digits(token) == n


def test_the_issue_numbers_are_written_for_people() -> None:
    assert format_float(0.9991633810041194) == "0.9992"
    assert format_float(6.892407593) == "6.892"
    assert format_float(29.999999999999996) == "30"
    assert format_float(2.728e-15, scale=1.0) == "0"
    assert format_float(2.728e-15) == "0"  # below the absolute floor on its own
    assert format_float(3.1e-6, scale=4.0) == "3.1e-6"  # a small value, not a round-off zero
    assert format_float(math.nan) == "–"
    assert format_timestamp("2019-03-01T10:04:25.000000001Z") == "2019-03-01T10:04:25.000Z"
    assert format_timestamp("2019-03-01T10:04:25Z") == "2019-03-01T10:04:25.000Z"
    assert format_timestamp("2019-03-01T10:04:25.98765+01:00") == "2019-03-01T10:04:25.987+01:00"
    assert format_timestamp("ring1") == "ring1"


def test_degrees_from_their_exact_definition() -> None:
    assert math.degrees(math.pi / 6) != 30.0  # the residue the rule removes
    assert degrees(math.pi / 6) == 30.0
    assert degrees(-math.pi / 2) == -90.0
    assert str(degrees(0.0)) == "0.0"


@given(st.integers(-24, 24), st.sampled_from([1, 2, 3, 4, 5, 6, 8, 9, 10, 12, 18, 36]))
def test_degrees_of_k_pi_over_n_are_the_exact_fraction(k: int, n: int) -> None:
    exact = Fraction(180 * k, n)
    got = degrees(k * math.pi / n)
    assert abs(Fraction(got) - exact) < Fraction(1, 10**9)
    if (exact * 10**9).denominator == 1:  # a terminating decimal: written exactly
        assert got == float(exact)


@given(st.floats(-1e300, 1e300, allow_nan=False))
def test_no_float_is_written_with_more_than_the_stated_figures(v: float) -> None:
    text = format_float(v)
    assert significant_digits(text) <= SIG_FIGS
    if text != "0":
        assert math.isclose(float(text), v, rel_tol=10 ** (1 - SIG_FIGS))


@given(
    st.floats(-1e6, 1e6, allow_nan=False),
    st.sampled_from([".4f", ".1f", "+.2f", ".2e", ".0f", ".3f"]),
)
def test_format_spec_caps_the_figures(v: float, spec: str) -> None:
    text = format_spec(v, spec)
    assert significant_digits(text) <= SIG_FIGS
    if text != "0":
        assert math.isclose(float(text), v, rel_tol=0.5e-1, abs_tol=0.5 * 10 ** -int(spec[-2]))


def test_cells_keep_integers_and_words() -> None:
    assert format_cell("123456") == "123456"
    assert format_cell(123456) == "123456"
    assert format_cell("quiet_end..plate_stop") == "quiet_end..plate_stop"
    assert format_cell("18.0") == "18"
    assert format_cell(None) == "–"


def _table() -> pd.DataFrame:
    return pd.DataFrame(
        {
            "trial": ["passive-1", "pid-1"],
            "log_start_utc": ["2019-03-01T10:04:25.000000001Z", "2019-03-01T10:14:25.123456789Z"],
            "window_start_s": [6.892407593, 7.000000001],
            "gamma_deg": [29.999999999999996, 60.00000000000001],
            "rms_dev_n": [2.728e-15, 1.234567],
            "r2": [0.9991633810041194, math.nan],
            "n_samples": [123456, 7],
        }
    )


def test_markdown_tables_follow_the_rules() -> None:
    md = to_markdown(_table())
    assert over_precise(md) == []
    assert "2019-03-01T10:04:25.000Z" in md and "000000001" not in md
    assert "| 0 |" in md and "e-15" not in md
    assert "| 30 |" in md and "123456" in md
    assert "| 6.892 |" in md and "| 0.9992 |" in md


def test_html_tables_follow_the_rules() -> None:
    page = csv_to_html(_table().to_csv(index=False))
    assert over_precise(page) == []
    assert "10:14:25.123Z" in page and "e-15" not in page
    assert ">0<" in page and ">30<" in page and ">123456<" in page


def test_the_checker_finds_an_over_precise_number() -> None:
    assert over_precise("<td>0.9991633810041194</td> <p>1.5 ms</p>") == ["0.9991633810041194"]
    assert over_precise("<code>sha 3.11.2 0.123456</code> Python 3.11.2") == []
