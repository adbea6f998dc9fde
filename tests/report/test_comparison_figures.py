"""The experimental comparison figures draw every repeat and the intervals of the stats."""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest

from pipeline.estimation.repeat_stats import improvement_interval, t_interval
from pipeline.report.comparison_figures import (
    Trace,
    controller_comparison_figure,
    station_keeping_figure,
)

UNIT = re.compile(r"\[[^\]]+\]")


def _trials() -> pd.DataFrame:
    rows = [
        ("passive-1", "passive", "low", 0.12, ""),
        ("pid-low-1", "pid", "low", 0.10, ""),
        ("pid-low-2", "pid", "low", 0.13, ""),
        ("pid-low-3", "pid", "low", 0.11, ""),
        ("llff-low-1", "llff", "low", 0.02, ""),
        ("llff-low-2", "llff", "low", 0.015, ""),
        ("llff-low-3", "llff", "low", 0.03, ""),
        ("llff-low-fail", "llff", "low", 0.5, "ring1 m3 rail"),
        ("pid-high-1", "pid", "high", 0.04, ""),
        ("llff-high-1", "llff", "high", 0.01, ""),
    ]
    cols = ["trial", "controller", "disturbance", "mean_error_over_d", "sensor_failures"]
    return pd.DataFrame(rows, columns=cols)


def test_every_repeat_is_a_dot_and_the_failed_one_is_hollow() -> None:
    fig = controller_comparison_figure(_trials())
    high, low = fig.axes  # conditions in sorted order
    for ax in fig.axes:
        assert UNIT.search(ax.get_ylabel())
    dots = [ln for ln in low.get_lines() if ln.get_marker() == "o"]
    filled = sorted(
        float(y) for ln in dots if ln.get_markerfacecolor() != "none" for y in ln.get_ydata()
    )
    hollow = [float(y) for ln in dots if ln.get_markerfacecolor() == "none" for y in ln.get_ydata()]
    assert filled == sorted([0.12, 0.10, 0.13, 0.11, 0.02, 0.015, 0.03])
    assert hollow == [0.5]
    # the title states the improvement of the means and its bootstrap interval
    title = low.get_title()
    imp = 100 * (np.mean([0.10, 0.13, 0.11]) - np.mean([0.02, 0.015, 0.03])) / 0.34 * 3
    assert f"LLFF {imp:.3g} % better than PID" in title
    lo, hi = improvement_interval([0.10, 0.13, 0.11], [0.02, 0.015, 0.03])
    assert f"95 % CI {lo:.3g} to {hi:.3g} %" in title
    assert "too few repeats" in high.get_title()  # one repeat each: no interval
    # the failure's legend sits under the panels, never inside one (it touched PID's interval)
    assert low.get_legend() is None and high.get_legend() is None
    assert [t.get_text() for t in fig.legends[0].get_texts()] == ["module failed (left out)"]


def test_the_mean_bar_carries_the_t_interval() -> None:
    fig = controller_comparison_figure(_trials())
    low = fig.axes[1]
    lo, hi = t_interval([0.10, 0.13, 0.11])
    spans = []
    for c in low.collections:
        for seg in getattr(c, "get_segments", lambda: [])():
            seg = np.asarray(seg)
            if seg.shape == (2, 2) and seg[0, 0] == pytest.approx(seg[1, 0]):  # vertical
                spans.append(tuple(sorted(seg[:, 1])))
    assert any(a == pytest.approx(lo) and b == pytest.approx(hi) for a, b in spans)


def test_station_keeping_draws_every_repeat_with_units() -> None:
    t = np.linspace(0, 10, 101)
    traces = [
        Trace(f"{c}-{k}", c, "low", t, 0.1 * (k + 1) * np.sin(t), c == "llff" and k == 2)
        for c in ("passive", "pid", "llff")
        for k in range(3)
    ]
    fig = station_keeping_figure(traces, "low")
    ax = fig.axes[0]
    drawn = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == t.size]
    assert len(drawn) == 9
    assert sum(ln.get_linestyle() == ":" for ln in drawn) == 1  # the failed repeat
    assert UNIT.search(ax.get_xlabel()) and UNIT.search(ax.get_ylabel())
    assert "LLFF" in ax.get_title() and "PID" in ax.get_title()
