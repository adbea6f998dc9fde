"""Calibration stage: accuracy against the generating truth, flags, failures and errors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from calib_fixtures import CalLog, build_cal_log, write_manifest
from click.testing import CliRunner

from pipeline.cli import main
from pipeline.config import load_campaign
from pipeline.errors import CalibrationError
from pipeline.estimation import latency
from pipeline.estimation.hysteresis_fit import compensated_counts
from pipeline.physics import hysteresis as hy
from pipeline.physics.hold_fit import fit_hold_line, hold_means
from pipeline.stages.calibrate import DIRECTION_DELTA_PA, calibrate, compensation_shifts

#: Accuracy target of issue 5 (checked on the example campaign by the lead).
SLOPE_REL_TOL = 0.005
OFFSET_TOL_COUNTS = 2.0


def _run(log: CalLog, name: str = "cal-1", manifest: Path | None = None) -> dict:  # type: ignore[type-arg]
    return calibrate(
        log.ingest_dir, load_campaign(manifest or log.manifest, check_logs=False), name
    )


def _errors(doc: dict, log: CalLog) -> tuple[np.ndarray, np.ndarray]:  # type: ignore[type-arg]
    rel, off = [], []
    for s in doc["sensors"]:
        k = s["module"] - 1
        rel.append(s["slope_counts_per_pa"] / log.slopes[s["ring"]][k] - 1)
        off.append(s["offset_counts"] - log.offsets[s["ring"]][k])
    return np.array(rel), np.array(off)


def test_accuracy_without_events(cal_log: CalLog) -> None:
    doc = _run(cal_log)
    assert doc["hold_source"] == "detected" and len(doc["holds"]) == 7
    assert len(doc["sensors"]) == 12
    rel, off = _errors(doc, cal_log)
    assert np.abs(rel).max() < SLOPE_REL_TOL
    assert np.abs(off).max() < OFFSET_TOL_COUNTS
    for s in doc["sensors"]:
        assert s["status"] == "ok" and not s["failed"] and not s["flags"]
        assert s["n_holds"] == 7
        # ADC noise of 3 counts plus quantisation (1/12 count^2)
        assert s["residual_rms_counts"] == pytest.approx(math.sqrt(9 + 1 / 12), rel=0.1)
        assert s["residual_rms_pa"] == pytest.approx(
            s["residual_rms_counts"] / s["slope_counts_per_pa"]
        )
        assert 0 < s["slope_se"] < 1e-3 and 0 < s["offset_se"] < 0.2
        assert s["n_samples"] > 7 * 8 * 200
        assert s["r2"] > 0.999
    r2 = [s["r2"] for s in doc["sensors"]]
    assert doc["r2_mean"] == pytest.approx(np.mean(r2))
    assert doc["r2_std"] == pytest.approx(np.std(r2))
    assert doc["log"] == "calibration_1.mcap" and doc["input_sha256"] == "ab" * 32


@pytest.mark.parametrize("events", ["hold", "pairs"])
def test_accuracy_with_events(tmp_path: Path, events: str) -> None:
    log = build_cal_log(tmp_path, seed=5, events=events, extra_pause=True)
    doc = _run(log)
    assert doc["hold_source"] == "events" and len(doc["holds"]) == 7
    rel, off = _errors(doc, log)
    assert np.abs(rel).max() < SLOPE_REL_TOL
    assert np.abs(off).max() < OFFSET_TOL_COUNTS


def test_settle_trim_protects_against_residual_flow(tmp_path: Path) -> None:
    # a strong, slowly decaying residual flow after every rotation
    log = build_cal_log(tmp_path, seed=11, flow_pa=150.0, flow_tau_s=0.8)
    rel, off = _errors(_run(log), log)
    assert np.abs(rel).max() < SLOPE_REL_TOL
    assert np.abs(off).max() < OFFSET_TOL_COUNTS
    # without the trim the same data miss the target: the trim is what does it
    manifest = tmp_path / "no_trim.toml"
    manifest.write_text(
        log.manifest.read_text() + "\n[processing]\nhold_settle_s = 0.0\n", encoding="utf-8"
    )
    rel0, off0 = _errors(_run(log, manifest=manifest), log)
    assert np.abs(off0).max() > OFFSET_TOL_COUNTS or np.abs(rel0).max() > SLOPE_REL_TOL


def test_railed_module_failed_and_excluded(tmp_path: Path) -> None:
    log = build_cal_log(tmp_path, rail=("ring2", 3))
    doc = _run(log)
    bad = [s for s in doc["sensors"] if s["failed"]]
    assert [(s["ring"], s["module"]) for s in bad] == [("ring2", 3)]
    assert bad[0]["status"] == "failed" and "railed" in bad[0]["flags"][0]
    assert doc["n_failed"] == 1
    good = [s["r2"] for s in doc["sensors"] if not s["failed"]]
    assert doc["r2_mean"] == pytest.approx(np.mean(good))
    # the rail codes themselves never enter a fit
    assert bad[0]["n_samples"] < doc["sensors"][0]["n_samples"]


def test_silent_module_failed(tmp_path: Path) -> None:
    log = build_cal_log(tmp_path, silent=("ring1", 5))
    doc = _run(log)
    s = next(s for s in doc["sensors"] if (s["ring"], s["module"]) == ("ring1", 5))
    assert s["failed"] and s["slope_counts_per_pa"] is None and s["n_samples"] == 0
    assert any("silent" in f for f in s["flags"])
    json.dumps(doc, allow_nan=False)  # no NaN leaks into the JSON


def test_too_few_holds_is_an_error_naming_the_log(tmp_path: Path) -> None:
    log = build_cal_log(tmp_path, roll_deg=(-40.0, 40.0, -40.0), pitch_deg=(0.0, 0.0, 0.5))
    with pytest.raises(
        CalibrationError, match=r"calibration_1\.mcap: only 2 distinct static holds"
    ):
        _run(log)


def test_too_small_dp_spread_is_an_error(tmp_path: Path) -> None:
    log = build_cal_log(tmp_path, roll_deg=(-3.0, 0.0, 3.0), pitch_deg=(0.0, 4.0, 0.0))
    with pytest.raises(CalibrationError, match=r"calibration_1\.mcap: ring1 module 1: static dP"):
        _run(log)


def test_manifest_geometry_mismatch(tmp_path: Path, cal_log: CalLog) -> None:
    five = write_manifest(tmp_path / "five.toml", n_modules=5)
    with pytest.raises(
        CalibrationError, match="has 6 modules but the manifest gives ring 'ring1' 5"
    ):
        _run(cal_log, manifest=five)
    with pytest.raises(CalibrationError, match="calibration 'cal-2' of the manifest is of log"):
        _run(cal_log, name="cal-2")  # the ingest folder is of calibration_1
    other = write_manifest(tmp_path / "other.toml", rings=("ring1", "ring3"))
    with pytest.raises(CalibrationError, match="ring 'ring3' has no ring3.parquet"):
        _run(cal_log, manifest=other)


def test_flags_for_threshold_and_slope_band(tmp_path: Path, cal_log: CalLog) -> None:
    manifest = tmp_path / "strict.toml"
    manifest.write_text(
        cal_log.manifest.read_text()
        + "\n[processing]\nr2_threshold = 0.99985\nslope_band_counts_per_pa = [0.1, 0.6]\n",
        encoding="utf-8",
    )
    doc = _run(cal_log, manifest=manifest)
    by = {(s["ring"], s["module"]): s for s in doc["sensors"]}
    low_r2 = {k for k, s in by.items() if s["r2"] < 0.99985}
    assert low_r2  # modules 2 and 5 see the smallest dP spread
    for k, s in by.items():
        assert any("below the threshold" in f for f in s["flags"]) == (k in low_r2)
        out = s["slope_counts_per_pa"] > 0.6
        assert any("outside the plausible band" in f for f in s["flags"]) == out
        assert s["status"] == ("flagged" if out or k in low_r2 else "ok")
        assert not s["failed"]


def test_cli_writes_deterministic_json_and_reports_errors(tmp_path: Path, cal_log: CalLog) -> None:
    out = tmp_path / "processed" / "calibration" / "cal-1.json"
    args = ["calibrate", str(cal_log.ingest_dir), "--campaign", str(cal_log.manifest)]
    args += ["--name", "cal-1", "--output", str(out)]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    first = out.read_bytes()
    doc = json.loads(first)
    assert doc["calibration"] == "cal-1" and len(doc["sensors"]) == 12
    assert CliRunner().invoke(main, args).exit_code == 0
    assert out.read_bytes() == first
    bad = CliRunner().invoke(main, args[:4] + ["--name", "nope", "--output", str(out)])
    assert bad.exit_code == 2
    assert "no calibration named 'nope'" in bad.output and "Traceback" not in bad.output


def test_ingest_reported_stuck_module_is_failed_but_dropouts_are_not(tmp_path: Path) -> None:
    log = build_cal_log(tmp_path)
    meta_path = log.ingest_dir / "ingest.json"
    meta = json.loads(meta_path.read_text())
    t0, t1 = log.hold_windows_ns[0]
    meta["failures"] = [
        {"ring": "ring1", "module": 2, "kind": "stuck", "t_start_ns": t0, "t_end_ns": t1},
        {"ring": "ring1", "module": 4, "kind": "silent", "t_start_ns": t0, "t_end_ns": t0 + 10},
    ]
    meta_path.write_text(json.dumps(meta))
    doc = _run(log)
    failed = [(s["ring"], s["module"]) for s in doc["sensors"] if s["failed"]]
    assert failed == [("ring1", 2)]
    assert "ingest reported the module stuck" in doc["sensors"][1]["flags"]


def test_occasional_dropouts_are_dropped_not_failed(tmp_path: Path) -> None:
    log = build_cal_log(tmp_path)
    p = log.ingest_dir / "ring1.parquet"
    df = pd.read_parquet(p)
    rng = np.random.default_rng(0)
    df.loc[rng.random(len(df)) < 0.05, "m6_counts"] = np.nan
    df.to_parquet(p, index=False)
    doc = _run(log)
    s = doc["sensors"][5]
    assert (s["ring"], s["module"]) == ("ring1", 6)
    assert not s["failed"] and s["status"] == "flagged"
    assert "without a value were left out of the fit" in s["flags"][0]
    assert abs(s["slope_counts_per_pa"] / log.slopes["ring1"][5] - 1) < SLOPE_REL_TOL


def test_pressure_unit_rings_fit_in_their_unit_with_pa_keys(
    tmp_path: Path, cal_log: CalLog
) -> None:
    """The same holds logged by a driver in hPa (negative values, nothing near a rail): the
    fit is in hPa, the Pa keys carry the gain and offset in pascals, and the slope band is
    checked on the gain in Pa/Pa (0.01 hPa/Pa alone would be out of band)."""
    import shutil

    nominal = 0.6  # counts/Pa of the pretend driver
    ingest = tmp_path / "ingest"
    shutil.copytree(cal_log.ingest_dir, ingest)
    for ring in ("ring1", "ring2"):
        p = ingest / f"{ring}.parquet"
        df = pd.read_parquet(p)
        cols = [c for c in df.columns if c.endswith("_counts")]
        df[cols] = (df[cols] - 2048.0) / nominal / 100.0  # hPa
        df.to_parquet(p)
    manifest = tmp_path / "campaign.toml"
    manifest.write_text(
        cal_log.manifest.read_text()
        + "".join(f'\n[topics.fields.rings.{r}]\nunit = "hPa"\n' for r in ("ring1", "ring2"))
    )
    doc = calibrate(ingest, load_campaign(manifest, check_logs=False), "cal-1")
    assert len(doc["sensors"]) == 12
    for s in doc["sensors"]:
        k = s["module"] - 1
        gain = cal_log.slopes[s["ring"]][k] / nominal
        offset = (cal_log.offsets[s["ring"]][k] - 2048.0) / nominal
        assert s["unit"] == "hPa" and s["status"] == "ok" and not s["flags"], s["flags"]
        assert s["slope_pa_per_pa"] == pytest.approx(100 * s["slope_counts_per_pa"])
        assert abs(s["slope_pa_per_pa"] / gain - 1) < SLOPE_REL_TOL
        assert abs(s["offset_pa"] - offset) < OFFSET_TOL_COUNTS / nominal


def _play_campaign(rng: np.random.Generator, n: int, slope: float = 2.0) -> tuple[np.ndarray, ...]:
    """``n`` one-module calibrations in columns: seven holds at random static dP levels
    (the first the relaxed start at 0 Pa), 6 s holds at 50 Hz of which the last 4 s are
    used, 1 s ramps between them, true loop widths of 60-150 Pa (play weight 1/2), a
    hold-level scatter of 1 count and 1 count of white noise; counts = 2000 + slope m."""
    n_h, n_hold, n_ramp = 7, 300, 50
    levels = rng.uniform(-600.0, 600.0, (n_h, n))
    levels[0] = 0.0
    x_parts, i_parts = [], []
    for h in range(n_h):
        if h:
            x_parts.append(np.linspace(levels[h - 1], levels[h], n_ramp + 2)[1:-1])
            i_parts.append(np.full(n_ramp, -1))
        x_parts.append(np.repeat(levels[h][None, :], n_hold, axis=0))
        i_parts.append(np.r_[np.full(100, -1), np.full(n_hold - 100, h)])
    x, idx = np.concatenate(x_parts), np.concatenate(i_parts)
    w_true = rng.uniform(60.0, 150.0, n)
    scatter = rng.normal(0.0, 1.0, (n_h, n))
    y = 2000.0 + slope * hy.reading(x, w_true, hy.PLAY_WEIGHT) + rng.normal(0.0, 1.0, x.shape)
    y += np.where(idx[:, None] >= 0, scatter[np.maximum(idx, 0)], 0.0)
    direction = np.zeros((n_h, n))
    for h in range(1, n_h):  # the 10 Pa rule of approach_directions along the ramps
        step = levels[h] - levels[h - 1]
        direction[h] = np.where(np.abs(step) > DIRECTION_DELTA_PA, np.sign(step), direction[h - 1])
    return levels, y, idx, w_true, direction


def test_the_play_compensations_error_enters_the_slope_and_offset_se() -> None:
    """A Monte Carlo of 200 calibrations whose loop widths are mis-set by a known spread
    (N(0, 6 Pa) around the true 60-150 Pa): the counts compensated with the wrong width, the
    hold line fitted with its direction column. Where a rotation moves the module by less
    than the width the play is not engaged as the direction says, the width error is not
    the direction column's and the hold jackknife cannot see it (common to all holds):
    without (J2) the slope's +-2 se held 0.84 (measured, 300 calibrations: +-1 se 0.56);
    with the compensation's term from :func:`compensation_shifts` 0.95 (0.70)."""
    rng = np.random.default_rng(3)
    n, sigma_w, slope = 200, 6.0, 2.0
    levels, y, idx, w_true, direction = _play_campaign(rng, n, slope)
    w_hat = w_true + rng.normal(0.0, sigma_w, n)
    s = np.full(n, slope)
    comp = compensated_counts(y, w_hat, s, hy.PLAY_WEIGHT, latency.SMOOTH_FULL)
    steps, var = np.full(n, sigma_w), np.full(n, sigma_w**2)
    u = compensation_shifts(y, y, np.zeros(y.shape, bool), idx, 7, w_hat, s, steps, var)
    z = []
    for k in range(n):
        m = hold_means(comp[:, k], idx, 7)
        for shifts in (None, u[k][None, :]):
            f = fit_hold_line(levels[:, k], m.mean, m.se, direction[:, k], None, shifts)
            z.append([(f.slope - slope) / f.slope_se, (f.offset - 2000.0) / f.offset_se])
    az = np.abs(np.array(z)).reshape(n, 2, 2)  # calibration, without/with, slope/offset
    c1, c2 = (az < 1).mean(axis=0), (az < 2).mean(axis=0)
    assert c2[0, 0] < 0.90, (c1, c2)  # without (J2) the slope is over-confident
    assert 0.91 <= c2[1, 0] <= 0.98 and 0.60 <= c1[1, 0] <= 0.78, (c1, c2)
    assert 0.91 <= c2[1, 1] <= 0.99, (c1, c2)


def test_compensation_shifts_are_the_directions_where_the_play_is_engaged() -> None:
    """Every rotation far larger than the width: each compensated hold mean moves by
    s d_h / 2 per Pa of width (the play engaged, (H4) with weight 1/2), the relaxed start
    not at all, so the shift is the direction column and the line's slope takes none of it."""
    n_h = 5
    levels = np.array([0.0, 500.0, -400.0, 450.0, -500.0])
    ramps = [np.linspace(a, b, 100) for a, b in zip(levels[:-1], levels[1:], strict=True)]
    x = np.concatenate([np.full(200, levels[0])] + [np.r_[r, np.full(200, r[-1])] for r in ramps])
    idx = np.concatenate(
        [np.full(200, 0)] + [np.r_[np.full(150, -1), np.full(150, h)] for h in range(1, n_h)]
    )
    x = x[:, None]
    y = 2000.0 + 2.0 * hy.reading(x, [40.0], hy.PLAY_WEIGHT)
    one = np.ones(1)
    u = compensation_shifts(y, y, np.zeros(y.shape, bool), idx, n_h, [40.0], 2.0 * one, one, one)
    assert u[0] == pytest.approx([0.0, 1.0, -1.0, 1.0, -1.0], abs=1e-9)
    ybar = hold_means(y[:, 0], idx, n_h).mean
    f = fit_hold_line(levels, ybar, np.ones(n_h), direction=[0, 1, -1, 1, -1], hold_shifts=u)
    # noiseless: the jackknife gives ~0, and the eta column takes all of the width's term
    assert f.slope_se < 1e-9 and f.offset_se < 1e-6
    assert f.hysteresis_se == pytest.approx(1.0, rel=1e-6)
    plain = fit_hold_line(levels, ybar, np.ones(n_h), hold_shifts=u)  # no direction column
    assert plain.offset_se > 0.1
