"""The validation page: estimate against truth, NRMSE and band coverage, only with a truth."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from pipeline.config import load_campaign
from pipeline.io.numbers import over_precise
from pipeline.physics.coverage import NOMINAL
from pipeline.validation.truth_page import (
    main,
    overlay_figure,
    read_trial,
    summary_figure,
    trial_row,
)

NS = 1_000_000_000
UNIT = re.compile(r"\[[^\]]+\]")


def _campaign(root: Path, with_truth: bool = True) -> tuple[Path, Path]:
    raw = root / "raw"
    raw.mkdir(parents=True)
    text = 'name = "truth-test"\n\n[vehicle]\nradius_m = 0.1\nlength_m = 1.12\n'
    for ring in ("ring1", "ring2"):
        text += f'\n[[vehicle.rings]]\nname = "{ring}"\nsegment_length_m = 0.56\n'
        text += "port_separation_rad = 1.0\nmodule_angles_rad = [0.5, 1.5, 2.5, 3.5, 4.5]\n"
    (raw / "cal.mcap").write_bytes(b"x")
    text += '\n[[calibration]]\nname = "cal-1"\nlog = "cal.mcap"\n'
    (raw / "trial_a.mcap").write_bytes(b"x")
    text += (
        '\n[[trial]]\nname = "a-1"\nlog = "trial_a.mcap"\ncalibration = "cal-1"\n'
        'controller = "llff"\ndisturbance = "low"\n'
    )
    (raw / "campaign.toml").write_text(text)
    proc = root / "processed"
    (proc / "forces").mkdir(parents=True)
    t = np.arange(0, 20 * NS, NS // 50, dtype=np.int64)
    ts = t / NS
    true = {"ring1": 10 * np.sin(ts), "ring2": 5 * np.cos(2 * ts)}
    total = true["ring1"] + true["ring2"]
    # the estimate is off by +1 N exactly on every fourth sample, else exact; se = 0.6 N
    err = np.where(np.arange(t.size) % 4 == 0, 1.0, 0.0)
    pd.DataFrame(
        {
            "t_ns": t,
            "fy_n": total + err,
            "fy_se_n": np.full(t.size, 0.6),
            "ring1_fy_n": true["ring1"] + err,
            "ring2_fy_n": true["ring2"],
        }
    ).to_parquet(proc / "forces" / "a-1.parquet")
    if with_truth:
        folder = raw / "truth" / "trial_a"
        folder.mkdir(parents=True)
        (folder / "summary.json").write_text(
            json.dumps({"disturbance_start_ns": 5 * NS, "disturbance_end_ns": 15 * NS})
        )
        for ring, fy in true.items():
            pd.DataFrame({"t_ns": t, "fy_n": fy}).to_parquet(folder / f"{ring}.parquet")
    return raw / "campaign.toml", proc


def test_nrmse_and_coverage_over_the_disturbance_window(tmp_path: Path) -> None:
    manifest, proc = _campaign(tmp_path)
    tt = read_trial(load_campaign(manifest, check_logs=False), proc, "a-1")
    assert tt.t_s[0] == 0.0 and tt.t_s[-1] == pytest.approx(10.0)  # the window only
    row = trial_row(tt)
    # brute force: RMS of the error over the window against RMS of the truth
    sel = (np.arange(0, 20 * NS, NS // 50) >= 5 * NS) & (np.arange(0, 20 * NS, NS // 50) <= 15 * NS)
    ts = np.arange(0, 20 * NS, NS // 50)[sel] / NS
    err = np.where(np.flatnonzero(sel) % 4 == 0, 1.0, 0.0)
    total = 10 * np.sin(ts) + 5 * np.cos(2 * ts)
    want = math.sqrt(np.mean(err**2)) / math.sqrt(np.mean(total**2))
    assert row["vehicle NRMSE [-]"] == pytest.approx(want)
    assert row["ring2 NRMSE [-]"] == 0.0
    # the +1 N samples lie outside +-1 se (0.6 N) and inside +-2 se (1.2 N)
    assert row["±1 se coverage [%]"] == pytest.approx(100 * (1 - err.mean()))
    assert row["±2 se coverage [%]"] == 100.0
    table = pd.DataFrame([row])
    for fig in (overlay_figure([tt]), summary_figure(table)):
        try:
            for ax in fig.get_axes():
                if ax.get_visible():
                    assert UNIT.search(ax.get_xlabel()) and UNIT.search(ax.get_ylabel())
        finally:
            plt.close(fig)
    assert NOMINAL[2] == pytest.approx(0.9545, abs=1e-4)


def test_page_is_written_only_with_a_truth(tmp_path: Path) -> None:
    manifest, proc = _campaign(tmp_path / "with")
    reports = tmp_path / "with" / "reports"
    args = ["--campaign", str(manifest), "--processed", str(proc), "--reports", str(reports)]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    page = (reports / "validation.html").read_text(encoding="utf-8")
    assert "1 trials against the truth" in page and over_precise(page) == []
    manifest, proc = _campaign(tmp_path / "without", with_truth=False)
    reports = tmp_path / "without" / "reports"
    args = ["--campaign", str(manifest), "--processed", str(proc), "--reports", str(reports)]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 2
    assert "carries no truth" in r.output and "Traceback" not in r.output
    assert not (reports / "validation.html").exists()


def test_no_stage_and_no_ordinary_page_reads_the_truth() -> None:
    """Only the accuracy checks (pipeline/validation) and the simulator write or read truth/."""
    root = Path(__file__).parents[2] / "pipeline"
    for folder in ("stages", "estimation", "physics", "report", "cli", "io"):
        for p in (root / folder).rglob("*.py"):
            text = p.read_text(encoding="utf-8")
            if p.name == "validate.py" or p.name == "synth.py":
                continue  # the ensemble validation's and the simulator's commands
            assert (
                '"truth"' not in text
                and "'truth'" not in text
                and "truth/" not in (text.replace("truth/``", ""))
            ), p
