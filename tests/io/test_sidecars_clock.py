"""The clock offset :func:`pipeline.io.sidecars.read_corrections` applies (docs/dynamic-forces.md
"Clock offset"): the calibration's estimate whatever its standard error, the manifest's when
given, none when the calibration has no finite one."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st
from test_config import GOOD, write

from pipeline.config import Campaign, load_campaign
from pipeline.io.sidecars import read_corrections

OFFSET = st.floats(-0.2, 0.2, allow_nan=False)
SE = st.floats(0.0, 1.0, allow_nan=False)


@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> Campaign:
    return load_campaign(write(tmp_path_factory.mktemp("clock"), GOOD))


def _doc(offset: Any, se: Any) -> dict[str, Any]:
    return {"sensors": [], "clock_offset_s": offset, "clock_offset_se_s": se}


@given(offset=OFFSET, se=SE)
def test_the_calibrations_offset_is_applied_whatever_its_se(
    campaign: Campaign, offset: float, se: float
) -> None:
    """An offset within 2 se of zero (a short calibration's 20.2 +- 18.1 ms) is applied too:
    the former pre-test left it out and biased the applied clock toward 0."""
    corr = read_corrections(Path("cal.json"), campaign, _doc(offset, se))
    assert corr.clock_source == "calibration"
    assert corr.clock_offset_s == offset


def test_a_short_calibrations_offset_within_two_se_is_applied(campaign: Campaign) -> None:
    corr = read_corrections(Path("cal.json"), campaign, _doc(0.0202, 0.0181))
    assert (corr.clock_offset_s, corr.clock_source) == (0.0202, "calibration")


@pytest.mark.parametrize("offset", [None, math.nan, "37 ms"])
def test_no_finite_offset_gives_no_correction(campaign: Campaign, offset: Any) -> None:
    doc = _doc(offset, 0.001)
    if offset is None:
        del doc["clock_offset_s"]
    corr = read_corrections(Path("cal.json"), campaign, doc)
    assert (corr.clock_offset_s, corr.clock_source) == (0.0, "none")


@given(offset=OFFSET, se=SE)
def test_the_manifests_offset_wins(campaign: Campaign, offset: float, se: float) -> None:
    c = replace(campaign, processing=replace(campaign.processing, clock_offset_s=0.011))
    corr = read_corrections(Path("cal.json"), c, _doc(offset, se))
    assert (corr.clock_offset_s, corr.clock_source) == (0.011, "manifest")
