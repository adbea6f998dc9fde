"""`make all` on a shortened example campaign: every index item, accuracy against the ground
truth, incremental rebuilds, untouched inputs and deterministic outputs.

This is the only place (with tests/sim) that reads ``RAW/truth``: the accuracy checks.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from vehicle_truth import vehicle_fy

from pipeline.config import Campaign, load_campaign
from pipeline.metrics import nrmse

# the example campaign end to end: `make test` runs it; the xdist group of this file's tests
# and tests/test_end_to_end_flow.py's: one worker builds their common campaign (build_run)
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("e2e-clean")]

REPO = Path(__file__).resolve().parents[1]
LLPIPE = REPO / ".venv" / "bin" / "llpipe"

REQUIRED_IDS = [
    "supp-fig-2a",
    "supp-fig-2b",
    "supp-fig-3",
    "supp-fig-4a",
    "supp-fig-4b",
    "supp-fig-4c",
    "supp-fig-4d",
    "supp-fig-5",
    "supp-fig-6a",
    "supp-fig-6b",
    "supp-fig-6c",
    "supp-fig-7",
    "supp-table-1",
    "supp-table-2",
    "supp-table-3",
    "supp-table-4",
    "trial-comparison",
    "robustness-table",
]


@dataclass(frozen=True)
class Run:
    root: Path
    raw: Path
    processed: Path
    reports: Path
    campaign: Campaign
    raw_hashes_before: dict[str, str]
    make_output: str


def make(
    run_root: Path, *args: str, check: bool = True, synth_args: str = "--duration-scale 0.3"
) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAKE")}
    return subprocess.run(
        [
            "make",
            "-C",
            str(REPO),
            *args,
            f"RAW={run_root / 'raw'}",
            f"PROCESSED={run_root / 'processed'}",
            f"REPORTS={run_root / 'reports'}",
            f"SYNTH_ARGS={synth_args}",
            "CONTROL_SIM_ARGS=--quick",
        ],
        check=check,
        capture_output=True,
        text=True,
        env=env,
    )


def built(root: Path, synth_args: str, target: str) -> Campaign:
    """Write a campaign into ``root/raw`` with ``synth_args``, make ``target`` from it (-j2)
    and return the campaign; a failed make stops with the end of its output."""
    make(root, "synth", synth_args=synth_args)
    result = make(root, "-j2", target, check=False)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return load_campaign(root / "raw" / "campaign.toml")


def tree_hashes(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def build_run(root: Path) -> Run:
    """``make synth`` (``--duration-scale 0.3 --clean``, seed 0) and ``make -j2 all`` into
    ``root``: the campaign of this file's tests and of tests/test_end_to_end_flow.py's (the
    session fixture ``e2e_clean_run`` of tests/conftest.py, built once; both files one xdist
    group, ``e2e-clean``, so one worker builds it and runs this file's tests first: a
    touched log's rebuild here remakes deterministic outputs)."""
    make(root, "synth", synth_args="--duration-scale 0.3 --clean")  # tight bars: clean
    before = tree_hashes(root / "raw")
    result = make(root, "-j2", "all", check=False)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return Run(
        root,
        root / "raw",
        root / "processed",
        root / "reports",
        load_campaign(root / "raw" / "campaign.toml"),
        before,
        result.stdout + result.stderr,
    )


@pytest.fixture(scope="module")
def run(e2e_clean_run: Run) -> Run:
    """The session's clean campaign through ``make all`` (:func:`build_run`)."""
    return e2e_clean_run


def test_make_all_speaks_to_people(run: Run) -> None:
    """`make all` prints a short summary (docs/cli.md "What make prints"): in a log no line per
    recipe, no command line, no path of the machine (interpreter, venv, checkout) and at most
    about 40 lines; the summary says what was built, the warnings' counts and the index."""
    lines = [
        ln
        for ln in run.make_output.splitlines()
        if "Entering directory" not in ln and "Leaving directory" not in ln  # make -C's own
    ]
    assert len(lines) <= 40, "\n".join(lines)
    machine = [str(REPO), sys.prefix, sys.base_prefix, "-S -c", "makeguard"]
    for ln in lines:
        assert not any(m in ln for m in machine), ln
    text = "\n".join(lines)
    assert re.search(r"^built \d+ outputs in ", text, re.M), text
    assert "index: " in text and "minor ones" in text
    built = (run.processed / ".make" / "built.log").read_text().splitlines()
    assert len(built) >= 2 * len(run.campaign.trials)  # every recipe recorded, in one line each
    assert all(re.fullmatch(r"\S+ +\S+( \S+)? +\d+\.\d s", ln) for ln in built), built


def truth_summary(run: Run, log: Path) -> dict:  # type: ignore[type-arg]
    return json.loads((run.raw / "truth" / log.stem / "summary.json").read_text())


def test_index_lists_every_item_with_real_files(run: Run) -> None:
    index = json.loads((run.reports / "index.json").read_text())
    by_id = {item["id"]: item for item in index}
    ids = REQUIRED_IDS + [f"calibration-report-{c.name}" for c in run.campaign.calibrations]
    for item_id in ids:
        assert item_id in by_id, item_id
        files = by_id[item_id]["files"]
        assert files, f"{item_id} has no files"
        for f in files:
            path = run.reports / f
            assert path.is_file() and path.stat().st_size > 100, f
    html = (run.reports / "index.html").read_text()
    for item_id in ids:
        assert f'id="{item_id}"' in html, item_id


def test_calibration_matches_the_truth(run: Run) -> None:
    for cal in run.campaign.calibrations:
        fitted = json.loads((run.processed / "calibration" / f"{cal.name}.json").read_text())
        truth = {(s["ring"], s["module"]): s for s in truth_summary(run, cal.log)["sensors"]}
        # the clean campaign: no play hysteresis, and the calibration says so (its single
        # clock: test_clean_calibration_finds_one_clock)
        assert all(s["hysteresis_width_pa"] == 0 for s in fitted["sensors"])
        assert len(fitted["sensors"]) == len(truth)
        for s in fitted["sensors"]:
            t = truth[(s["ring"], s["module"])]
            rel = abs(s["slope_counts_per_pa"] / t["slope_counts_per_pa"] - 1)
            assert rel <= 0.005, (cal.name, s["ring"], s["module"], rel)
            off = abs(s["offset_counts"] - t["calibration_offset_counts"])
            assert off <= 2.0, (cal.name, s["ring"], s["module"], off)


@pytest.mark.xfail(
    strict=True,
    reason=(
        "the clean calibration's rotations stir a flow (0.15 m/s per rad/s) whose inertial "
        "pressure, rho R (1 + C_a) dU/dt with C_a = 1, has the module pattern of the "
        "hydrostatic pressure (mode 1): the modules read the effective gravity g + 2 dU/dt, "
        "so the stirred flow's vertical velocity U_z acts as a lag of 2 U_z / g (15 ms at "
        "0.075 m/s) that no attitude-based regressor can tell from the clock. Measured on 6 "
        "clean calibrations (seeds 0-2, --duration-scale 0.3): errors +3.3, +0.2, -5.9, "
        "+0.3, -4.8, -3.0 ms (rms 3.6 ms), SEs 1.1-2.7 ms, the same as before the sample "
        "width fit (W3, docs/calibration.md; the clean logs have no width to find); earlier "
        "tries: 0.5 s / 1 s low-passed signals, window means, per-rotation residual "
        "weights, a basis of sloshing modes fitted with the lag: none better"
    ),
)
def test_clean_calibration_finds_one_clock(run: Run) -> None:
    for cal in run.campaign.calibrations:
        fitted = json.loads((run.processed / "calibration" / f"{cal.name}.json").read_text())
        assert abs(fitted["clock_offset_s"]) < 0.002, fitted["clock_offset_s"]


def force_errors(run: Run, trial_name: str) -> tuple[dict[str, float], dict[str, object]]:
    """NRMSE of the vehicle and ring sway forces over the disturbed part, and the summary."""
    trial = run.campaign.trial(trial_name)
    summary = truth_summary(run, trial.log)
    forces = pd.read_parquet(run.processed / "forces" / f"{trial.name}.parquet")
    t = forces["t_ns"].to_numpy()
    errors: dict[str, float] = {}
    start = summary["disturbance_start_ns"]
    end = summary.get("disturbance_end_ns") or t[-1]
    window = (t >= start) & (t <= end)
    for ring in run.campaign.vehicle.ring_names:
        truth = pd.read_parquet(run.raw / "truth" / trial.log.stem / f"{ring}.parquet")
        fy = np.interp(t, truth["t_ns"].to_numpy(), truth["fy_n"].to_numpy())
        errors[ring] = nrmse(forces[f"{ring}_fy_n"], fy, window)
    # the vehicle against the surface integral of the pressure, not the strips' sum
    vehicle_truth = vehicle_fy(run.raw, trial.log.stem, t)
    errors["vehicle"] = nrmse(forces["fy_n"], vehicle_truth, window)
    failures = summary.get("failures") or []
    if failures:
        after = window & (t >= min(f["t_start_ns"] for f in failures))
        errors["vehicle_after_failure"] = nrmse(forces["fy_n"], vehicle_truth, after)
    return errors, summary


#: trials whose vehicle force misses the 5 % bar, each asserted in a strict xfail of its own
#: (test_passive_1_vehicle_force_within_5_percent); their rings keep the 8 % bar here
VEHICLE_OVER_BAR = ("passive-1",)


def test_forces_match_the_truth(run: Run) -> None:
    seen_failure = False
    for trial in run.campaign.trials:
        errors, summary = force_errors(run, trial.name)
        if summary.get("failures"):
            seen_failure = True
            assert errors["vehicle_after_failure"] <= 0.10, (trial.name, errors)
            continue
        if trial.name not in VEHICLE_OVER_BAR:
            assert errors["vehicle"] <= 0.05, (trial.name, errors)
        for ring in run.campaign.vehicle.ring_names:
            assert errors[ring] <= 0.08, (trial.name, ring, errors)
    assert seen_failure, "the example campaign has a failure trial"


@pytest.mark.xfail(
    strict=True,
    reason=(
        "measured 5.36 % NRMSE (rings 6.3 and 7.0 %) on this campaign (--clean "
        "--duration-scale 0.3, seed 0) after issue 24: the free hull at 0.3 Hz feels 2.7 N rms "
        "per ring against 0.17 N rms of the modules' white ADC noise in the per-sample fit; a "
        "10 Hz processing.lowpass_hz brings it to 2.0 % (docs/synth.md 'Truth'), which the "
        "example campaign's manifest does not set"
    ),
)
def test_passive_1_vehicle_force_within_5_percent(run: Run) -> None:
    errors, _ = force_errors(run, "passive-1")
    assert errors["vehicle"] <= 0.05, errors


def test_llff_tracks_better_than_pid(run: Run) -> None:
    table = pd.read_csv(run.reports / "tables" / "trial_comparison.csv")
    assert set(table["disturbance"]) == {"low", "high"}
    assert (table["llff_mean_error_over_d"] < table["pid_mean_error_over_d"]).all()


def test_inputs_are_never_modified(run: Run) -> None:
    assert tree_hashes(run.raw) == run.raw_hashes_before


def _mtimes(*folders: Path) -> dict[Path, int]:
    return {p: p.stat().st_mtime_ns for f in folders for p in f.rglob("*") if p.is_file()}


def test_second_run_does_nothing_and_touching_a_log_rebuilds_only_its_trial(run: Run) -> None:
    assert make(run.root, "-q", "all", check=False).returncode == 0  # everything up to date
    trial = run.campaign.trials[-1]
    other = run.campaign.trials[0]
    before = _mtimes(run.processed, run.reports)
    stamp = trial.log.stat()
    try:
        os.utime(trial.log)  # touch: newer than its outputs
        # A real run: GNU make 4.3's -n does not list the dependents of a grouped target.
        out = make(run.root, "all", "V=1").stdout  # V=1: every command in full
    finally:
        os.utime(trial.log, ns=(stamp.st_atime_ns, stamp.st_mtime_ns))
    after = _mtimes(run.processed, run.reports)
    rebuilt = {p for p, t in after.items() if before.get(p) != t}
    assert f"ingest {trial.log}" in out
    assert run.processed / "dynamic" / f"{trial.name}.parquet" in rebuilt
    assert run.processed / "forces" / f"{trial.name}.parquet" in rebuilt
    assert run.reports / "index.html" in rebuilt
    # never a calibration; its page reads the trials it serves (their cost in newtons,
    # docs/calibration.md), so the page of this trial's calibration is rebuilt
    assert not any(p.parent == run.processed / "calibration" for p in rebuilt), rebuilt
    assert run.reports / "calibration" / f"{trial.calibration}.html" in rebuilt
    assert run.processed / "dynamic" / f"{other.name}.parquet" not in rebuilt
    assert make(run.root, "-q", "all", check=False).returncode == 0


def test_outputs_are_deterministic(run: Run, tmp_path: Path) -> None:
    trial = run.campaign.trials[0]
    out = tmp_path / "again"
    manifest = run.raw / "campaign.toml"
    subprocess.run(
        [str(LLPIPE), "ingest", str(trial.log), "--campaign", str(manifest), "--output", str(out)],
        check=True,
        capture_output=True,
    )
    first = run.processed / "ingest" / trial.log.stem
    assert tree_hashes(out) == tree_hashes(first)
    forces = tmp_path / "forces.parquet"
    dynamic = run.processed / "dynamic" / f"{trial.name}.parquet"
    subprocess.run(
        [
            str(LLPIPE),
            "forces",
            str(dynamic),
            "--campaign",
            str(manifest),
            "--calibration",
            str(run.processed / "calibration" / f"{trial.calibration}.json"),
            "--output",
            str(forces),
        ],
        check=True,
        capture_output=True,
    )
    original = run.processed / "forces" / f"{trial.name}.parquet"
    assert forces.read_bytes() == original.read_bytes()
    shutil.rmtree(out)


def test_aligned_attitude_matches_the_truth(run: Run) -> None:
    """Ingest's slerp of the jittered 120 Hz mocap onto the pressure times recovers the attitude."""
    for trial in run.campaign.trials[:3]:
        aligned = pd.read_parquet(run.processed / "ingest" / trial.log.stem / "aligned.parquet")
        for ring in run.campaign.vehicle.ring_names:
            a = aligned[(aligned["ring"] == ring) & aligned["pose_valid"]]
            truth = pd.read_parquet(run.raw / "truth" / trial.log.stem / f"{ring}.parquet")
            t = truth.set_index("t_ns").loc[a["t_ns"]]
            for col in ("roll_rad", "pitch_rad"):
                err = np.degrees(a[col].to_numpy() - t[col].to_numpy())
                assert np.sqrt(np.mean(err**2)) < 0.1, (trial.name, ring, col)
                assert np.abs(err).max() < 1.0, (trial.name, ring, col)
            assert (~aligned.loc[aligned["ring"] == ring, "pose_valid"]).mean() < 0.02


def false_alarms(processed: Path, campaign: Campaign) -> list[str]:
    """Every clock disagreement (the trial's and each ring's) and every model-violation flag
    of a campaign's trials: on a campaign without clock changes or sensor faults, none is
    true (issue 29's acceptance)."""
    out = []
    for trial in campaign.trials:
        side = json.loads((processed / "dynamic" / f"{trial.name}.offsets.json").read_text())
        if side.get("clock_offset_disagrees"):
            out.append(f"{trial.name}: clock {side.get('clock_offset_trial_s')}")
        for ring, rec in (side.get("clock_offset_trial_rings") or {}).items():
            if rec.get("disagrees"):
                out.append(f"{trial.name}: ring {ring} clock {rec.get('offset_s')}")
        out += [w for w in side.get("warnings", []) if "clock offset" in w]
        forces = json.loads((processed / "forces" / f"{trial.name}.forces.json").read_text())
        out += [
            f"{trial.name}: {m['ring']} module {m['module']} ratio {m.get('ratio')}"
            for m in forces.get("model_violation", [])
            if m.get("flagged")
        ]
    return out


def test_no_false_clock_or_monitor_warning(run: Run) -> None:
    """The clean campaign has one clock and a field its fit represents: no alarm."""
    assert false_alarms(run.processed, run.campaign) == []
