"""Benchmark: writing a figure's PNG and SVG laid out once, by the layout engine alone, against
a savefig laying out (once, or for each format).

The figures are the three pressure figures (Supp. Fig. 6a/b/c, :mod:`pipeline.report.
pressure_figure`) of a two-ring, six-module trial of :data:`DURATION_S` at :data:`RATE_HZ`,
the costliest figure recipe per figure. The contender is :func:`pipeline.report.style.
figure_formats` (what :func:`~pipeline.report.style.save_figure` writes with: constrained layout
run once by :func:`~pipeline.report.style.lay_out`, then every format only drawn, at those
positions). The baselines: the first format's savefig laying out (its layout and a disabled
pre-draw of the whole figure), the SVG only drawn (:func:`_savefig_lays_out`, the way before);
and each format with its own savefig (:func:`~pipeline.report.style.figure_bytes` twice:
layout, pre-draw and draw for each).
Both render the same freshly built figures; the values are CPU seconds (``time.process_time``:
the machine is shared, a wall time would measure the other load), best of :data:`REPEAT`. The
notes say whether the bytes are identical (the PNGs must be for both; PNG and SVG for the way
before). A third line prices :func:`~pipeline.report.style.freeze_for_draws` (the tick
locations and title positions the layout settled, fixed for the draws): figure_formats against
the same layout and draws without it (:func:`_not_frozen`); the bytes must be identical.
A fourth prices drawing a long trial's force figure (:func:`pipeline.report.trial_figures.
trial_forces_figure`, :data:`LONG_TRIAL_S` at :data:`RATE_HZ`, noisy forces) through the
samples its pixel columns show (:func:`~pipeline.report.style.minmax_indices`,
:func:`~pipeline.report.style.change_indices`) against every sample, building and rendering
both; the note gives the share of PNG pixels that differ by more than an eighth of the range
(antialiasing and dash phase: the same picture).
"""

from __future__ import annotations

import io
import time
from collections.abc import Callable
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from pipeline.bench import Result
from pipeline.report.pressure_figure import build_figures
from pipeline.report.style import _NO_AUTO_LAYOUT, figure_bytes, figure_formats, lay_out

#: trial length [s] and ring sampling rate [Hz] of the benchmark's table
DURATION_S = 30.0
RATE_HZ = 200.0
#: rings and modules per ring
RINGS = ("ring1", "ring2")
MODULES = 6
REPEAT = 3
#: the long trial of the trial-figure line [s]
LONG_TRIAL_S = 120.0


def table(seed: int = 0) -> pd.DataFrame:
    """A dynamic table of the columns the pressure figures read: smooth plate-driven pressures
    with sensor noise [Pa], every sample valid, azimuths evenly spread."""
    rng = np.random.default_rng(seed)
    n = int(DURATION_S * RATE_HZ)
    t_ns = np.arange(n, dtype=np.int64) * int(1e9 / RATE_HZ)
    t_s = t_ns * 1e-9
    parts = []
    for ring in RINGS:
        for k in range(1, MODULES + 1):
            gamma = np.pi / MODULES * (2 * k - 1)
            static = 40.0 * np.cos(gamma) + 2.0 * t_s / DURATION_S
            dynamic = 15.0 * np.sin(2 * np.pi * 0.5 * t_s + gamma) + rng.normal(0.0, 1.0, n)
            offset = 3.0 * k - 10.0
            parts.append(
                pd.DataFrame(
                    {
                        "t_ns": t_ns,
                        "ring": ring,
                        "module": k,
                        "gamma_rad": gamma,
                        "dp_pa": static + offset + dynamic,
                        "static_dp_pa": static,
                        "dynamic_dp_pa": dynamic,
                        "valid": True,
                    }
                )
            )
    return pd.concat(parts, ignore_index=True)


def _layout_twice(fig: Figure) -> dict[str, bytes]:
    return {fmt: figure_bytes(fig, fmt) for fmt in ("png", "svg")}


def _savefig_lays_out(fig: Figure) -> dict[str, bytes]:
    """The way before :func:`~pipeline.report.style.lay_out`: the PNG's savefig lays out (and
    pre-draws), the SVG's runs without the layout engine."""
    engine = fig.get_layout_engine()
    out = {"png": figure_bytes(fig, "png")}
    with plt.rc_context(_NO_AUTO_LAYOUT):
        fig.set_layout_engine(None)
    out["svg"] = figure_bytes(fig, "svg")
    fig.set_layout_engine(engine)
    return out


def _not_frozen(fig: Figure) -> dict[str, bytes]:
    """:func:`~pipeline.report.style.figure_formats` before ``freeze_for_draws``: laid out
    once, then each format drawn with its locators and title placement running again."""
    engine = fig.get_layout_engine()
    lay_out(fig)
    with plt.rc_context(_NO_AUTO_LAYOUT):
        fig.set_layout_engine(None)
    out = {fmt: figure_bytes(fig, fmt) for fmt in ("png", "svg")}
    fig.set_layout_engine(engine)
    return out


def _render_all(
    frame: pd.DataFrame, render: Callable[[Figure], dict[str, bytes]]
) -> tuple[float, list[dict[str, bytes]]]:
    """Best CPU time [s] of rendering every figure of ``frame`` (fresh figures each repeat;
    building them is not timed) and the last repeat's bytes."""
    quiet = (int(frame["t_ns"].iloc[0]), int(frame["t_ns"].iloc[0] + 2e9))
    best = float("inf")
    out: list[dict[str, bytes]] = []
    for _ in range(REPEAT):
        figs = list(build_figures(frame, "bench", quiet).values())
        t0 = time.process_time()
        out = [render(f) for f in figs]
        best = min(best, time.process_time() - t0)
        for f in figs:
            plt.close(f)
    return best, out


def run(workdir: Path) -> list[Result]:
    """Time both ways of writing the pressure figures; note the ratio and the PNG check."""
    del workdir
    frame = table()
    t_once, once = _render_all(frame, figure_formats)
    t_twice, twice = _render_all(frame, _layout_twice)
    t_before, before = _render_all(frame, _savefig_lays_out)
    t_thawed, thawed = _render_all(frame, _not_frozen)
    same_frozen = all(a == b for a, b in zip(once, thawed, strict=True))
    same_png = all(a["png"] == b["png"] for a, b in zip(once, twice, strict=True))
    same = all(a == b for a, b in zip(once, before, strict=True))
    name = (
        f"figures: PNG + SVG of the 3 pressure figures ({len(RINGS)} x {MODULES} "
        f"panels, {DURATION_S:g} s at {RATE_HZ:g} Hz), CPU"
    )
    return [
        Result(
            name=name,
            contender="layout once (style.figure_formats)",
            contender_value=t_once,
            baseline="layout per format (figure_bytes twice)",
            baseline_value=t_twice,
            note=f"{1 - t_once / t_twice:.0%} less CPU; PNG bytes "
            + ("identical" if same_png else "DIFFER"),
        ),
        Result(
            name=name,
            contender="layout engine alone (style.lay_out)",
            contender_value=t_once,
            baseline="the PNG's savefig lays out and pre-draws",
            baseline_value=t_before,
            note=f"{1 - t_once / t_before:.0%} less CPU; PNG and SVG bytes "
            + ("identical" if same else "DIFFER"),
        ),
        Result(
            name=name,
            contender="ticks and titles fixed after the layout (style.freeze_for_draws)",
            contender_value=t_once,
            baseline="each draw runs the locators and title placement again",
            baseline_value=t_thawed,
            note=f"{1 - t_once / t_thawed:.0%} less CPU; PNG and SVG bytes "
            + ("identical" if same_frozen else "DIFFER"),
        ),
        _long_trial_line(),
    ]


def forces_table(seed: int = 0) -> pd.DataFrame:
    """A forces table of :data:`LONG_TRIAL_S` at :data:`RATE_HZ`: noisy F_y, F_z [N] and their
    standard errors, two rings' valid-module counts with a few drops."""
    rng = np.random.default_rng(seed)
    n = int(LONG_TRIAL_S * RATE_HZ)
    t_ns = np.arange(n, dtype=np.int64) * int(1e9 / RATE_HZ)
    t_s = t_ns * 1e-9
    drop = (t_s > 40.0) & (t_s < 55.0)
    return pd.DataFrame(
        {
            "t_ns": t_ns,
            "fy_n": 20.0 * np.sin(2 * np.pi * 0.3 * t_s) + rng.normal(0.0, 2.0, n),
            "fz_n": 10.0 * np.cos(2 * np.pi * 0.2 * t_s) + rng.normal(0.0, 1.0, n),
            "fy_se_n": 0.5 + 0.1 * rng.random(n),
            "fz_se_n": 0.3 + 0.1 * rng.random(n),
            "ring1_n_valid": np.where(drop, 5, 6),
            "ring2_n_valid": np.full(n, 6),
        }
    )


def _long_trial_line() -> Result:
    from unittest import mock

    from PIL import Image

    from pipeline.report import trial_figures

    frame = forces_table()

    def every(x: object, *args: object) -> np.ndarray:
        return np.arange(np.asarray(x).size)

    def render() -> tuple[float, dict[str, bytes]]:
        best, out = float("inf"), {}
        for _ in range(REPEAT):
            t0 = time.process_time()
            out = figure_formats(trial_figures.trial_forces_figure(frame, "bench"))
            best = min(best, time.process_time() - t0)
            plt.close("all")
        return best, out

    t_dec, dec = render()
    with (
        mock.patch.object(trial_figures, "minmax_indices", every),
        mock.patch.object(trial_figures, "change_indices", every),
    ):
        t_all, full = render()
    a, b = (
        np.asarray(Image.open(io.BytesIO(x["png"])).convert("RGB"), dtype=int) for x in (dec, full)
    )
    share = float(np.mean(np.abs(a - b).max(axis=2) > 32)) if a.shape == b.shape else 1.0
    kb = len(dec["svg"]) / 1e3, len(full["svg"]) / 1e3
    return Result(
        name=f"figures: PNG + SVG of a trial's force figure ({LONG_TRIAL_S:g} s at "
        f"{RATE_HZ:g} Hz), build + render CPU",
        contender="through each pixel column's samples (style.minmax_indices)",
        contender_value=t_dec,
        baseline="every sample",
        baseline_value=t_all,
        note=f"{1 - t_dec / t_all:.0%} less CPU; SVG {kb[0]:.0f} kB vs {kb[1]:.0f} kB; "
        f"{share:.2%} of PNG pixels differ by > 32/255",
    )
