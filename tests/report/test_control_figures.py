"""Supp. Table 1's bar chart: one bar per controller and condition, seeds' spread as errors."""

from __future__ import annotations

from collections.abc import Callable

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from pipeline.report.control_figures import LABELS, table1_answer, table1_figure


def test_table1_bars_are_the_table_means_with_the_seed_spread(
    no_unitless_axes: Callable[[Figure], None],
) -> None:
    rows = []
    for m in ("29a", "29b"):
        for n in (0.1, 0.3):
            for k, c in enumerate(("pid", "llff", "sliding")):
                rows.append(
                    {
                        "model": m,
                        "controller": c,
                        "noise": n,
                        "mean_error_over_d": 0.1 / (k + 1) + n / 100,
                        "mean_error_over_d_std": 0.0 if c == "pid" else 0.001 * (k + 1),
                        "seeds": 5,
                    }
                )
    table = pd.DataFrame(rows)
    fig = table1_figure(table)
    try:
        ax = fig.axes[0]
        no_unitless_axes(fig)
        assert ax.get_yscale() == "log"
        bars = [c for c in ax.containers if hasattr(c, "patches")]
        assert [b.get_label() for b in bars] == [LABELS[c] for c in ("pid", "llff", "sliding")]
        for bar, c in zip(bars, ("pid", "llff", "sliding"), strict=True):
            want = table[table["controller"] == c]["mean_error_over_d"].to_numpy()
            got = [p.get_height() for p in bar.patches]
            np.testing.assert_allclose(got, want)
            # the error bar's half-length is the seeds' spread
            seg = bar.errorbar.lines[2][0].get_segments()
            half = [0.5 * abs(s[1][1] - s[0][1]) for s in seg]
            spread = table[table["controller"] == c]["mean_error_over_d_std"].to_numpy()
            np.testing.assert_allclose(half, spread, atol=1e-12)
        assert "5 seeds" in ax.get_title()
    finally:
        plt.close(fig)


def test_table1_title_gives_the_answer_from_the_table() -> None:
    """The best controller per model form (mean over noise levels) and the one highest
    everywhere are read from the table, so a changed table changes the title."""
    rows = [
        {"model": m, "controller": c, "noise": n, "mean_error_over_d": e}
        for m, errs in (("29a", (0.05, 0.003, 0.0008)), ("29c", (0.05, 0.003, 0.015)))
        for n in (0.1, 0.3)
        for c, e in zip(("pid", "llff", "sliding"), errs, strict=True)
    ]
    rows.append(
        {"model": "37", "controller": "adaptive_ll", "noise": 0.1, "mean_error_over_d": 1.0}
    )
    table = pd.DataFrame(rows)
    assert table1_answer(table) == (
        "lowest error: S(29a) sliding mode, S(29c) LLFF; PID highest in every group"
    )
    # sliding mode made the worst in 29c: no single controller is highest everywhere
    table.loc[
        (table["model"] == "29c") & (table["controller"] == "sliding"), "mean_error_over_d"
    ] = 0.5
    assert table1_answer(table) == "lowest error: S(29a) sliding mode, S(29c) LLFF"
