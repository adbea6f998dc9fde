"""The unit a ring's readings are in, in the report's labels.

A ring logged in ADC counts has its calibration in counts (``slope_counts_per_pa`` [counts/Pa],
``offset_counts`` [counts]); a ring logged in a pressure unit keeps the same keys in that unit
(unit/Pa and unit, docs/manifest.md "Units", the calibration JSON's per-sensor ``unit``,
docs/contracts.md). A label written for counts is turned into the ring's unit here, so that a
page or figure of a Pa ring never says counts.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

COUNTS = "counts"


def ring_unit(sensors: Iterable[dict[str, Any]], ring: str | None = None) -> str:
    """The unit of the readings of ``ring``'s sensors (every ring's when None): their common
    ``unit`` (``counts`` when absent), or ``reading`` when they differ."""
    units = {str(s.get("unit", COUNTS)) for s in sensors if ring is None or s.get("ring") == ring}
    if not units:
        return COUNTS
    return units.pop() if len(units) == 1 else "reading"


def in_unit(label: str, unit: str) -> str:
    """``label`` with its ``[counts/Pa]`` and ``[counts]`` in ``unit``, e.g. ``offset
    [counts]`` -> ``offset [hPa]``; unchanged for counts."""
    if unit == COUNTS:
        return label
    return label.replace("[counts/Pa]", f"[{unit}/Pa]").replace("[counts]", f"[{unit}]")


def reading_word(unit: str) -> str:
    """What the modules' raw values are called: ``counts``, or ``readings [hPa]``."""
    return COUNTS if unit == COUNTS else f"readings [{unit}]"
