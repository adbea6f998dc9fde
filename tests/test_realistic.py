"""Acceptance on the realistic example campaign (issue 14 part A): clock offset, hysteresis
compensation and drift removal, each against the campaign's truth, each earning its place."""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from vehicle_truth import vehicle_fy

from pipeline.config import Campaign, load_campaign
from pipeline.estimation.forces import compute_forces, ring_pressures
from pipeline.sim.campaign import default_campaign, write_campaign
from pipeline.stages import dynamic as dyn
from pipeline.stages.calibrate import calibrate
from pipeline.stages.ingest import ingest_log

pytestmark = pytest.mark.slow  # the realistic example campaign end to end: `make test` runs it

TRIALS = ("pid-low-1", "llff-low-1", "pid-high-1", "llff-high-1")


@dataclass
class Run:
    raw: Path
    processed: Path
    campaign: Campaign
    cals: dict[str, dict[str, Any]]

    def truth(self, log: str) -> dict[str, Any]:
        return dict(json.loads((self.raw / "truth" / log / "summary.json").read_text()))


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Run:
    root = tmp_path_factory.mktemp("realistic")
    raw, processed = root / "raw", root / "processed"
    write_campaign(default_campaign(duration_scale=0.1, repeats=1), raw, seed=3)
    campaign = load_campaign(raw / "campaign.toml")
    cals: dict[str, dict[str, Any]] = {}
    for c in campaign.calibrations:
        ingest_log(c.log, campaign, processed / "ingest" / c.log.stem)
        cals[c.name] = calibrate(processed / "ingest" / c.log.stem, campaign, c.name)
        path = processed / "calibration" / f"{c.name}.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(cals[c.name]))
    for name in TRIALS:
        t = campaign.trial(name)
        ingest_log(t.log, campaign, processed / "ingest" / t.log.stem)
    return Run(raw, processed, campaign, cals)


@pytest.fixture(scope="module")
def cal_run(tmp_path_factory: pytest.TempPathFactory) -> Run:
    """The realistic default campaign's two calibrations (full-length holds and rotations)."""
    root = tmp_path_factory.mktemp("realistic-cal")
    raw, processed = root / "raw", root / "processed"
    write_campaign(replace(default_campaign(), trials=()), raw, seed=3)
    campaign = load_campaign(raw / "campaign.toml")
    cals = {}
    for c in campaign.calibrations:
        ingest_log(c.log, campaign, processed / "ingest" / c.log.stem)
        cals[c.name] = calibrate(processed / "ingest" / c.log.stem, campaign, c.name)
    return Run(raw, processed, campaign, cals)


def _clock_offset_error_s(run: Run, name: str) -> tuple[float, float]:
    """A calibration's clock-offset error against the truth and its stated SE [s]."""
    c = next(c for c in run.campaign.calibrations if c.name == name)
    doc = run.cals[name]
    truth = run.truth(c.log.stem)["clock_offset_mean_s"]
    return doc["clock_offset_s"] - truth, doc["clock_offset_se_s"]


@pytest.mark.xfail(
    strict=True,
    reason=(
        "measured on this campaign (full length, seed 3) after issue 24: cal-2's offset "
        "35.29 ms against the true 37.29 ms, -2.00 ms, SE 0.74 ms (0.35 ms before the widths "
        "were refitted in its jackknife). Not the widths (0.5 Pa high on average): with "
        "the truth's play taken out of the counts the offset is 35.31 ms, with the true "
        "widths 35.78 ms, with the play and the rotations' stirred flow taken out 37.31 ms "
        "(docs/calibration.md step 5)"
    ),
)
def test_cal_2_clock_offset_within_2_ms_or_2_se(cal_run: Run) -> None:
    err, se = _clock_offset_error_s(cal_run, "cal-2")
    assert abs(err) <= max(0.002, 2 * se), (err, se)


#: calibrations whose offset misses the bar, each in a strict xfail of its own (above)
CLOCK_OVER_BAR = ("cal-2",)


def test_clock_offset_is_recovered_within_2_ms_or_2_se(cal_run: Run) -> None:
    run = cal_run
    for c in run.campaign.calibrations:
        doc = run.cals[c.name]
        truth = run.truth(c.log.stem)["clock_offset_mean_s"]
        assert 0.01 < truth < 0.1  # the realistic campaign has a latency to find
        se = doc["clock_offset_se_s"]
        assert se is not None and 0 < se < 0.01
        err = abs(doc["clock_offset_s"] - truth)
        if c.name not in CLOCK_OVER_BAR:
            assert err <= max(0.002, 2 * se), (c.name, doc["clock_offset_s"], truth, se)
        curve = doc["clock_offset_curve"]
        assert len(curve["lag_s"]) == len(curve["residual_rms_counts"]) > 10


def test_hysteresis_widths_are_recovered(cal_run: Run) -> None:
    run = cal_run
    errs, n_ok = [], 0
    for c in run.campaign.calibrations:
        truth = {(s["ring"], s["module"]): s for s in run.truth(c.log.stem)["sensors"]}
        for s in run.cals[c.name]["sensors"]:
            t = truth[(s["ring"], s["module"])]["hysteresis_width_pa"]
            err = s["hysteresis_width_pa"] - t
            errs.append(err)
            n_ok += abs(err) <= max(6.0, 2 * (s["hysteresis_width_se_pa"] or 0.0))
    assert n_ok >= 0.9 * len(errs), errs
    assert abs(float(np.mean(errs))) < 3.0, errs  # no gross bias


def _forces_nrmse(run: Run, name: str, corr: dyn.Corrections) -> float:
    t = run.campaign.trial(name)
    calp = run.processed / "calibration" / f"{t.calibration}.json"
    rings, events = dyn.read_ingest(run.processed / "ingest" / t.log.stem, run.campaign)
    res = dyn.compute_dynamic(
        run.campaign, rings, dyn.read_calibration(calp), name, events, t.quiet_window_s, corr
    )
    f = compute_forces(
        run.campaign, [ring_pressures(res.table, r) for r in run.campaign.vehicle.rings], name
    ).table.to_frame()
    s = run.truth(t.log.stem)
    tt = f["t_ns"].to_numpy()
    truth = vehicle_fy(run.raw, t.log.stem, tt)  # the surface integral of the pressure
    m = (tt >= s["disturbance_start_ns"]) & (tt <= s["disturbance_end_ns"])
    err = f["fy_n"].to_numpy()[m] - truth[m]
    return float(np.sqrt(np.nanmean(err**2)) / np.sqrt(np.mean(truth[m] ** 2)))


#: trials over a bar, each in a strict xfail of its own (their other checks stay); none since
#: the weighted width fit (docs/calibration.md step 5, W3'): pid-low-1 0.262 -> 0.181,
#: pid-high-1's late error 0.530 / 0.623 Pa -> 0.341 / 0.878 Pa with / without the drift
FULL_OVER_BAR: tuple[str, ...] = ()
DRIFT_OVER_BAR: tuple[str, ...] = ()


def _corrections(run: Run, name: str) -> dyn.Corrections:
    """The trial's corrections with its calibration's clock offset applied."""
    t = run.campaign.trial(name)
    calp = run.processed / "calibration" / f"{t.calibration}.json"
    offset = json.loads(calp.read_text())["clock_offset_s"]
    corr = dyn.read_corrections(calp, run.campaign)
    return replace(corr, clock_offset_s=offset, clock_source="calibration")


def test_pid_low_1_with_every_correction_within_25_percent(run: Run) -> None:
    full = _forces_nrmse(run, "pid-low-1", _corrections(run, "pid-low-1"))
    assert full <= 0.25, full


def test_latency_and_hysteresis_corrections_each_earn_their_place(run: Run) -> None:
    """Vehicle-force NRMSE with every correction, and with the clock offset or the play
    compensation left out: each omission must cost at least half again the error.

    The clock offset is the calibration's estimate, applied here even where ``dynamic``'s
    rule leaves it out (within 2 se of zero): on this short campaign (seed 3) cal-1's is
    28 +- 21 ms (true 37 ms), a rotation-clustered SE of six short rotations; cal-2's
    (40 +- 5 ms) is applied by the rule itself."""
    applied = set()
    for name in TRIALS:
        t = run.campaign.trial(name)
        calp = run.processed / "calibration" / f"{t.calibration}.json"
        corr = dyn.read_corrections(calp, run.campaign)
        assert corr.widths_pa
        if corr.clock_source == "calibration":
            applied.add(t.calibration)
        offset = json.loads(calp.read_text())["clock_offset_s"]
        corr = replace(corr, clock_offset_s=offset, clock_source="calibration")
        full = _forces_nrmse(run, name, corr)
        no_clock = _forces_nrmse(run, name, replace(corr, clock_offset_s=0.0))
        no_hyst = _forces_nrmse(run, name, replace(corr, widths_pa={}))
        if name not in FULL_OVER_BAR:
            assert full <= 0.25, (name, full)
        assert no_clock >= 1.5 * full, (name, full, no_clock)
        assert no_hyst >= 1.5 * full, (name, full, no_hyst)
    assert applied, "no calibration's clock offset was applied by dynamic's rule"


def _late_error_pa(run: Run, name: str, corr: dyn.Corrections) -> float:
    """RMS over modules of the mean dynamic-pressure error from 10 s after the plate stops to
    the window after (a stretch neither window's mean uses) [Pa]."""
    t = run.campaign.trial(name)
    calp = run.processed / "calibration" / f"{t.calibration}.json"
    rings, events = dyn.read_ingest(run.processed / "ingest" / t.log.stem, run.campaign)
    res = dyn.compute_dynamic(
        run.campaign, rings, dyn.read_calibration(calp), name, events, t.quiet_window_s, corr
    )
    assert res.window_after is not None
    s = run.truth(t.log.stem)
    a, b = s["disturbance_end_ns"] + 10e9, s["quiet_window_after"]["t_start_ns"]
    errs = []
    whole = res.table.to_frame()
    for r in run.campaign.vehicle.ring_names:
        df = pd.read_parquet(run.raw / "truth" / t.log.stem / f"{r}.parquet")
        sel = (df["t_ns"] >= a) & (df["t_ns"] <= b)
        tab = whole[whole["ring"] == r]
        for k in range(1, 7):
            x = tab[tab["module"] == k]
            m = (x["t_ns"] >= a) & (x["t_ns"] <= b) & x["valid"]
            errs.append(x["dynamic_dp_pa"][m].mean() - df[f"m{k}_dynamic_pa"][sel].mean())
    return float(np.sqrt(np.mean(np.square(errs))))


def test_drift_correction_earns_its_place(run: Run) -> None:
    for name in TRIALS:
        t = run.campaign.trial(name)
        corr = dyn.read_corrections(
            run.processed / "calibration" / f"{t.calibration}.json", run.campaign
        )
        assert corr.drift == "linear"
        with_drift = _late_error_pa(run, name, corr)
        without = _late_error_pa(run, name, replace(corr, drift="none"))
        # the late error without drift removal is the drift plus what the compensation leaves
        # after the excursions (0.9-2.8 Pa with the sample-fit widths, docs/calibration.md
        # step 5; 2-6 Pa before); with it, within a count or so of zero (0.5-0.6 Pa)
        assert with_drift <= 2.0, (name, with_drift, without)
        if name not in DRIFT_OVER_BAR:
            assert with_drift <= 0.6 * without, (name, with_drift, without)


def test_pid_high_1_drift_removal_gains_40_percent(run: Run) -> None:
    t = run.campaign.trial("pid-high-1")
    corr = dyn.read_corrections(
        run.processed / "calibration" / f"{t.calibration}.json", run.campaign
    )
    with_drift = _late_error_pa(run, "pid-high-1", corr)
    without = _late_error_pa(run, "pid-high-1", replace(corr, drift="none"))
    assert with_drift <= 0.6 * without, (with_drift, without)


def test_manifest_clock_offset_overrides_the_calibration(run: Run) -> None:
    c = replace(run.campaign, processing=replace(run.campaign.processing, clock_offset_s=0.011))
    corr = dyn.read_corrections(run.processed / "calibration" / "cal-1.json", c)
    assert corr.clock_offset_s == 0.011 and corr.clock_source == "manifest"


def test_trial_clock_offset_check(run: Run) -> None:
    """Fast-moving trials get their own estimate and agree with the calibration's; slow ones
    are not estimated (their motion is driven by the very flow whose pressure biases it)."""
    for name in TRIALS:
        t = run.campaign.trial(name)
        calp = run.processed / "calibration" / f"{t.calibration}.json"
        corr = dyn.read_corrections(calp, run.campaign)
        ingest = run.processed / "ingest" / t.log.stem
        rings, _ = dyn.read_ingest(ingest, run.campaign)
        out = dyn.trial_clock_offset(
            ingest, run.campaign, rings, dyn.read_calibration(calp), corr, calp
        )
        if t.disturbance == "high":
            assert out["clock_offset_trial_s"] is not None
            assert out["clock_offset_disagrees"] is False, out
        else:
            assert out["clock_offset_trial_s"] is None


@pytest.mark.parametrize("error_s", [0.06, -0.06])
def test_trial_clock_offset_check_catches_a_60_ms_error(run: Run, error_s: float) -> None:
    """A calibration 60 ms late or early is caught in every fast trial, the rings together
    and each alone. Measured (seed 3): the trials read 51-64 ms against the true 37 ms, the
    flow's bias (docs/dynamic-forces.md "Trial clock check": their roll is the wave's damped
    response, so the wave's mode-1 pressure reads as a late clock for this vehicle, (L5)):
    36-48 ms early against the late calibration, beyond the early margin of 20 ms, and 71-84 ms
    late against the early one, beyond the late margin of 40 ms and inside the search."""
    for name in TRIALS:
        t = run.campaign.trial(name)
        if t.disturbance != "high":
            continue
        calp = run.processed / "calibration" / f"{t.calibration}.json"
        corr = dyn.read_corrections(calp, run.campaign)
        ingest = run.processed / "ingest" / t.log.stem
        rings, _ = dyn.read_ingest(ingest, run.campaign)
        # a calibration whose offset is 60 ms wrong (a resync since) is caught
        doc = json.loads(calp.read_text())
        doc["clock_offset_s"] += error_s
        bad = calp.with_name("wrong-clock.json")
        bad.write_text(json.dumps(doc))
        wrong = replace(corr, clock_offset_s=doc["clock_offset_s"])
        out = dyn.trial_clock_offset(
            ingest, run.campaign, rings, dyn.read_calibration(bad), wrong, bad
        )
        assert out["clock_offset_disagrees"] is True, out
        assert out["clock_offset_trial_at_edge"] is False, out
        assert all(r["disagrees"] for r in out["clock_offset_trial_rings"].values()), out
        assert out["warnings"]


def test_dynamic_in_parts_equals_the_whole_with_the_trial_clock_check(
    run: Run, tmp_path: Path
) -> None:
    """The long-trial path (ring by ring, in parts, each moved ring's attitude dropped) on the
    realistic trials, whose clock checks run on the counts it keeps: the same table bits and a
    byte-identical sidecar (docs/dynamic-forces.md 2.4)."""
    import pyarrow.parquet as pq

    for name in TRIALS:
        t = run.campaign.trial(name)
        calp = run.processed / "calibration" / f"{t.calibration}.json"
        ingest = run.processed / "ingest" / t.log.stem
        outs = [tmp_path / kind / f"{name}.parquet" for kind in ("whole", "parts")]
        dyn.run_dynamic(ingest, run.raw, calp, outs[0], name)
        dyn.run_dynamic(ingest, run.raw, calp, outs[1], name, chunk_samples=777, whole_samples=0)
        sides = [dyn.offsets_path(o).read_bytes() for o in outs]
        assert sides[0] == sides[1], name
        if t.disturbance == "high":  # the check ran, on what the parts path kept
            assert json.loads(sides[1])["clock_offset_trial_s"] is not None
        whole, parts = (pq.read_table(o) for o in outs)
        assert pq.ParquetFile(outs[1]).metadata.num_row_groups > 2
        for col in whole.column_names:
            a = whole.column(col).to_numpy(zero_copy_only=False)
            b = parts.column(col).to_numpy(zero_copy_only=False)
            if a.dtype.kind == "f":
                a, b = a.view(np.uint64), b.view(np.uint64)
            np.testing.assert_array_equal(a, b, err_msg=f"{name} {col}")
