"""Trial metrics against a synthetic trajectory, plate sine and forces of known value.

The synthetic inputs are built here, directly in the agreed formats (docs/contracts.md): a small
campaign (two rings of six modules) whose trials have a known sway trajectory, a known plate
sine and known forces, so the metrics (and the MCAP export, tests/stages/test_export_mcap.py,
which imports these fixtures) are checked against numbers fixed here rather than against
another stage's output. They live in this module, not in a conftest.py, so they cannot collide
with other branches' fixtures.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.cli import main
from pipeline.config import load_campaign
from pipeline.errors import StageError
from pipeline.estimation.trial_metrics import (
    comparison_table,
    improvement_pct,
    iso_utc,
    plate_cycles,
    tracking_error,
)
from pipeline.stages.trials import FLOW_SUMMARY as FLOW_SUMMARY_COLUMNS
from pipeline.stages.trials import TrialInputs, analyse_trial, run_trials

RINGS = ("ring1", "ring2")
GAMMA = [math.pi / 6 * (2 * k + 1) for k in range(6)]
NS = 1_000_000_000


def manifest_text(trials: list[tuple[str, str, str]]) -> str:
    """A campaign.toml with the default hull and the given (name, controller, disturbance)."""
    rings = "".join(
        f"""
[[vehicle.rings]]
name = "{r}"
segment_length_m = 0.56
port_separation_rad = {math.pi / 3!r}
module_angles_rad = {GAMMA!r}
"""
        for r in RINGS
    )
    text = f"""name = "test-campaign"

[vehicle]
radius_m = 0.1
length_m = 1.12
{rings}
[[calibration]]
name = "cal-1"
log = "calibration_1.mcap"
"""
    for name, controller, disturbance in trials:
        text += f"""
[[trial]]
name = "{name}"
log = "{name}.mcap"
calibration = "cal-1"
controller = "{controller}"
disturbance = "{disturbance}"
"""
    return text


@dataclass
class TrialSpec:
    """Known truth of one synthetic trial.

    Attributes:
        name, controller, disturbance: manifest labels.
        setpoint_m: controller setpoint (None = no controller stream, passive).
        rest_m: sway position while quiet [m].
        error_amp_m: amplitude of the sine sway error during the disturbance [m].
        error_freq_hz: frequency of that sine [Hz].
        plate_freq_hz, plate_amp_m: the plate sine during the disturbance.
        plate_off_s: time the plate stops [s from the log start] (None: runs to the end).
        fy_amp_n: amplitude of the dynamic sway force sine [N].
        static_fy_n: constant static sway force [N].
        events: optional (label, time [s]) events.
    """

    name: str
    controller: str = "pid"
    disturbance: str = "low"
    setpoint_m: float | None = 0.3
    rest_m: float = 0.3
    error_amp_m: float = 0.02
    error_freq_hz: float = 0.5
    plate_freq_hz: float = 0.7
    plate_amp_m: float = 0.05
    plate_off_s: float | None = None
    fy_amp_n: float = 4.0
    static_fy_n: float = -12.0
    events: list[tuple[str, float]] = field(default_factory=list)


DURATION_S = 30.0
QUIET_S = (0.5, 5.0)
RING_HZ = 100.0
PLATE_HZ = 80.0
POSE_HZ = 120.0


def write_trial(processed: Path, spec: TrialSpec, rng: np.random.Generator) -> None:
    """Write ingest/, dynamic/ and forces/ outputs of one synthetic trial."""
    t0 = 10 * NS
    t = t0 + np.round(np.arange(0.0, DURATION_S, 1.0 / RING_HZ) * NS).astype(np.int64)
    ts = (t - t0) * 1e-9
    dist = ts > QUIET_S[1]
    y = np.full(ts.size, spec.rest_m)
    y[dist] += spec.error_amp_m * np.sin(2 * np.pi * spec.error_freq_hz * (ts[dist] - QUIET_S[1]))
    ing = processed / "ingest" / spec.name
    ing.mkdir(parents=True, exist_ok=True)

    n = ts.size
    base = {
        "t_ns": t,
        "pose_valid": np.ones(n, dtype=bool),
        "x_m": np.zeros(n),
        "y_m": y,
        "z_m": np.zeros(n),
        "qx": np.zeros(n),
        "qy": np.zeros(n),
        "qz": np.zeros(n),
        "qw": np.ones(n),
        "gx": np.zeros(n),
        "gy": np.zeros(n),
        "gz": np.ones(n),
        "roll_rad": np.zeros(n),
        "pitch_rad": np.zeros(n),
        "plate_position_m": np.zeros(n),
        "plate_valid": np.ones(n, dtype=bool),
        "controller_mode": ["" if spec.setpoint_m is None else spec.controller] * n,
        "setpoint_y_m": np.full(n, np.nan if spec.setpoint_m is None else spec.setpoint_m),
        "command_force_n": np.zeros(n),
    }
    aligned = pd.concat([pd.DataFrame({"ring": r, **base}) for r in RINGS], ignore_index=True)
    aligned.to_parquet(ing / "aligned.parquet")

    tp = t0 + np.round(np.arange(0.0, DURATION_S, 1.0 / PLATE_HZ) * NS).astype(np.int64)
    tps = (tp - t0) * 1e-9
    px = 0.1 + 2e-4 * rng.standard_normal(tp.size)
    on = (tps > QUIET_S[1]) & (tps < (spec.plate_off_s or np.inf))
    px[on] += spec.plate_amp_m * np.sin(2 * np.pi * spec.plate_freq_hz * (tps[on] - QUIET_S[1]))
    pd.DataFrame({"t_ns": tp, "position_m": px}).to_parquet(ing / "plate.parquet")

    tq = t0 + np.round(np.arange(0.0, DURATION_S, 1.0 / POSE_HZ) * NS).astype(np.int64)
    tqs = (tq - t0) * 1e-9
    roll = 0.2 * np.sin(2 * np.pi * 0.1 * tqs)
    pd.DataFrame(
        {
            "t_ns": tq,
            "frame_id": "world",
            "x_m": 0.01 * tqs,
            "y_m": np.interp(tq, t, y),
            "z_m": np.zeros(tq.size),
            "qx": np.sin(roll / 2),
            "qy": np.zeros(tq.size),
            "qz": np.zeros(tq.size),
            "qw": np.cos(roll / 2),
        }
    ).to_parquet(ing / "pose.parquet")

    if spec.events:
        pd.DataFrame(
            {
                "t_ns": [t0 + round(s * NS) for _, s in spec.events],
                "label": [lab for lab, _ in spec.events],
            }
        ).to_parquet(ing / "events.parquet")

    dyn = processed / "dynamic"
    dyn.mkdir(parents=True, exist_ok=True)
    (dyn / f"{spec.name}.offsets.json").write_text(
        json.dumps(
            {
                "t_start_ns": t0 + round(QUIET_S[0] * NS),
                "t_end_ns": t0 + round(QUIET_S[1] * NS),
                "source": "detected",
                "offsets": [],
            }
        )
    )
    rows = []
    for r in RINGS:
        for k, g in enumerate(GAMMA, start=1):
            dp = 3.0 * np.sin(2 * np.pi * 0.7 * ts + k) + rng.standard_normal(n)
            valid = np.ones(n, dtype=bool)
            if r == "ring2" and k == 3:
                valid[::7] = False
                dp[::7] = np.nan
            rows.append(
                pd.DataFrame(
                    {
                        "t_ns": t,
                        "ring": r,
                        "module": k,
                        "gamma_rad": g,
                        "counts": 2000.0 + dp,
                        "dp_pa": dp,
                        "static_dp_pa": np.zeros(n),
                        "offset_pa": np.zeros(n),
                        "dynamic_dp_pa": dp,
                        "valid": valid,
                        "failure": np.where(valid, "", "silent"),
                    }
                )
            )
    pd.concat(rows, ignore_index=True).sort_values(["t_ns", "ring", "module"]).to_parquet(
        dyn / f"{spec.name}.parquet", index=False
    )

    fr = processed / "forces"
    fr.mkdir(parents=True, exist_ok=True)
    fy = np.where(dist, spec.fy_amp_n * np.sin(2 * np.pi * 0.7 * (ts - QUIET_S[1])), 0.0)
    forces = {"t_ns": t}
    for r in RINGS:
        forces[f"{r}_fy_n"] = fy / 2
        forces[f"{r}_fz_n"] = -fy / 4
        forces[f"{r}_rank"] = np.full(n, 6)
        forces[f"{r}_n_modes"] = np.full(n, 3)
        forces[f"{r}_n_valid"] = np.full(n, 6)
    forces.update(
        {
            "fy_n": fy,
            "fz_n": -fy / 2,
            "static_fy_n": np.full(n, spec.static_fy_n),
            "static_fz_n": np.full(n, 300.0),
        }
    )
    pd.DataFrame(forces).to_parquet(fr / f"{spec.name}.parquet", index=False)


@dataclass
class SynthCampaign:
    """Paths of a synthetic campaign and the truth of its trials."""

    manifest: Path
    processed: Path
    reports: Path
    specs: dict[str, TrialSpec]


@pytest.fixture
def spec() -> type[TrialSpec]:
    """The :class:`TrialSpec` record (fixtures avoid importing conftest as a module)."""
    return TrialSpec


def build_campaign(root: Path, specs: list[TrialSpec]) -> SynthCampaign:
    """Write a manifest (with placeholder log files) and the processed inputs under ``root``."""
    raw = root / "raw"
    raw.mkdir(exist_ok=True)
    (raw / "calibration_1.mcap").write_bytes(b"cal")
    for s in specs:
        (raw / f"{s.name}.mcap").write_bytes(s.name.encode())
    manifest = raw / "campaign.toml"
    manifest.write_text(manifest_text([(s.name, s.controller, s.disturbance) for s in specs]))
    processed = root / "processed"
    rng = np.random.default_rng(7)
    for s in specs:
        write_trial(processed, s, rng)
    return SynthCampaign(manifest, processed, root / "reports", {s.name: s for s in specs})


@pytest.fixture
def make_campaign(tmp_path: Path) -> Callable[[list[TrialSpec]], SynthCampaign]:
    """Factory fixture over :func:`build_campaign` in the test's temporary folder."""
    return lambda specs: build_campaign(tmp_path, specs)


D = 0.2  # hull diameter of the test campaign [m]
QUIET_END_S = QUIET_S[1]


def _metrics(sc, name):  # type: ignore[no-untyped-def]
    c = load_campaign(sc.manifest)
    tr = c.trial(name)
    return analyse_trial(c, tr, TrialInputs.locate(c, tr, sc.processed))


def _int_abs_sin(f_hz: float, t_s: float) -> float:
    """Closed form of int_0^t |sin(2 pi f t')| dt'."""
    w, half = 2 * math.pi * f_hz, 0.5 / f_hz
    n = math.floor(t_s / half)
    return (2 / w) * n + (1 - math.cos(w * (t_s - n * half))) / w


def _mean_abs_sin(f_hz: float, t_s: float, t0_s: float = 0.0) -> float:
    """Closed form of (1/(T - t0)) int_t0^T |sin(2 pi f t)| dt."""
    return (_int_abs_sin(f_hz, t_s) - _int_abs_sin(f_hz, t0_s)) / (t_s - t0_s)


def _rms_sin(f_hz: float, t_s: float, t0_s: float = 0.0) -> float:
    """Closed form of sqrt((1/(T - t0)) int_t0^T sin^2(2 pi f t) dt)."""
    w = 2 * math.pi * f_hz

    def integral(t: float) -> float:
        return t / 2 - math.sin(2 * w * t) / (4 * w)

    return math.sqrt((integral(t_s) - integral(t0_s)) / (t_s - t0_s))


def test_tracking_error_and_forces_of_known_trajectory(make_campaign, spec) -> None:  # type: ignore[no-untyped-def]
    sc = make_campaign([spec("pid-low-1", error_amp_m=0.02, plate_off_s=25.0)])
    m = _metrics(sc, "pid-low-1")
    assert m.reference == "setpoint"
    # the window is the plate's motion (one rule for every controller, docs/reports.md): the
    # plate (0.7 Hz sine from the quiet end) first leaves its +-h band (h = 25 % of its
    # half-range) a quarter-band phase after the quiet end, and last leaves it < 0.1 s
    # before it stops at 25 s
    assert m.window.source == "plate_start..plate_stop"
    start_s = (m.window.t_start_ns - 10 * NS) * 1e-9 - QUIET_END_S
    assert start_s == pytest.approx(math.asin(0.25) / (2 * math.pi * 0.7), abs=0.011)
    end_s = (m.window.t_end_ns - 10 * NS) * 1e-9
    assert 24.9 < end_s < 25.0
    span = end_s - QUIET_END_S
    mean_e = _mean_abs_sin(0.5, span, start_s)
    assert m.mean_error_over_d == pytest.approx(0.02 * mean_e / D, rel=1e-3)
    assert m.rms_error_over_d == pytest.approx(0.02 * _rms_sin(0.5, span, start_s) / D, rel=1e-3)
    s = m.force_stats
    assert s["fy_abs_mean_n"] == pytest.approx(4.0 * _mean_abs_sin(0.7, span, start_s), rel=1e-3)
    assert s["fy_rms_n"] == pytest.approx(4.0 * _rms_sin(0.7, span, start_s), rel=1e-3)
    assert s["fy_abs_max_n"] == pytest.approx(4.0, rel=1e-3)
    assert s["static_fy_abs_mean_n"] == pytest.approx(12.0)
    assert s["static_fy_rms_n"] == pytest.approx(12.0)
    assert s["static_fy_abs_max_n"] == pytest.approx(12.0)


def test_window_runs_to_log_end_without_plate_motion(make_campaign, spec) -> None:  # type: ignore[no-untyped-def]
    sc = make_campaign([spec("pid-none-1", disturbance="none", plate_amp_m=0.0)])
    m = _metrics(sc, "pid-none-1")
    assert m.window.source == "quiet_end..log_end"
    assert m.window.t_end_ns == 10 * NS + round(29.99 * NS)
    # whole |sin| periods (1 s) from 5 s to 29.99 s, less 0.01 s: closed forms
    assert m.mean_error_over_d == pytest.approx(0.02 * 2 / math.pi / D, rel=2e-3)
    assert m.rms_error_over_d == pytest.approx(0.02 / math.sqrt(2) / D, rel=2e-3)
    assert m.plate.n_cycles == 0


def test_plate_frequency_and_amplitude_recovered(make_campaign, spec) -> None:  # type: ignore[no-untyped-def]
    sc = make_campaign([spec("llff-high-1", plate_freq_hz=0.7, plate_amp_m=0.05)])
    p = _metrics(sc, "llff-high-1").plate
    # crossings at 5 + k / 0.7 s for k = 1..17 inside the window: 16 full cycles
    assert p.n_cycles == 16
    assert np.mean(p.frequency_hz) == pytest.approx(0.7, rel=2e-3)
    assert np.std(p.frequency_hz) < 0.01 * 0.7
    assert np.mean(p.amplitude_m) == pytest.approx(0.05, rel=1.5e-2)
    assert np.std(p.amplitude_m) < 0.01 * 0.05


def test_passive_trial_uses_quiet_mean_as_reference(make_campaign, spec) -> None:  # type: ignore[no-untyped-def]
    sc = make_campaign(
        [spec("passive-low-1", "passive", setpoint_m=None, rest_m=0.25, error_amp_m=0.03)]
    )
    m = _metrics(sc, "passive-low-1")
    assert m.reference == "quiet-mean"
    a, b = ((t - 10 * NS) * 1e-9 - QUIET_END_S for t in (m.window.t_start_ns, m.window.t_end_ns))
    assert m.mean_error_over_d == pytest.approx(0.03 * _mean_abs_sin(0.5, b, a) / D, rel=2e-3)


def test_the_plate_sets_the_window_even_with_events(make_campaign, spec) -> None:  # type: ignore[no-untyped-def]
    """One rule for every controller: a log with events is measured over its plate motion,
    like a log without (the events, 8-20 s, would give a shorter window)."""
    events = [("disturbance_start", 8.0), ("disturbance_end", 20.0)]
    sc = make_campaign(
        [
            spec("pid-low-1", events=events, plate_off_s=25.0),
            spec("llff-low-1", "llff", plate_off_s=25.0),
        ]
    )
    a, b = _metrics(sc, "pid-low-1").window, _metrics(sc, "llff-low-1").window
    assert a.source == b.source == "plate_start..plate_stop"
    assert (a.t_start_ns, a.t_end_ns) == (b.t_start_ns, b.t_end_ns)


def test_events_set_the_window_when_the_plate_does_not_move(make_campaign, spec) -> None:  # type: ignore[no-untyped-def]
    spec = spec(
        "pid-low-1",
        plate_amp_m=0.0,
        events=[("disturbance_start", 8.0), ("disturbance_end", 20.0)],
    )
    m = _metrics(make_campaign([spec]), "pid-low-1")
    assert m.window.source == "event..event"
    assert m.window.t_start_ns == 18 * NS and m.window.t_end_ns == 30 * NS
    assert m.n_samples == 1201
    assert m.mean_error_over_d == pytest.approx(0.02 * 2 / math.pi / D, rel=3e-3)


def test_times_for_people_are_seconds_from_the_log_start(make_campaign, spec) -> None:  # type: ignore[no-untyped-def]
    """The trials table has no epoch nanoseconds: the window in seconds from the log's first
    sample (exact: a 12 s event window is 12.0 s), the log start as ISO 8601 UTC."""
    events = [("disturbance_start", 8.0), ("disturbance_end", 20.0)]
    sc = make_campaign([spec("pid-low-1", plate_amp_m=0.0, events=events)])
    assert runner_invoke(sc).exit_code == 0
    trials = pd.read_csv(sc.reports / "tables" / "trials.csv")
    assert not [c for c in trials.columns if c.endswith("_ns")]
    row = trials.iloc[0]
    m = _metrics(sc, "pid-low-1")
    t0 = m.log_start_ns
    assert row["window_duration_s"] == 12.0
    assert row["window_start_s"] == (18 * NS - t0) / NS
    assert row["window_end_s"] == row["window_start_s"] + 12.0
    assert row["log_start_utc"] == iso_utc(t0)


def test_tracking_error_core() -> None:
    mean, rms, n = tracking_error(np.array([0.1, 0.3, np.nan, -0.1]), 0.1, 0.2)
    assert n == 3
    assert mean == pytest.approx((0 + 1 + 1) / 3)
    assert rms == pytest.approx(math.sqrt(2 / 3))


def test_plate_ramp_cycles_are_not_counted() -> None:
    # 1 Hz: three start-up cycles at half amplitude, then 21 steady cycles of 40 mm
    t = np.arange(0, 24 * NS, NS // 100, dtype=np.int64)
    ts = t * 1e-9
    x = np.where(ts < 3.0, 0.02, 0.04) * np.sin(2 * np.pi * 1.0 * ts)
    # upward crossings counted at 1, 2, ..., 23 s (the first needs a prior low): 22 cycles,
    # of which [1, 2) and [2, 3) are start-up (0.5 of the median amplitude) and dropped
    p = plate_cycles(t, x)
    assert p.n_cycles == 20
    np.testing.assert_allclose(p.amplitude_m, 0.04, rtol=1e-3)
    np.testing.assert_allclose(p.frequency_hz, 1.0, rtol=1e-6)
    everything = plate_cycles(t, x, steady_fraction=0.0)
    assert everything.n_cycles == 22
    np.testing.assert_allclose(everything.amplitude_m[:2], 0.02, rtol=1e-3)


def test_plate_at_rest_has_no_cycles() -> None:
    rng = np.random.default_rng(1)
    t = np.arange(0, 20 * NS, NS // 100, dtype=np.int64)
    assert plate_cycles(t, 0.1 + 3e-4 * rng.standard_normal(t.size)).n_cycles == 0


@settings(max_examples=25, deadline=None)
@given(
    f=st.floats(0.2, 3.0),
    amp=st.floats(0.005, 0.2),
    fs=st.floats(50.0, 200.0),
    phase=st.floats(0.0, 2 * math.pi),
)
def test_plate_cycles_property(f: float, amp: float, fs: float, phase: float) -> None:
    t = np.round(np.arange(0.0, 12.0 / f, 1.0 / fs) * NS).astype(np.int64)
    x = 0.3 + amp * np.sin(2 * np.pi * f * t * 1e-9 + phase)
    p = plate_cycles(t, x)
    assert 10 <= p.n_cycles <= 11
    np.testing.assert_allclose(p.frequency_hz, f, rtol=2e-3)
    bias = 1 - math.cos(math.pi * f / fs)  # at most half a sample from the peak
    assert np.all(p.amplitude_m <= amp * (1 + 1e-9))
    assert np.all(p.amplitude_m >= amp * (1 - bias) - 1e-12)


def test_improvement_arithmetic() -> None:
    trials = pd.DataFrame(
        {
            "controller": ["PID", "pid", "llff", "llff", "passive", "pid"],
            "disturbance": ["low", "low", "low", "low", "low", "high"],
            "mean_error_over_d": [0.2, 0.4, 0.1, 0.2, 0.9, 0.5],
            "rms_error_over_d": [0.3, 0.5, 0.3, 0.1, 1.1, 0.6],
        }
    )
    c = comparison_table(trials).set_index("disturbance")
    low = c.loc["low"]
    assert (low["n_pid"], low["n_llff"], low["n_passive"]) == (2, 2, 1)
    assert low["pid_mean_error_over_d"] == pytest.approx(0.3)
    assert low["llff_mean_error_over_d"] == pytest.approx(0.15)
    assert low["mean_improvement_pct"] == pytest.approx(50.0)
    assert low["rms_improvement_pct"] == pytest.approx(100 * (0.4 - 0.2) / 0.4)
    assert low["passive_mean_error_over_d"] == pytest.approx(0.9)
    high = c.loc["high"]
    assert high["n_llff"] == 0 and math.isnan(high["mean_improvement_pct"])
    assert improvement_pct(0.2, 0.3) == pytest.approx(-50.0)
    assert math.isnan(improvement_pct(0.0, 0.1))


def test_trials_with_a_sensor_failure_are_left_out_of_the_comparison() -> None:
    trials = pd.DataFrame(
        {
            "trial": ["pid-1", "llff-1", "llff-fail"],
            "controller": ["pid", "llff", "llff"],
            "disturbance": ["low", "low", "low"],
            "mean_error_over_d": [0.4, 0.1, 0.3],
            "rms_error_over_d": [0.5, 0.2, 0.4],
            "sensor_failures": ["", "", "ring1 m3 rail"],
        }
    )
    low = comparison_table(trials).set_index("disturbance").loc["low"]
    assert low["n_llff"] == 1 and low["llff_mean_error_over_d"] == pytest.approx(0.1)
    assert low["excluded"] == "llff-fail"


def test_run_trials_writes_tables_and_figures(make_campaign, spec) -> None:  # type: ignore[no-untyped-def]
    specs = [
        spec("pid-low-1", "pid", error_amp_m=0.04),
        spec("pid-low-2", "pid", error_amp_m=0.02),
        spec("llff-low-1", "llff", error_amp_m=0.01),
        spec("llff-low-2", "llff", error_amp_m=0.02),
        spec("passive-none-1", "passive", "none", setpoint_m=None, plate_amp_m=0.0),
    ]
    sc = make_campaign(specs)
    result = runner_invoke(sc)
    assert result.exit_code == 0, result.output
    rep = sc.reports
    # one written path per line and no progress bar: the runner's stderr is not a terminal
    assert all(line.startswith(str(rep)) for line in result.output.splitlines())
    assert len(result.output.splitlines()) == 6  # three tables, CSV and Markdown
    assert not (rep / "figures").exists()  # the stage draws nothing
    trials = pd.read_csv(rep / "tables" / "trials.csv")
    assert list(trials["trial"]) == [s.name for s in specs]
    comp = pd.read_csv(rep / "tables" / "trial_comparison.csv").set_index("disturbance")
    assert comp.loc["low", "mean_improvement_pct"] == pytest.approx(50.0, rel=1e-3)
    assert comp.loc["low", "rms_improvement_pct"] == pytest.approx(50.0, rel=1e-3)
    plate = pd.read_csv(rep / "tables" / "supp_fig7_plate_frequency_amplitude.csv")
    rest = plate[plate["controller"] == "passive"].iloc[0]
    assert rest["n_cycles"] == 0 and math.isnan(rest["frequency_hz_mean"])
    pid = plate[plate["controller"] == "pid"].iloc[0]
    assert pid["n_trials"] == 2 and pid["n_cycles"] == 32
    assert pid["frequency_hz_mean"] == pytest.approx(0.7, rel=2e-3)
    md = (rep / "tables" / "trial_comparison.md").read_text()
    assert md.startswith("| disturbance |")

    figures = CliRunner().invoke(main, ["trial-figures", *_campaign_args(sc)])
    assert figures.exit_code == 0, figures.output
    # Supp. Fig. 7, the controller comparison, one station-keeping figure per condition and
    # one force figure per trial, each as PNG + SVG
    conditions = {s.disturbance for s in specs}
    assert len(figures.output.splitlines()) == 2 * (2 + len(conditions) + len(specs))
    assert (rep / "figures" / "controller_comparison.png").read_bytes()[:4] == b"\x89PNG"
    for d in conditions:
        assert (
            "sway error (y − y_d) / D [-]"
            in (rep / "figures" / f"station_keeping_{d}.svg").read_text()
        )
    for s in specs:
        assert (rep / "figures" / f"trial_forces_{s.name}.png").read_bytes()[:4] == b"\x89PNG"
    for ext in ("png", "svg"):
        fig = rep / "figures" / f"supp_fig7_plate_frequency_amplitude.{ext}"
        assert fig.stat().st_size > 1000
    assert "Mean plate frequency [Hz]" in fig.read_text()


def test_trial_figures_need_the_trials_table(make_campaign, spec) -> None:  # type: ignore[no-untyped-def]
    sc = make_campaign([spec("pid-low-1")])
    result = CliRunner().invoke(main, ["trial-figures", *_campaign_args(sc)])
    assert result.exit_code == 2
    assert "supp_fig7_plate_frequency_amplitude.csv: missing" in result.output
    assert "Traceback" not in result.output


def _campaign_args(sc) -> list[str]:  # type: ignore[no-untyped-def]
    return [
        "--campaign",
        str(sc.manifest),
        "--processed",
        str(sc.processed),
        "--reports",
        str(sc.reports),
    ]


def runner_invoke(sc):  # type: ignore[no-untyped-def]
    return CliRunner().invoke(main, ["trials", *_campaign_args(sc)])


def test_missing_input_names_the_file(make_campaign, spec) -> None:  # type: ignore[no-untyped-def]
    sc = make_campaign([spec("pid-low-1")])
    forces = sc.processed / "forces" / "pid-low-1.parquet"
    forces.unlink()
    with pytest.raises(StageError, match="forces/pid-low-1.parquet"):
        run_trials(load_campaign(sc.manifest), sc.processed, sc.reports)
    result = runner_invoke(sc)
    assert result.exit_code == 2
    assert "llpipe: error:" in result.output and str(forces) in result.output
    assert not (sc.reports / "tables" / "trials.csv").exists()


def test_bad_sidecar_is_a_one_line_error(make_campaign, spec) -> None:  # type: ignore[no-untyped-def]
    sc = make_campaign([spec("pid-low-1")])
    (sc.processed / "dynamic" / "pid-low-1.offsets.json").write_text('{"source": "x"}')
    with pytest.raises(StageError, match="t_start_ns"):
        run_trials(load_campaign(sc.manifest), sc.processed, sc.reports)


def test_progress_only_on_a_terminal(make_campaign, spec, monkeypatch, capsys) -> None:  # type: ignore[no-untyped-def]
    sc = make_campaign([spec("pid-low-1"), spec("llff-low-1", "llff")])
    campaign = load_campaign(sc.manifest)
    run_trials(campaign, sc.processed, sc.reports)
    assert capsys.readouterr().err == ""
    monkeypatch.setattr("pipeline.progress.interactive", lambda: True)
    run_trials(campaign, sc.processed, sc.reports)
    assert "trials" in capsys.readouterr().err


def test_plate_falls_back_to_aligned_column(make_campaign, spec) -> None:  # type: ignore[no-untyped-def]
    sc = make_campaign([spec("pid-low-1")])
    (sc.processed / "ingest" / "pid-low-1" / "plate.parquet").unlink()
    m = _metrics(sc, "pid-low-1")
    assert m.plate.n_cycles == 0  # the aligned plate column of the fixture is at rest
    assert math.isnan(m.row()["plate_frequency_hz_mean"])


def test_flow_summary_beside_the_plate(tmp_path: Path) -> None:
    """The flow sidecar's per-ring summary becomes three columns per ring; NaN without it."""
    import json as _json

    from pipeline.stages.trials import read_flow_summary

    side = tmp_path / "t.flow.json"
    rings = {"amplitude_m_s": 0.08, "dominant_frequency_hz": 0.3, "direction_deg": -2.5}
    doc = {"rings": {"ring1": rings, "ring2": {**rings, "direction_deg": None}}}
    side.write_text(_json.dumps(doc))
    got = read_flow_summary(side, ["ring1", "ring2"])
    assert got["ring1_flow_amplitude_m_s"] == 0.08
    assert got["ring1_flow_frequency_hz"] == 0.3
    assert got["ring1_flow_direction_deg"] == -2.5
    assert math.isnan(got["ring2_flow_direction_deg"])
    missing = read_flow_summary(tmp_path / "absent.flow.json", ["ring1"])
    assert set(missing) == {f"ring1_{c}" for c, _ in FLOW_SUMMARY_COLUMNS}
    assert all(math.isnan(v) for v in missing.values())
