"""Supp. Fig. 7 draws one point per group with its error bars, units on both axes."""

from __future__ import annotations

import math
import re
from pathlib import Path

import matplotlib.colors as mcolors
import pandas as pd
import pytest

from pipeline.report.trial_figures import controller_colour, plot_plate_frequency_amplitude


def _groups() -> pd.DataFrame:
    nan = math.nan
    rows = [
        ("llff", "high", 3, 90, 1.22, 0.05, 0.024, 0.002),
        ("llff", "low", 3, 40, 0.51, 0.02, 0.041, 0.003),
        ("passive", "none", 2, 0, nan, nan, nan, nan),
        ("pid", "low", 3, 40, 0.5, 0.02, 0.04, 0.003),
        ("sliding", "low", 1, 1, 0.52, nan, 0.039, nan),
    ]
    cols = ["controller", "disturbance", "n_trials", "n_cycles", "frequency_hz_mean"]
    cols += ["frequency_hz_std", "amplitude_m_mean", "amplitude_m_std"]
    return pd.DataFrame(rows, columns=cols)


def test_figure_has_every_group_units_and_resting_note(tmp_path: Path) -> None:
    paths = plot_plate_frequency_amplitude(_groups(), tmp_path / "fig7")
    assert [p.name for p in paths] == ["fig7.png", "fig7.svg"]
    assert paths[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    svg = paths[1].read_text()
    # metres, as in the table; one panel per condition with its plate moving
    assert "Mean plate frequency [Hz]" in svg and "Mean plate root amplitude [m]" in svg
    assert "disturbance 'high'" in svg and "disturbance 'low'" in svg
    for label in (
        "llff, high disturbance (n = 90 cycles)",
        "llff, low disturbance (n = 40 cycles)",
        "pid, low disturbance (n = 40 cycles)",
        "sliding, low disturbance (n = 1 cycles)",
    ):
        assert label in svg
    assert "passive, none" not in svg and "plate at rest: passive/none" in svg


def test_figure_bytes_are_deterministic(tmp_path: Path) -> None:
    a = plot_plate_frequency_amplitude(_groups(), tmp_path / "a")
    b = plot_plate_frequency_amplitude(_groups(), tmp_path / "b")
    strip = re.compile(rb"(a|b)\.(png|svg)")
    assert strip.sub(b"", a[1].read_bytes()) == strip.sub(b"", b[1].read_bytes())
    assert a[0].read_bytes() == b[0].read_bytes()


def test_empty_groups_say_so(tmp_path: Path) -> None:
    svg = plot_plate_frequency_amplitude(_groups().iloc[2:3], tmp_path / "e")[1].read_text()
    assert "no plate oscillation found" in svg


def test_controller_colours_are_stable() -> None:
    assert controller_colour("PID", []) == controller_colour("pid", [])
    assert controller_colour("llff", []) != controller_colour("pid", [])
    assert controller_colour("x", ["w", "x"]) != controller_colour("w", ["w", "x"])


def _forces() -> pd.DataFrame:
    import numpy as np

    t = np.arange(2000, dtype=np.int64) * 5_000_000
    n_valid = np.where((t >= t[800]) & (t <= t[1200]), 5, 6)
    return pd.DataFrame(
        {
            "t_ns": t,
            "fy_n": 30 * np.sin(t * 1e-9),
            "fz_n": 20 * np.cos(t * 1e-9),
            "fy_se_n": np.full(t.size, 0.2),
            "fz_se_n": np.full(t.size, 0.1),
            "ring1_n_valid": n_valid,
            "ring2_n_valid": np.full(t.size, 6),
        }
    )


def test_trial_force_figure_draws_the_band_from_the_standard_errors(tmp_path: Path) -> None:
    from pipeline.report.trial_figures import BAND_ALPHA, plot_trial_forces

    f = _forces()
    t = f["t_ns"].to_numpy()
    paths = plot_trial_forces(f, "x", tmp_path / "tf", (int(t[200]), int(t[1500])))
    assert [p.name for p in paths] == ["tf.png", "tf.svg"]
    svg = (tmp_path / "tf.svg").read_text()
    assert "median 2 se 0.4 N" in svg and "median 2 se 0.2 N" in svg
    assert svg.count(f"fill-opacity: {BAND_ALPHA}") >= 2  # one band per component
    assert "no module failed" in svg
    bare = plot_trial_forces(f.drop(columns=["fy_se_n", "fz_se_n"]), "x", tmp_path / "bare")
    assert "median 2 se" not in bare[1].read_text()


def test_trial_force_figure_has_a_readable_se_panel_failures_and_valid_modules() -> None:
    import numpy as np
    from matplotlib.patches import Rectangle

    from pipeline.report.trial_figures import FAILURE_COLOUR, FailureSpan, trial_forces_figure

    f = _forces()
    t = f["t_ns"].to_numpy()
    span = FailureSpan("ring1", 3, "rail", int(t[800]), int(t[1200]))
    fig = trial_forces_figure(f, "x", None, [span], {"ring1": 6, "ring2": 6})
    fy_ax, fz_ax, se_ax, strip = fig.axes
    for ax in fig.axes:  # every panel names its unit
        assert re.search(r"\[(N|count)\]", ax.get_ylabel()), ax.get_ylabel()
    assert "[s]" in strip.get_xlabel()
    # the SE panel shows 2 se on its own scale: 0.4 N, not lost on a +-30 N axis
    se_lines = [ln for ln in se_ax.get_lines() if "median 2 se" in str(ln.get_label())]
    np.testing.assert_allclose(se_lines[0].get_ydata(), 0.4)
    assert se_ax.get_ylim()[1] < 1.0 < fy_ax.get_ylim()[1]
    # the failure is shaded on every panel over its interval [s from the first sample]
    for ax in fig.axes:
        shaded = [
            p
            for p in ax.patches
            if isinstance(p, Rectangle)
            and mcolors.same_color(p.get_facecolor()[:3], FAILURE_COLOUR)
        ]
        assert len(shaded) == 1, ax.get_ylabel()
        assert shaded[0].get_x() == pytest.approx(4.0)  # sample 800 at 5 ms
        assert shaded[0].get_x() + shaded[0].get_width() == pytest.approx(6.0)
    title = fig.get_suptitle()
    assert "ring1 m3 failed (rail) 4.0–6.0 s" in title and "F_y RMS 21 N" in title
    # the legend sits in the headroom above the traces (it covered the fy trace)
    assert se_ax.get_ylim()[1] >= 1.8 * 0.4 - 1e-12
    # with the stated RMS and its SE, the title rounds the RMS to its SE
    stated = trial_forces_figure(f, "x", None, [span], None, (0.7026, 0.05))
    assert "F_y RMS 0.70 ± 0.05 N over the disturbed part" in stated.get_suptitle()
    # the strip counts the valid modules of each ring
    steps = {str(ln.get_label()): ln for ln in strip.get_lines()}
    # drawn through its changes only (style.change_indices): the step (where="post") has
    # every sample's value
    ring1 = steps["ring1 (of 6)"]
    xs, ys = np.asarray(ring1.get_xdata()), np.asarray(ring1.get_ydata())
    assert ring1.get_drawstyle() == "steps-post" and xs.size < t.size
    at = ys[np.searchsorted(xs, (t - t[0]) * 1e-9, side="right") - 1]
    np.testing.assert_array_equal(at, f["ring1_n_valid"])
    assert set(steps["ring2 (of 6)"].get_ydata()) == {6}


def test_window_comes_back_from_the_trials_table_to_the_nanosecond(tmp_path: Path) -> None:
    from pipeline.errors import StageError
    from pipeline.estimation.trial_metrics import iso_utc, seconds_between
    from pipeline.report.trial_figures import disturbance_window_ns

    t0, a, b = 1_551_434_665_000_000_001, 1_551_434_677_123_456_789, 1_551_434_755_000_000_000
    row = {
        "trial": "x",
        "log_start_utc": iso_utc(t0),
        "window_start_s": seconds_between(t0, a),
        "window_end_s": seconds_between(t0, b),
    }
    assert disturbance_window_ns(row, tmp_path / "trials.csv") == (a, b)
    with pytest.raises(StageError, match="trials.csv: trial 'x': bad window"):
        disturbance_window_ns({**row, "log_start_utc": "yesterday"}, tmp_path / "trials.csv")


def test_failure_spans_come_from_the_sidecar(tmp_path: Path) -> None:
    import json

    from pipeline.errors import StageError
    from pipeline.report.trial_figures import FailureSpan, read_failure_spans

    side = tmp_path / "t.offsets.json"
    entry = {"ring": "ring1", "module": 3, "kind": "rail", "t_start_ns": 5, "t_end_ns": 9}
    side.write_text(json.dumps({"failures": [entry]}))
    assert read_failure_spans(side) == [FailureSpan("ring1", 3, "rail", 5, 9)]
    side.write_text(json.dumps({"failures": [{"ring": "ring1"}]}))
    with pytest.raises(StageError, match=r"t.offsets.json: failures\[0\]: bad entry"):
        read_failure_spans(side)
