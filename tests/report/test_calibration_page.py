"""Calibration report: self-contained page, tables equal to the JSON, drift and badges."""

from __future__ import annotations

import base64
import importlib.util
import json
import math
import re
import sys
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
from click.testing import CliRunner

from pipeline.cli import main
from pipeline.config import load_campaign
from pipeline.io.atomic import write_json
from pipeline.io.numbers import over_precise
from pipeline.report.calibration_page import drift_table, gamma_label
from pipeline.stages.calibrate import calibrate

_spec = importlib.util.spec_from_file_location(
    "calib_fixtures", Path(__file__).parents[1] / "stages" / "calib_fixtures.py"
)
assert _spec is not None and _spec.loader is not None
fx = importlib.util.module_from_spec(_spec)
sys.modules["calib_fixtures"] = fx
_spec.loader.exec_module(fx)


@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """cal-1 with a railed module, cal-2 with ring1 slopes 3 % higher, both calibrated."""
    root = tmp_path_factory.mktemp("campaign")
    logs = {
        "cal-1": fx.build_cal_log(root, seed=1, rail=("ring2", 3)),
        "cal-2": fx.build_cal_log(
            root, seed=2, log="calibration_2", events="hold", slope_scale={"ring1": 1.03}
        ),
    }
    camp = load_campaign(root / "campaign.toml", check_logs=False)
    for name, log in logs.items():
        write_json(
            root / "processed" / "calibration" / f"{name}.json",
            calibrate(log.ingest_dir, camp, name),
        )
    # REPORTS beside the campaign's folder, never inside it (a writer refuses the raw folder)
    reports = root.with_name(f"{root.name}-reports")
    return {"root": root, "logs": logs, "reports": reports, "rendered": {}}


def _report(c: dict[str, Any], name: str, *extra: str, again: bool = False) -> tuple[Any, Path]:
    """``llpipe calibration-report`` of ``name`` with the options ``extra``; its result and the
    page. Each page is made once per module (a render costs seconds) and the tests that read
    the same one share it: the pages with and without ``--campaign`` go to REPORTS folders of
    their own, so that no render overwrites another's files. ``again``: render it anew (into
    the same files)."""
    root = c["root"]
    key = (name, *extra)
    if key in c["rendered"] and not again:
        hit: tuple[Any, Path] = c["rendered"][key]
        return hit
    reports = c["reports"] / ("with-options" if extra else "plain")
    out = reports / "calibration" / f"{name}.html"
    args = ["calibration-report", str(root / "processed" / "calibration" / f"{name}.json")]
    args += ["--ingest", str(c["logs"][name].ingest_dir), "--output", str(out), *extra]
    made = (CliRunner().invoke(main, args), out)
    c["rendered"][key] = made
    return made


def test_page_is_self_contained_and_reports_drift(campaign: dict[str, Any]) -> None:
    manifest = str(campaign["root"] / "campaign.toml")
    r, out = _report(campaign, "cal-2", "--campaign", manifest)
    assert r.exit_code == 0, r.output
    assert "needs a look" in r.output
    page = out.read_text(encoding="utf-8")
    # self-contained: no external resources, every image embedded and decodable
    assert not re.search(r'(src|href)="(?!data:)', page)
    imgs = re.findall(r'src="data:image/png;base64,([^"]+)"', page)
    # two ring grids and histograms, Supp. Fig. 5, lag curve, timeline, against cal-1
    assert len(imgs) == 8
    assert all(base64.b64decode(b)[:8] == b"\x89PNG\r\n\x1a\n" for b in imgs)
    # the drift (3 % on every ring-1 slope) is flagged in words, ring 2 is not
    assert page.count("changed since the previous calibration") == 6
    assert "ring1 sensor 4</b>: changed since the previous calibration by +3.0" in page
    assert "R² across usable modules" in page and "±" in page
    assert "6 modules drifted</b>" in page
    assert "abab" * 16 in page  # input hash in provenance
    assert over_precise(page) == []  # no number with more than 4 significant figures
    tables = sorted((out.parents[1] / "tables").glob("*cal-2.md"))  # the page's own tables
    assert tables
    for md in tables:
        assert over_precise(md.read_text()) == [], md.name
    # same inputs, same page
    first = out.read_bytes()
    assert _report(campaign, "cal-2", "--campaign", manifest, again=True)[0].exit_code == 0
    assert out.read_bytes() == first


def test_tables_and_figure_files_match_the_json(campaign: dict[str, Any]) -> None:
    r, out = _report(campaign, "cal-1")
    assert r.exit_code == 0, r.output
    assert "a module failed" in r.output
    reports = out.parents[1]
    doc = json.loads((campaign["root"] / "processed/calibration/cal-1.json").read_text())
    for table, ring in (("supp_table2_cal-1", "ring1"), ("supp_table3_cal-1", "ring2")):
        df = pd.read_csv(reports / "tables" / f"{table}.csv")
        assert (reports / "tables" / f"{table}.md").read_text().startswith("| sensor | gamma")
        sensors = [s for s in doc["sensors"] if s["ring"] == ring]
        assert df["slope_counts_per_pa"].tolist() == [s["slope_counts_per_pa"] for s in sensors]
        assert df["offset_counts"].tolist() == [s["offset_counts"] for s in sensors]
        assert df["gamma"].tolist() == ["π/6", "3π/6", "5π/6", "7π/6", "9π/6", "11π/6"]
    t2 = pd.read_csv(reports / "tables" / "supp_table3_cal-1.csv")
    assert t2.loc[t2["sensor"] == 3, "status"].item() == "failed"
    t4 = pd.read_csv(reports / "tables" / "supp_table4_cal-1.csv")
    assert t4["roll_deg"].tolist() == pytest.approx(list(fx.ROLL_DEG), abs=0.1)
    assert t4["pitch_deg"].tolist() == pytest.approx(list(fx.PITCH_DEG), abs=0.1)
    png = reports / "figures" / "supp_fig5_cal-1.png"
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert "<svg" in (reports / "figures" / "supp_fig5_cal-1.svg").read_text()[:2000]
    page = (reports / "calibration" / "cal-1.html").read_text()
    # the page shows the very PNG the figure file holds (Supp. Fig. 5 rendered once)
    fig5 = re.search(r'alt="Supp. Fig. 5" src="data:image/png;base64,([^"]+)"', page)
    assert fig5 is not None and base64.b64decode(fig5.group(1)) == png.read_bytes()
    assert "ring2 sensor 3</b>: railed" in page
    assert 'class="badge bad"' in page
    assert "no previous calibration was looked up" in page


def test_drift_table_and_gamma_labels() -> None:
    now = {
        "sensors": [
            {
                "ring": "r",
                "module": 1,
                "slope_counts_per_pa": 0.61,
                "offset_counts": 2100.0,
                "r2": 0.99,
            }
        ]
    }
    before = {
        "sensors": [
            {
                "ring": "r",
                "module": 1,
                "slope_counts_per_pa": 0.60,
                "offset_counts": 2120.0,
                "r2": 0.98,
            }
        ]
    }
    d = drift_table(now, before)
    assert d["slope_change_pct"].item() == pytest.approx(100 * (0.61 / 0.60 - 1))
    assert d["offset_change_counts"].item() == pytest.approx(-20.0)
    assert d["status"].item() == "flagged"
    assert drift_table(now, now)["status"].item() == "ok"
    assert gamma_label(3.141592653589793 / 6) == "π/6"
    assert gamma_label(0.1) == "5.7°"


def test_bad_calibration_json_is_one_line_error(tmp_path: Path) -> None:
    bad = tmp_path / "x.json"
    bad.write_text('{"calibration": "x"}')
    r = CliRunner().invoke(
        main,
        [
            "calibration-report",
            str(bad),
            "--ingest",
            str(tmp_path),
            "--output",
            str(tmp_path / "x.html"),
        ],
    )
    assert r.exit_code == 2
    assert "not a calibration JSON" in r.output and len(r.output.strip().splitlines()) == 1


def test_silent_module_4_still_gives_a_page(tmp_path: Path) -> None:
    log = fx.build_cal_log(tmp_path, silent=("ring1", 4))
    camp = load_campaign(log.manifest, check_logs=False)
    cal = tmp_path / "processed" / "calibration" / "cal-1.json"
    write_json(cal, calibrate(log.ingest_dir, camp, "cal-1"))
    out = tmp_path / "reports" / "calibration" / "cal-1.html"
    args = ["calibration-report", str(cal), "--ingest", str(log.ingest_dir), "--output", str(out)]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    page = out.read_text()
    assert "ring1 sensor 4</b>: silent: no value in 100 % of hold samples" in page
    t2 = pd.read_csv(tmp_path / "reports" / "tables" / "supp_table2_cal-1.csv")
    row = t2[t2["sensor"] == 4]
    assert row["status"].item() == "failed" and pd.isna(row["slope_counts_per_pa"].item())
    assert (tmp_path / "reports" / "figures" / "supp_fig5_cal-1.png").stat().st_size > 1000


def test_one_verdict_per_module_everywhere(campaign: dict[str, Any]) -> None:
    """cal-2's ring-1 slopes drifted by 3 %: each of those modules 'needs a look' in the
    banner counts, the flag list, the Supp. Table 2 on the page and in its CSV, and the badge;
    headings are unique, no Markdown shows, and the page links back to the index."""
    manifest = str(campaign["root"] / "campaign.toml")
    r, out = _report(campaign, "cal-2", "--campaign", manifest)
    assert r.exit_code == 0, r.output
    page = out.read_text(encoding="utf-8")
    csv = pd.read_csv(out.parents[1] / "tables" / "supp_table2_cal-2.csv")
    assert csv["status"].tolist() == ["needs a look"] * 6
    t3 = pd.read_csv(out.parents[1] / "tables" / "supp_table3_cal-2.csv")
    assert set(t3["status"]) <= {"fine", "needs a look"}
    n_look = 6 + int((t3["status"] == "needs a look").sum())
    assert f"{12 - n_look} fine, {n_look} need a look, 0 failed" in page
    assert "Not before a look" in page
    table2 = page.split("Supplementary Table 2")[1].split("Supplementary Table 3")[0]
    assert table2.split("<table>")[1].count('class="badge warn">needs a look') == 6
    assert page.count("<li>") == n_look  # one line per module that needs a look
    assert re.search(r"<h1>Calibration <code>cal-2</code> <span class=\"badge warn\">", page)
    heads = re.findall(r"<h2>(.*?)</h2>", page)
    assert len(heads) == len(set(heads))
    text = re.sub(r"<[^>]+>", "", page.split("</style>")[1])
    assert "`" not in text and "**" not in text
    assert "<a href='../index.html'>" in page


def test_latency_and_lag_curve_are_shown_when_present(
    campaign: dict[str, Any], tmp_path: Path
) -> None:
    src = campaign["root"] / "processed" / "calibration" / "cal-1.json"
    doc = json.loads(src.read_text())
    lags = [i * 1e-3 for i in range(0, 81, 2)]
    doc["clock_offset_s"] = 0.037
    doc["clock_offset_se_s"] = 0.0005
    doc["clock_offset_curve"] = {
        "lag_s": lags,
        "residual_rms_pa": [5.0 + 2000.0 * (x - 0.037) ** 2 for x in lags],
    }
    cal = tmp_path / "cal-1.json"
    write_json(cal, doc)
    out = tmp_path / "reports" / "calibration" / "cal-1.html"
    args = ["calibration-report", str(cal), "--ingest", str(campaign["logs"]["cal-1"].ingest_dir)]
    r = CliRunner().invoke(main, [*args, "--output", str(out)])
    assert r.exit_code == 0, r.output
    page = out.read_text(encoding="utf-8")
    assert page.count("37.00 ± 0.50 ms") == 2  # banner and the latency section
    assert 'alt="residual against lag"' in page
    assert len(re.findall(r'src="data:image/png;base64,', page)) == 7  # + 2 histograms
    # without the keys: said so, no curve
    for key in [k for k in doc if k.startswith("clock_offset")]:
        del doc[key]
    write_json(cal, doc)
    r = CliRunner().invoke(main, [*args, "--output", str(out)])
    assert r.exit_code == 0, r.output
    page = out.read_text(encoding="utf-8")
    assert "carries no latency estimate" in page
    assert len(re.findall(r'src="data:image/png;base64,', page)) == 6


def test_pressure_unit_rings_show_gain_and_offset_in_pa() -> None:
    from pipeline.report.calibration_page import coefficient_table, reading_label

    sensor = {
        "ring": "r",
        "module": 1,
        "gamma_rad": 0.5,
        "slope_counts_per_pa": 0.01,
        "offset_counts": 1.5,
        "r2": 0.99,
        "status": "ok",
    }
    hpa = sensor | {"unit": "hPa", "slope_pa_per_pa": 1.0, "offset_pa": 150.0}
    tab = coefficient_table({"sensors": [hpa]}, "r")
    assert tab.loc[0, "gain_pa_per_pa"] == 1.0 and tab.loc[0, "offset_pa"] == 150.0
    assert "gain_pa_per_pa" not in coefficient_table({"sensors": [sensor]}, "r").columns
    assert reading_label(hpa) == "Reading [hPa]" and reading_label(sensor) == "ADC reading [counts]"


def test_hysteresis_widths_date_and_served_trials() -> None:
    from pipeline.report.calibration_page import (
        calibration_date,
        hysteresis_table,
        served_line,
    )

    doc = {
        "holds": [{"t_start_ns": 1_551_434_665_900_000_000}, {"t_start_ns": 1_551_434_700 * 10**9}],
        "sensors": [
            {
                "ring": "ring1",
                "module": 1,
                "gamma_rad": math.pi / 6,
                "hysteresis_width_pa": 34.8,
                "hysteresis_width_se_pa": 2.4,
            },
            {
                "ring": "ring1",
                "module": 2,
                "gamma_rad": math.pi / 2,
                "hysteresis_width_pa": None,
                "hysteresis_width_se_pa": None,
            },
            {"ring": "ring2", "module": 1, "gamma_rad": math.pi / 6, "hysteresis_width_pa": 20.0},
        ],
    }
    tab = hysteresis_table(doc, "ring1")
    assert tab["identified"].tolist() == ["yes", "not identified"]
    assert tab["width_pa"].iloc[0] == 34.8 and tab["width_se_pa"].iloc[0] == 2.4
    assert math.isnan(tab["width_pa"].iloc[1])
    assert calibration_date(doc) == "2019-03-01 10:04:25 UTC"
    assert calibration_date({"holds": []}) == "–"
    assert (
        served_line(["pid-high-1", "llff-high-1"]) == "Used by 2 trials: pid-high-1, llff-high-1."
    )
    assert "not known" in served_line(None) and "No trial" in served_line([])


def test_page_lists_the_trials_it_serves(campaign: dict[str, Any]) -> None:
    manifest = str(campaign["root"] / "campaign.toml")
    r, out = _report(campaign, "cal-1", "--campaign", manifest)
    assert r.exit_code == 0, r.output
    page = out.read_text(encoding="utf-8")
    assert "recorded <b>" in page and " UTC</b>" in page
    assert "No trial of the campaign uses it." in page  # the fixture manifest has no trials
    r, out = _report(campaign, "cal-1")
    assert "Which trials use it is not known here" in out.read_text(encoding="utf-8")


def test_residual_panels_share_a_scale_and_name_the_holds() -> None:
    import numpy as np

    from pipeline.report.calibration_page import ModulePoints, lag_figure, module_grid_figure

    ns = 1_000_000_000
    holds = [{"t_start_ns": (10 * h + 1) * ns, "t_end_ns": (10 * h + 9) * ns} for h in range(3)]
    sensors, points = [], {}
    for k, amp in ((1, 5.0), (2, 50.0)):
        sensors.append(
            {
                "ring": "ring1",
                "module": k,
                "gamma_rad": k * math.pi / 3,
                "r2": 0.99,
                "slope_counts_per_pa": 1.0,
                "offset_counts": 0.0,
                "residual_rms_counts": amp / 2,
                "status": "ok",
            }
        )
        t = np.linspace(1, 29, 300)
        dp = np.repeat([-100.0, 0.0, 100.0], 100)
        points[k] = ModulePoints(
            t, dp, dp + amp * np.sin(t), np.repeat(np.arange(3), 100).astype(np.int64)
        )
    doc = {"calibration": "cal-x", "holds": holds, "sensors": sensors}
    fig = module_grid_figure(doc, "ring1", points, None, 0)
    bottom = [ax for ax in fig.axes if ax.get_xlabel() == "Time [s]"]
    assert len(bottom) == 2 and bottom[0].get_ylim() == bottom[1].get_ylim()
    assert bottom[0].get_ylim()[1] >= 50.0  # the larger module sets the one scale
    for ax in bottom:
        assert sorted(t.get_text() for t in ax.texts) == ["1", "2", "3"]
        assert "[counts]" in (bottom[0].get_ylabel())
    lag = lag_figure(
        {
            "clock_offset_s": 0.03,
            "clock_offset_se_s": 0.01,
            "clock_offset_curve": {"lag_s": [0.0, 0.03, 0.06], "residual_rms_counts": [2, 1, 2]},
        }
    )
    assert lag is not None and lag.axes[0].get_ylabel() == "residual RMS [counts]"


def test_residual_histogram_is_a_density_in_pa() -> None:
    import numpy as np

    from pipeline.report.calibration_page import (
        ModulePoints,
        residual_histogram_figure,
        residuals_pa,
    )

    s = {
        "ring": "ring1",
        "module": 1,
        "gamma_rad": 0.5,
        "slope_counts_per_pa": 2.0,
        "offset_counts": 100.0,
    }
    dp = np.linspace(-500, 500, 2001)
    rng = np.random.default_rng(0)
    noise_counts = rng.normal(0, 4.0, dp.size)
    p = ModulePoints(
        np.arange(dp.size) * 0.01,
        dp,
        100 + 2 * dp + noise_counts,
        np.zeros(dp.size, dtype=np.int64),
    )
    np.testing.assert_allclose(residuals_pa(s, p), noise_counts / 2.0)
    fig = residual_histogram_figure({"calibration": "c", "sensors": [s]}, "ring1", {1: p})
    ax = fig.axes[0]
    assert "[Pa]" in ax.get_xlabel() and "[1/Pa]" in ax.get_ylabel()
    (patch,) = ax.patches
    # a density: the peak of 2 Pa normal residuals is 1 / (sqrt(2 pi) 2 Pa), whatever the bins
    peak = float(patch.get_xy()[:, 1].max())
    assert peak == pytest.approx(1 / (math.sqrt(2 * math.pi) * 2.0), rel=0.15)
    assert "RMS of all modules 2" in ax.get_title()


def test_a_width_not_identified_is_said_so_with_its_bound() -> None:
    from pipeline.report.calibration_page import width_text

    assert (
        width_text(
            {
                "hysteresis_width_status": "not identified",
                "hysteresis_width_bound_pa": 33.7,
                "hysteresis_width_pa": 0.0,
            }
        )
        == "not identified (< 34)"
    )
    assert (
        width_text(
            {
                "hysteresis_width_status": "identified",
                "hysteresis_width_pa": 23.14,
                "hysteresis_width_se_pa": 1.21,
            }
        )
        == "23.1 ± 1.2"
    )
    assert width_text({"hysteresis_width_pa": None}) == ""


def test_a_pa_ring_is_never_labelled_in_counts() -> None:
    """Issue 29 ("known and left"): the table headings, the line above them and the module
    grid's title of a ring logged in Pa say Pa; a counts ring's still say counts."""
    from pipeline.report.calibration_compare import PANELS
    from pipeline.report.calibration_page import HEADINGS, _html_table, coefficient_table
    from pipeline.report.units import in_unit, reading_word, ring_unit

    sensor = {
        "ring": "r",
        "module": 1,
        "gamma_rad": 0.5,
        "slope_counts_per_pa": 1.0,
        "offset_counts": 101325.0,
        "r2": 0.99,
        "status": "ok",
    }
    pa = sensor | {"unit": "Pa", "slope_pa_per_pa": 1.0, "offset_pa": 101325.0}
    tab = coefficient_table({"sensors": [pa]}, "r")
    page = _html_table(tab, {}, unit=ring_unit([pa], "r"))
    assert "counts" not in page
    assert "slope [Pa/Pa]" in page and "offset [Pa]" in page
    plain = _html_table(coefficient_table({"sensors": [sensor]}, "r"), {})
    assert "slope [counts/Pa]" in plain and "offset [counts]" in plain
    # every heading and panel label written for counts has a Pa form without the word
    for label in [*HEADINGS.values(), *(p[2] for p in PANELS)]:
        assert "counts" not in in_unit(label, "hPa"), label
    assert reading_word("Pa") == "readings [Pa]" and reading_word("counts") == "counts"
    # two rings in different units: neither unit claimed for both
    assert ring_unit([pa, sensor | {"ring": "q"}]) == "reading"
    assert ring_unit([pa, sensor | {"ring": "q"}], "q") == "counts"
