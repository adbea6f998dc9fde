"""Supp. Fig. 6: every module of both rings at each processing step, styled as specified."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from pipeline.cli import main
from pipeline.errors import StageError
from pipeline.report import pressure_figure as pf
from pipeline.report.style import module_colour


def _table(n: int = 300) -> pd.DataFrame:
    rng = np.random.default_rng(0)
    rows = []
    for ring in ("ring1", "ring2"):
        for k in range(1, 7):
            t = np.arange(n, dtype=np.int64) * 5_000_000
            dp = 100 * k + rng.normal(0, 1, n)
            st = 90 * k + np.zeros(n)
            off = 10 * k - 3
            valid = np.ones(n, bool)
            if ring == "ring1" and k == 3:
                valid[200:] = False  # failed: must not be drawn
            rows.append(
                pd.DataFrame(
                    {
                        "t_ns": t,
                        "ring": ring,
                        "module": k,
                        "gamma_rad": np.pi / 6 * (2 * k - 1),
                        "dp_pa": dp,
                        "static_dp_pa": st,
                        "offset_pa": off,
                        "dynamic_dp_pa": dp - st - off,
                        "valid": valid,
                    }
                )
            )
    return pd.concat(rows, ignore_index=True)


def test_lines_styles_and_data() -> None:
    table = _table()
    figs = pf.build_figures(table, "passive-1", quiet_ns=(0, 500_000_000))
    assert list(figs) == [
        "supp_fig6a_total_pressure_passive-1",
        "supp_fig6b_static_removed_passive-1",
        "supp_fig6c_hysteresis_removed_passive-1",
    ]
    for (base, fig), column in zip(figs.items(), ["total", "static", "dynamic"], strict=True):
        ax = fig.axes[0]
        lines = [ln for ln in ax.get_lines() if ln.get_label().startswith("ring")]
        assert len(lines) == 12, base
        for ln in lines:
            ring, m = ln.get_label().split(" m")
            k = int(m)
            assert ln.get_linestyle() == ("-" if ring == "ring1" else "--")
            rows = table[(table.ring == ring) & (table.module == k)]
            assert ln.get_color() == module_colour(float(rows["gamma_rad"].iloc[0]))
            want = {
                "total": rows.dp_pa,
                "static": rows.dp_pa - rows.static_dp_pa,
                "dynamic": rows.dynamic_dp_pa,
            }[column].to_numpy()
            want = np.where(rows.valid, want, np.nan)
            np.testing.assert_allclose(np.asarray(ln.get_ydata(), float), want)
        assert "[Pa]" in ax.get_ylabel() and "[s]" in ax.get_xlabel()
        legend = [t.get_text() for t in ax.get_legend().get_texts()]
        assert "module 1 (gamma 30 deg)" in legend and "ring2" in legend
        assert len(fig.axes[0].child_axes) == 1  # the inset of module positions


def test_missing_column_is_an_error() -> None:
    with pytest.raises(StageError, match="missing column"):
        pf.build_figures(_table().drop(columns="static_dp_pa"), "x")


def test_cli_writes_three_figures(tmp_path: Path) -> None:
    path = tmp_path / "passive-1.parquet"
    _table().to_parquet(path)
    res = CliRunner().invoke(main, ["pressure-figure", str(path), "--reports", str(tmp_path)])
    out = tmp_path / "figures"
    assert res.exit_code == 0, res.output
    for base, _, _ in pf.PANELS:
        assert (out / f"{base}_passive-1.png").read_bytes()[:4] == b"\x89PNG"
        assert (out / f"{base}_passive-1.svg").is_file()
    bad = CliRunner().invoke(
        main, ["pressure-figure", str(tmp_path / "no.parquet"), "--reports", str(tmp_path)]
    )
    assert bad.exit_code == 2 and "no.parquet: missing input file" in bad.output
