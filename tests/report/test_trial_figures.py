"""Supp. Fig. 7 draws one point per group with its error bars, units on both axes."""

from __future__ import annotations

import math
import re
from pathlib import Path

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
    assert "Mean plate frequency [Hz]" in svg and "Mean plate root amplitude [mm]" in svg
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


def test_trial_force_figure_draws_the_band_from_the_standard_errors(tmp_path: Path) -> None:
    import numpy as np

    from pipeline.report.trial_figures import plot_trial_forces

    t = np.arange(2000, dtype=np.int64) * 5_000_000
    f = pd.DataFrame(
        {
            "t_ns": t,
            "fy_n": np.sin(t * 1e-9),
            "fz_n": np.cos(t * 1e-9),
            "fy_se_n": np.full(t.size, 0.2),
            "fz_se_n": np.full(t.size, 0.1),
        }
    )
    paths = plot_trial_forces(f, "x", tmp_path / "tf", (int(t[200]), int(t[1500])))
    assert [p.name for p in paths] == ["tf.png", "tf.svg"]
    svg = (tmp_path / "tf.svg").read_text()
    assert "median standard error 0.20 N" in svg and "median standard error 0.10 N" in svg
    assert svg.count("fill-opacity: 0.25") >= 2  # one band per component
    bare = plot_trial_forces(f.drop(columns=["fy_se_n", "fz_se_n"]), "x", tmp_path / "bare")
    assert "median standard error" not in bare[1].read_text()


def test_window_comes_back_from_the_trials_table_to_the_nanosecond(tmp_path: Path) -> None:
    from pipeline.errors import StageError
    from pipeline.report.trial_figures import disturbance_window_ns
    from pipeline.stages.trial_metrics import iso_utc, seconds_between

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
