"""Damaged input across every stage (issue 10): a bad day in the tank must never become a
traceback, a half-written output or a silently wrong number.

Each case damages one copy of a log (or the manifest) of a short example campaign and runs the
real CLI, stage by stage. The outcome is one of two:

- **accepted**: exit 0, the problem is reported (``ingest.json`` problems, a warning on
  stderr) and the numbers stay right: forces equal the clean log's where the data allow it and
  are NaN exactly where they do not (never extrapolated);
- **refused**: a non-zero exit, one line on stderr naming the file (and the topic, key or time),
  no traceback, and nothing left in the output folder (no temporaries either).
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import tracemalloc
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from reliability_cases import (
    POSE,
    RING1,
    RING2,
    Log,
    Run,
    clock_step_back,
    damaged,
    drop,
    duplicate_every,
    in_mount_namespace,
    llpipe,
    mount_namespaces,
    rail_module,
    rechunk,
    reverse_stretch,
    scale_quaternions,
    set_quaternions,
    short_counts,
    swap_chunks,
    tree,
    warm_worker,
)

pytestmark = pytest.mark.slow  # damaged campaigns through every stage: `make test` runs it


@pytest.fixture(scope="module", autouse=True)
def _warm() -> Iterator[None]:
    """The plain CLI calls in a warm worker's children, as make runs them (reliability_cases
    :func:`warm_worker`: about a second of imports saved a call, most of this file's time);
    the calls under a limit, a namespace or another user still start cold."""
    with warm_worker():
        yield


TRIAL = "passive-1"
TRIAL_LOG = "trial_passive_1.mcap"
CAL = "cal-1"
CAL_LOG = "calibration_1.mcap"
MS = 1_000_000
REPO_ROOT = Path(__file__).resolve().parents[1]


# ---- fixtures: one short campaign, processed once cleanly -----------------------------------


@dataclass(frozen=True)
class Clean:
    raw: Path
    processed: Path
    calibration: Path
    forces: pd.DataFrame
    cal_doc: dict[str, object]


@pytest.fixture(scope="module")
def clean(tmp_path_factory: pytest.TempPathFactory) -> Clean:
    base = tmp_path_factory.mktemp("reliability")
    raw = base / "raw"
    # the clean campaign: these cases compare a damaged log with its undamaged twin to tight
    # bars (realistic scatter would move a six-hold fit by more than they allow)
    r = llpipe("synth", "--output", raw, "--duration-scale", "0.1", "--clean")
    assert r.returncode == 0, r.stderr
    p = base / "processed"
    forces = _chain(raw, p, raw / TRIAL_LOG)
    cal = p / "calibration" / f"{CAL}.json"
    return Clean(raw, p, cal, forces, json.loads(cal.read_text()))


def _ok(r: Run) -> Run:
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stdout + r.stderr
    return r


def _calibrate(raw: Path, p: Path, log: Path) -> Run:
    _ok(llpipe("ingest", log, "--campaign", raw / "campaign.toml", "--output", p / "ingest/cal"))
    return _ok(
        llpipe(
            "calibrate",
            p / "ingest/cal",
            "--campaign",
            raw / "campaign.toml",
            "--name",
            CAL,
            "--output",
            p / "calibration" / f"{CAL}.json",
        )
    )


def _chain(
    raw: Path, p: Path, log: Path, calibration: Path | None = None, runs: list[Run] | None = None
) -> pd.DataFrame:
    """ingest -> (calibrate) -> dynamic -> forces on ``log``; every stage must succeed."""
    runs = runs if runs is not None else []
    manifest = raw / "campaign.toml"
    if calibration is None:
        _calibrate(raw, p, raw / CAL_LOG)
        calibration = p / "calibration" / f"{CAL}.json"
    runs.append(_ok(llpipe("ingest", log, "--campaign", manifest, "--output", p / "ingest/t")))
    dyn, frc = p / f"dynamic/{TRIAL}.parquet", p / f"forces/{TRIAL}.parquet"
    runs.append(
        _ok(
            llpipe(
                "dynamic",
                p / "ingest/t",
                "--campaign",
                manifest,
                "--calibration",
                calibration,
                "--trial",
                TRIAL,
                "--output",
                dyn,
            )
        )
    )
    runs.append(_ok(llpipe("forces", dyn, "--campaign", manifest, "--output", frc)))
    return pd.read_parquet(frc)


@pytest.fixture
def case(clean: Clean, tmp_path: Path) -> Iterator[Path]:
    """A fresh raw folder for one case: the manifest and the two logs it uses."""
    raw = tmp_path / "raw"
    raw.mkdir()
    for name in ("campaign.toml", TRIAL_LOG, CAL_LOG):
        shutil.copy(clean.raw / name, raw / name)
    yield raw


def _ingest_json(p: Path) -> dict[str, object]:
    doc: dict[str, object] = json.loads((p / "ingest/t/ingest.json").read_text())
    return doc


def _problems(p: Path) -> str:
    return "\n".join(str(x) for x in _ingest_json(p)["problems"])  # type: ignore[attr-defined]


def _refused(r: Run, *names: str, out: Path, before: set[str] | None = None) -> None:
    """Non-zero exit, one line naming ``names``, no traceback, ``out`` unchanged."""
    assert r.returncode not in (0, 3), (r.returncode, r.stderr)  # 3 = internal error
    assert "Traceback" not in r.stdout + r.stderr
    lines = r.stderr_lines
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("llpipe: error: "), lines
    for n in names:
        assert n in lines[0], (n, lines[0])
    assert tree(out) == (before or set()), sorted(tree(out) - (before or set()))


def _merge(clean: pd.DataFrame, bad: pd.DataFrame) -> pd.DataFrame:
    m = clean.merge(bad, on="t_ns", how="outer", suffixes=("_c", "_d"), indicator=True)
    return m.sort_values("t_ns").reset_index(drop=True)


def _same_where_finite(m: pd.DataFrame, col: str, rtol: float = 1e-9, atol: float = 1e-9) -> None:
    both = m["_merge"] == "both"
    c, d = m.loc[both, f"{col}_c"].to_numpy(), m.loc[both, f"{col}_d"].to_numpy()
    np.testing.assert_allclose(d, c, rtol=rtol, atol=atol, equal_nan=True, err_msg=col)


def _pose_times(log: Log) -> np.ndarray:
    """Times of the pose samples with a usable quaternion (norm within 0.1 of 1) [ns]."""
    t, q = [], []
    for m in log.messages:
        if m.topic == POSE:
            t.append(m.t_ns)
            q.append([m.obj["pose"]["orientation"][k] for k in "xyzw"])
    norm = np.linalg.norm(np.asarray(q, dtype=np.float64), axis=1)
    ok = np.isfinite(norm) & (np.abs(norm - 1) < 0.1)
    return np.unique(np.asarray(t, dtype=np.int64)[ok])


# ---- accepted: the problem is reported and the numbers stay right ------------------------------


@pytest.mark.parametrize(
    ("label", "damage"),
    [
        ("nan-quaternion", set_quaternions(9.0, 10.0, [float("nan")] * 4)),
        ("null-quaternion", set_quaternions(9.0, 10.0, [None] * 4)),
        ("zero-quaternion", set_quaternions(9.0, 10.0, [0.0, 0.0, 0.0, 0.0])),
        ("non-unit-quaternion", scale_quaternions(9.0, 10.0, 2.0)),
        ("pose-gap-3s", drop(POSE, 9.0, 12.0)),
    ],
)
def test_pose_loss_gives_nan_forces_exactly_there(
    clean: Clean, case: Path, tmp_path: Path, label: str, damage: Callable[[Log], None]
) -> None:
    log = damaged(clean.raw / TRIAL_LOG, case / TRIAL_LOG, damage)
    p = tmp_path / "processed"
    runs: list[Run] = []
    bad = _chain(case, p, case / TRIAL_LOG, clean.calibration, runs)
    # reported: ingest.json problems, and a warning on stderr
    problems = _problems(p)
    assert "gap" in problems or "quaternion" in problems, problems
    assert "no valid pose" in problems
    assert any("no valid pose" in line for r in runs for line in r.stderr_lines), runs
    # numbers: NaN strictly inside the pose hole, equal to the clean log elsewhere
    tp = _pose_times(log)
    t = bad["t_ns"].to_numpy()
    assert np.array_equal(t, clean.forces["t_ns"].to_numpy())
    j = np.searchsorted(tp, t, side="right") - 1
    hole = (j >= 0) & (j < tp.size - 1)
    hole[hole] = tp[j[hole] + 1] - tp[j[hole]] > 250 * MS
    hole &= ~np.isin(t, tp)
    assert hole.sum() > 150  # the hole is real: at least 0.75 s of 200 Hz samples
    r1 = bad["ring1_fy_n"].to_numpy()
    assert np.isnan(r1[hole]).all() and np.isnan(bad["fy_n"].to_numpy()[hole]).all()
    c1 = clean.forces["ring1_fy_n"].to_numpy()
    np.testing.assert_allclose(r1[~hole], c1[~hole], rtol=1e-9, atol=1e-9, equal_nan=True)
    # vehicle force: NaN in the hole and within one ring2 sample of it, clean elsewhere
    near = np.convolve(hole.astype(float), np.ones(5), mode="same") > 0
    fy, fc = bad["fy_n"].to_numpy(), clean.forces["fy_n"].to_numpy()
    np.testing.assert_allclose(fy[~near], fc[~near], rtol=1e-9, atol=1e-9, equal_nan=True)
    for col in ("fz_n", "static_fy_n", "static_fz_n"):
        assert np.isnan(bad[col].to_numpy()[hole]).all(), col


def test_slightly_non_unit_quaternions_are_renormalised(
    clean: Clean, case: Path, tmp_path: Path
) -> None:
    damaged(clean.raw / TRIAL_LOG, case / TRIAL_LOG, scale_quaternions(2.0, 12.0, 1.05))
    p = tmp_path / "processed"
    bad = _chain(case, p, case / TRIAL_LOG, clean.calibration)
    pose = _ingest_json(p)["streams"]["pose"]  # type: ignore[index]
    assert pose["renormalised_quaternions"] > 1000 and pose["invalid_quaternions"] == 0
    m = _merge(clean.forces, bad)
    assert (m["_merge"] == "both").all()
    for col in ("ring1_fy_n", "ring2_fz_n", "fy_n", "fz_n", "static_fy_n"):
        _same_where_finite(m, col, rtol=1e-7, atol=1e-7)


@pytest.mark.parametrize(
    ("label", "damage", "reported"),
    [
        ("time-runs-backwards", reverse_stretch(8.0, 9.5), "out of time order"),
        ("duplicated-messages", duplicate_every(7), "duplicate sample times"),
    ],
)
def test_disorder_and_duplicates_give_the_clean_forces(
    clean: Clean,
    case: Path,
    tmp_path: Path,
    label: str,
    damage: Callable[[Log], None],
    reported: str,
) -> None:
    damaged(clean.raw / TRIAL_LOG, case / TRIAL_LOG, damage)
    p = tmp_path / "processed"
    runs: list[Run] = []
    bad = _chain(case, p, case / TRIAL_LOG, clean.calibration, runs)
    problems = _problems(p)
    for topic in (RING1, RING2, POSE):
        assert any(topic in line and reported in line for line in problems.splitlines()), problems
    assert any(reported in line for line in runs[0].stderr_lines), runs[0].stderr
    m = _merge(clean.forces, bad)
    assert (m["_merge"] == "both").all()
    for col in clean.forces.columns:
        if col != "t_ns":
            _same_where_finite(m, col)


def test_clock_stepping_back_gives_nan_where_times_overlap(
    clean: Clean, case: Path, tmp_path: Path
) -> None:
    """Every stream's clock steps back 1 s at 9 s: in the overlap [8, 9) s two stretches share
    the same times, so the forces there must be NaN (sorting alone mixes them into +-15 N of
    garbage); before it they equal the clean log's, after it the clean log's 1 s later."""
    damaged(clean.raw / TRIAL_LOG, case / TRIAL_LOG, clock_step_back(9.0, 1.0))
    p = tmp_path / "processed"
    runs: list[Run] = []
    bad = _chain(case, p, case / TRIAL_LOG, clean.calibration, runs)
    for topic in (RING1, RING2, POSE):
        assert any(topic in x and "step back by up to 0.9" in x for x in runs[0].stderr_lines)
    pose = _ingest_json(p)["streams"]["pose"]  # type: ignore[index]
    assert pose["clock_steps"]["count"] == 1
    t0 = clean.forces["t_ns"].iloc[0]
    s = (bad["t_ns"].to_numpy() - t0) / 1e9
    overlap = (s > 8.01) & (s < 8.99)
    assert overlap.sum() > 180 and np.isnan(bad["fy_n"].to_numpy()[overlap]).all()
    assert np.isnan(bad["ring2_fz_n"].to_numpy()[overlap]).all()
    m = _merge(clean.forces, bad)
    early = m[(m["t_ns"] - t0 < 7.9e9) & (m["_merge"] == "both")]
    np.testing.assert_allclose(early["fy_n_d"], early["fy_n_c"], rtol=1e-9, equal_nan=True)
    shifted = bad.assign(t_ns=bad["t_ns"] + 1_000_000_000)
    m = clean.forces.merge(shifted, on="t_ns", suffixes=("_c", "_d"))
    late = m[(m["t_ns"] - t0 > 10.1e9) & (m["t_ns"] - t0 < 13.0e9)]
    assert len(late) > 500
    np.testing.assert_allclose(late["fy_n_d"], late["fy_n_c"], rtol=1e-9, atol=1e-9)


def test_ring_stream_that_stops_early(clean: Clean, case: Path, tmp_path: Path) -> None:
    log = damaged(clean.raw / TRIAL_LOG, case / TRIAL_LOG, drop(RING2, 10.0, 1e9))
    p = tmp_path / "processed"
    runs: list[Run] = []
    bad = _chain(case, p, case / TRIAL_LOG, clean.calibration, runs)
    last = max(m.t_ns for m in log.messages if m.topic == RING2)
    assert "/lateral_line/ring2: stops" in _problems(p), _problems(p)
    assert any("ring2" in line for line in runs[0].stderr_lines), runs[0].stderr
    assert any("ring2" in line and "NaN" in line for line in runs[2].stderr_lines)
    t = bad["t_ns"].to_numpy()
    after = t > last + 5 * MS  # one 200 Hz period past ring2's last sample
    assert after.sum() > 500
    assert np.isnan(bad["ring2_fy_n"].to_numpy()[after]).all()
    assert np.isnan(bad["fy_n"].to_numpy()[after]).all()  # never ring1 alone as "the vehicle"
    np.testing.assert_allclose(
        bad["ring1_fy_n"], clean.forces["ring1_fy_n"], rtol=1e-9, atol=1e-9, equal_nan=True
    )
    before = t < last - 5 * MS
    np.testing.assert_allclose(
        bad["fy_n"].to_numpy()[before],
        clean.forces["fy_n"].to_numpy()[before],
        rtol=1e-9,
        atol=1e-9,
        equal_nan=True,
    )


def test_calibration_with_a_railed_module(clean: Clean, case: Path, tmp_path: Path) -> None:
    damaged(clean.raw / CAL_LOG, case / CAL_LOG, rail_module(RING1, 3, 4095))
    p = tmp_path / "processed"
    r = _calibrate(case, p, case / CAL_LOG)
    assert any("ring1 module 3" in line for line in r.stderr_lines), r.stderr
    doc = json.loads((p / "calibration" / f"{CAL}.json").read_text())
    by = {(s["ring"], s["module"]): s for s in doc["sensors"]}
    clean_by = {(s["ring"], s["module"]): s for s in clean.cal_doc["sensors"]}  # type: ignore
    assert by[("ring1", 3)]["failed"] and by[("ring1", 3)]["flags"]
    for key, s in by.items():  # the other modules' fits are untouched
        if key != ("ring1", 3):
            assert not s["failed"]
            assert s["slope_counts_per_pa"] == pytest.approx(clean_by[key]["slope_counts_per_pa"])
            assert s["offset_counts"] == pytest.approx(clean_by[key]["offset_counts"])
    # the trial (healthy log) runs on five ring1 modules: module 3 excluded, forces still right
    cal = p / "calibration" / f"{CAL}.json"
    bad = _chain(case, p, case / TRIAL_LOG, cal)
    dyn = pd.read_parquet(p / f"dynamic/{TRIAL}.parquet")
    m3 = dyn[(dyn["ring"] == "ring1") & (dyn["module"] == 3)]
    assert (m3["failure"] == "calibration").all() and not m3["valid"].any()
    assert (bad["ring1_n_valid"] <= 5).all()
    truth = pd.read_parquet(clean.raw / "truth" / "trial_passive_1" / "ring1.parquet")
    m = truth.merge(bad, on="t_ns", suffixes=("_true", ""))
    ok = np.isfinite(m["ring1_fy_n"])
    assert ok.mean() > 0.99
    err = m.loc[ok, "ring1_fy_n"] - m.loc[ok, "fy_n_true"]
    span = np.ptp(m.loc[ok, "fy_n_true"])
    assert np.sqrt(np.mean(err**2)) < 0.15 * span


def test_calibration_with_a_pose_gap_in_a_hold(clean: Clean, case: Path, tmp_path: Path) -> None:
    """The first hold (about 1.5 .. 9.5 s) loses 3 s of pose: it is skipped with a warning and
    the fit from the six others matches the clean one."""
    damaged(clean.raw / CAL_LOG, case / CAL_LOG, drop(POSE, 3.0, 6.0))
    p = tmp_path / "processed"
    r = _calibrate(case, p, case / CAL_LOG)
    assert any("hold_start" in line and "skipped" in line for line in r.stderr_lines), r.stderr
    doc = json.loads((p / "calibration" / f"{CAL}.json").read_text())
    assert len(doc["holds"]) == len(clean.cal_doc["holds"]) - 1  # type: ignore[arg-type]
    for s, c in zip(doc["sensors"], clean.cal_doc["sensors"], strict=True):  # type: ignore
        assert not s["failed"]
        assert s["slope_counts_per_pa"] == pytest.approx(c["slope_counts_per_pa"], rel=1e-3)
        assert s["offset_counts"] == pytest.approx(c["offset_counts"], abs=0.1)


# ---- refused: one line, non-zero exit, nothing written ---------------------------------------


def test_ring_message_with_the_wrong_number_of_counts(
    clean: Clean, case: Path, tmp_path: Path
) -> None:
    log = damaged(clean.raw / TRIAL_LOG, case / TRIAL_LOG, short_counts(RING1, 5.0))
    bad = next(
        m for m in log.messages if m.topic == RING1 and len(m.obj["counts"]) == 5
    )  # the damaged one
    out = tmp_path / "processed"
    r = llpipe(
        "ingest", case / TRIAL_LOG, "--campaign", case / "campaign.toml", "--output", out / "t"
    )
    _refused(r, TRIAL_LOG, RING1, str(bad.t_ns), "counts has 5 values", out=out)


def test_ingest_of_a_log_that_is_not_there(case: Path, tmp_path: Path) -> None:
    out = tmp_path / "processed"
    r = llpipe(
        "ingest", case / "gone.mcap", "--campaign", case / "campaign.toml", "--output", out / "t"
    )
    _refused(r, "gone.mcap", "cannot open", out=out)


def test_truncated_log_power_cut(clean: Clean, case: Path, tmp_path: Path) -> None:
    data = (case / TRIAL_LOG).read_bytes()
    (case / TRIAL_LOG).write_bytes(data[: int(len(data) * 0.7)])
    out = tmp_path / "processed"
    manifest = case / "campaign.toml"
    r = llpipe("ingest", case / TRIAL_LOG, "--campaign", manifest, "--output", out / "ingest/t")
    _refused(r, TRIAL_LOG, "truncated", out=out)
    # --recover salvages what precedes the cut and says so; the forces never run past it
    r = _ok(
        llpipe(
            "ingest",
            case / TRIAL_LOG,
            "--campaign",
            manifest,
            "--output",
            out / "ingest/t",
            "--recover",
        )
    )
    assert any("recovered" in line for line in r.stderr_lines), r.stderr
    dyn = out / f"dynamic/{TRIAL}.parquet"
    _ok(
        llpipe(
            "dynamic",
            out / "ingest/t",
            "--campaign",
            manifest,
            "--calibration",
            clean.calibration,
            "--trial",
            TRIAL,
            "--output",
            dyn,
        )
    )
    _ok(llpipe("forces", dyn, "--campaign", manifest, "--output", out / "forces/t.parquet"))
    bad = pd.read_parquet(out / "forces/t.parquet")
    m = _merge(clean.forces, bad)
    assert set(m["_merge"]) == {"both", "left_only"}
    assert (
        m.loc[m["_merge"] == "both", "t_ns"].max() < m.loc[m["_merge"] == "left_only", "t_ns"].min()
    )
    # pressure samples after the last salvaged pose have no attitude, hence no force; where the
    # cut falls among the streams depends on the log's bytes
    last_pose = int(pd.read_parquet(out / "ingest/t/pose.parquet")["t_ns"].max())
    tail = (m["_merge"] == "both") & (m["t_ns"] > last_pose)
    assert bad.loc[bad["t_ns"] > last_pose, "fy_n"].isna().all()
    m = m[~tail]
    for col in ("ring1_fy_n", "fy_n", "fz_n"):
        _same_where_finite(m, col, rtol=1e-9, atol=1e-9)


def test_dynamic_without_its_calibration(clean: Clean, case: Path, tmp_path: Path) -> None:
    out = tmp_path / "processed"
    manifest = case / "campaign.toml"
    _ok(llpipe("ingest", case / TRIAL_LOG, "--campaign", manifest, "--output", out / "ingest/t"))
    before = tree(out)
    missing = out / "calibration" / "cal-1.json"
    r = llpipe(
        "dynamic",
        out / "ingest/t",
        "--campaign",
        manifest,
        "--calibration",
        missing,
        "--trial",
        TRIAL,
        "--output",
        out / f"dynamic/{TRIAL}.parquet",
    )
    _refused(r, "cal-1.json", "not found", out=out, before=before)
    missing.parent.mkdir()
    missing.write_text(clean.calibration.read_text()[:300])  # a calibration cut short
    before = tree(out)
    r = llpipe(
        "dynamic", out / "ingest/t", "--campaign", manifest, "--calibration", missing,
        "--trial", TRIAL, "--output", out / f"dynamic/{TRIAL}.parquet",
    )  # fmt: skip
    _refused(r, "cal-1.json", "cannot read calibration JSON", out=out, before=before)


def _edit(manifest: Path, old: str, new: str, count: int = 1) -> None:
    text = manifest.read_text()
    assert old in text, old
    manifest.write_text(text.replace(old, new, count))


MANIFEST_MISTAKES = [
    ("unknown-key", "radius_m = 0.1\n", "radius_m = 0.1\nradius_mm = 0.1\n", "vehicle.radius_mm"),
    ("missing-key", "radius_m = 0.1\n", "", "vehicle.radius_m: missing required key"),
    ("wrong-type", "adc_bits = 12", 'adc_bits = "12"', "vehicle.adc_bits: expected an integer"),
    ("wrong-length", "world_up = [0.0, 0.0, 1.0]", "world_up = [0.0, 1.0]", "vehicle.world_up"),
    (
        "module-count-not-the-logs",
        "module_angles_rad = [0.5235987755982988, ",
        "module_angles_rad = [",
        "/lateral_line/ring1: counts has 6 values, the manifest's ring has 5 modules at t = ",
    ),
    ("not-finite", "length_m = 1.12", "length_m = nan", "vehicle.length_m: must be finite"),
    ("bad-toml", 'name = "example-campaign"', 'name = "example-campaign', "not valid TOML"),
    (
        "trial-calibration-missing",
        'calibration = "cal-2"',
        'calibration = "cal-3"',
        "calibration: no calibration named 'cal-3'",
    ),
    (
        "duplicate-trial",
        'name = "pid-low-1"',
        'name = "passive-1"',
        "trial[1].name: duplicate trial name",
    ),
]


@pytest.mark.parametrize(
    ("label", "old", "new", "message"), MANIFEST_MISTAKES, ids=[m[0] for m in MANIFEST_MISTAKES]
)
def test_manifest_mistake_is_one_line_naming_the_key(
    case: Path, tmp_path: Path, label: str, old: str, new: str, message: str
) -> None:
    manifest = case / "campaign.toml"
    _edit(manifest, old, new)
    out = tmp_path / "processed"
    r = llpipe("ingest", case / TRIAL_LOG, "--campaign", manifest, "--output", out / "t")
    _refused(
        r, TRIAL_LOG if label.startswith("module-count") else "campaign.toml", message, out=out
    )


@pytest.mark.parametrize(
    ("label", "log", "message"),
    [
        ("outside-raw", "../calibration_1.mcap", "leaves the raw folder"),
        ("absolute", "/etc/passwd", "must be a path relative to the raw folder"),
        ("symlink-out", "link.mcap", "leaves the raw folder"),
        ("missing-log", "calibration_9.mcap", "does not exist"),
    ],
)
def test_manifest_log_paths_are_confined_to_the_raw_folder(
    case: Path, tmp_path: Path, label: str, log: str, message: str
) -> None:
    manifest = case / "campaign.toml"
    (tmp_path / "calibration_1.mcap").write_bytes((case / CAL_LOG).read_bytes())
    (case / "link.mcap").symlink_to(tmp_path / "calibration_1.mcap")
    _edit(manifest, 'log = "calibration_1.mcap"', f'log = "{log}"')
    out = tmp_path / "processed"
    r = llpipe(
        "--campaign",
        manifest,
        "--processed",
        out,
        "--reports",
        tmp_path / "reports",
        "--output",
        out / ".make/campaign.mk",
        module="pipeline.makerules",
    )
    _refused(r, "campaign.toml", "calibration[0].log", message, out=out)


# ---- hostile sizes -----------------------------------------------------------------------------


def _zstd_bomb_log(path: Path, claimed: int, actual: int) -> None:
    """An MCAP file whose one chunk claims ``claimed`` bytes but inflates to ``actual``."""
    import zstandard

    comp = zstandard.ZstdCompressor(level=1).compressobj()
    block = b"\x00" * (1 << 20)
    parts = [comp.compress(block) for _ in range(actual >> 20)]
    data = b"".join(parts) + comp.flush()

    def rec(op: int, body: bytes) -> bytes:
        return struct.pack("<BQ", op, len(body)) + body

    def s(x: str) -> bytes:
        return struct.pack("<I", len(x)) + x.encode()

    chunk = struct.pack("<QQQI", 0, 0, claimed, 0) + s("zstd") + struct.pack("<Q", len(data))
    magic = b"\x89MCAP0\r\n"
    body = rec(0x01, s("") + s("bomb")) + rec(0x06, chunk + data)
    crc = zlib.crc32(magic + body)
    body += rec(0x0F, struct.pack("<I", crc)) + rec(0x02, struct.pack("<QQI", 0, 0, 0))
    path.write_bytes(magic + body + magic)


def test_a_decompression_bomb_is_refused_without_inflating_it(tmp_path: Path) -> None:
    """A chunk whose header claims little but whose zstd data inflates to 256 MiB is refused
    with at most a few MiB allocated (tests/io covers a header that *claims* a huge size)."""
    from pipeline.errors import IngestError
    from pipeline.io.mcap_read import McapScan

    bomb = tmp_path / "bomb.mcap"
    _zstd_bomb_log(bomb, claimed=4096, actual=256 << 20)
    assert bomb.stat().st_size < 1 << 20
    tracemalloc.start()
    try:
        with pytest.raises(IngestError, match="bomb.mcap: .*chunk"):
            list(McapScan(bomb))
        list(McapScan(bomb, recover=True))  # recover mode drops it, also without inflating
        _cur, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 32 << 20, f"peak {peak / 2**20:.0f} MiB"


def test_ingest_refuses_the_bomb_in_one_line(case: Path, tmp_path: Path) -> None:
    _zstd_bomb_log(case / TRIAL_LOG, claimed=4096, actual=64 << 20)
    out = tmp_path / "processed"
    r = llpipe(
        "ingest", case / TRIAL_LOG, "--campaign", case / "campaign.toml", "--output", out / "t"
    )
    _refused(r, TRIAL_LOG, out=out)


def test_rewrite_without_damage_gives_the_clean_forces(
    clean: Clean, case: Path, tmp_path: Path
) -> None:
    """The damage helper itself is faithful: an undamaged rewrite gives the same forces."""
    damaged(clean.raw / TRIAL_LOG, case / TRIAL_LOG, lambda log: None)
    bad = _chain(case, tmp_path / "processed", case / TRIAL_LOG, clean.calibration)
    pd.testing.assert_frame_equal(bad, clean.forces)


# ---- the later stages on a damaged campaign ----------------------------------------------------


def test_later_stages_on_a_damaged_campaign(clean: Clean, tmp_path: Path) -> None:
    """A railed calibration module, a 3 s pose dropout and a ring that stops early, through
    calibration-report, robustness, pressure-figure, buoyancy, trials, export-mcap and report:
    each stage succeeds (carrying NaN, never inventing numbers) or refuses in one line."""
    raw = tmp_path / "raw"
    raw.mkdir()
    text = (clean.raw / "campaign.toml").read_text()
    first = text.index("[[trial]]")
    text = text[: text.index("[[trial]]", first + 1)]  # one trial (passive-1, on cal-1)
    text = text.replace('[[calibration]]\nname = "cal-2"\nlog = "calibration_2.mcap"\n', "")
    (raw / "campaign.toml").write_text(text)
    damaged(clean.raw / CAL_LOG, raw / CAL_LOG, rail_module(RING1, 3, 4095))

    def trial_damage(log: Log) -> None:
        drop(POSE, 9.0, 12.0)(log)
        drop(RING2, 11.0, 1e9)(log)

    damaged(clean.raw / TRIAL_LOG, raw / TRIAL_LOG, trial_damage)
    p, rep, m = tmp_path / "processed", tmp_path / "reports", raw / "campaign.toml"
    _chain(raw, p, raw / TRIAL_LOG)
    ing_cal, ing = p / "ingest/cal", p / "ingest/t"
    dyn, frc = p / f"dynamic/{TRIAL}.parquet", p / f"forces/{TRIAL}.parquet"
    cal = p / "calibration" / f"{CAL}.json"
    # makerules' layout for the stages that find files by name
    (p / "ingest/calibration_1").symlink_to(ing_cal)
    (p / "ingest/trial_passive_1").symlink_to(ing)
    r = llpipe(
        "robustness", dyn, "--campaign", m, "--trial", TRIAL, "--ring", "ring1", "--reports", rep
    )
    _refused(r, TRIAL, "ring1", "module 3", out=rep / "figures")  # no full ring1 ever
    runs = [
        llpipe(
            "calibration-report",
            cal,
            "--ingest",
            ing_cal,
            "--campaign",
            m,
            "--reports",
            rep,
            "--output",
            rep / "calibration/cal-1.html",
        ),
        llpipe(
            "robustness",
            dyn,
            "--campaign",
            m,
            "--trial",
            TRIAL,
            "--ring",
            "ring2",
            "--reports",
            rep,
        ),
        llpipe("pressure-figure", dyn, "--campaign", m, "--reports", rep),
        llpipe("buoyancy", "--campaign", m, "--processed", p, "--reports", rep),
        llpipe("trials", "--campaign", m, "--processed", p, "--reports", rep),
        llpipe(
            "export-mcap",
            "--ingest",
            ing,
            "--dynamic",
            dyn,
            "--forces",
            frc,
            "--trial",
            TRIAL,
            "--output",
            rep / "replay/t.mcap",
        ),
        llpipe("report", "--campaign", m, "--processed", p, "--reports", rep),
    ]
    for r in runs:
        _ok(r)
    assert any("left out" in line for line in runs[1].stderr_lines), runs[1].stderr
    for what in ("tracking error from only", "force statistics from only"):  # partial coverage
        assert any(what in line for line in runs[4].stderr_lines), runs[4].stderr
    html = (rep / "calibration/cal-1.html").read_text()
    assert "rail" in html.lower()
    # the replay carries no invented force where the forces table has none
    from mcap.reader import make_reader

    forces = pd.read_parquet(frc)
    nan_t = set(forces.loc[forces["fy_n"].isna(), "t_ns"].tolist())
    assert len(nan_t) > 500
    with open(rep / "replay/t.mcap", "rb") as f:
        exported = [
            json.loads(msg.data)
            for _s, ch, msg in make_reader(f).iter_messages(topics=["/llpipe/forces"])
        ]
    assert len(exported) == len(forces)
    for e in exported:
        t = e["timestamp"]["sec"] * 1_000_000_000 + e["timestamp"]["nsec"]
        assert ("fy_n" not in e) == (t in nan_t)  # a missing force is left out (no null)
    assert not [x for x in tree(tmp_path) if Path(x).name.startswith(".")], "stray temporaries"


# ---- issue 17: damaged-log gaps on the example campaign -------------------------------------


def _chunks(log: Path) -> list[tuple[int, int, int, int]]:
    """(start offset, length, first and last message log time) of every chunk."""
    from mcap.reader import make_reader

    with open(log, "rb") as f:
        s = make_reader(f).get_summary()
    assert s is not None
    return [
        (ci.chunk_start_offset, ci.chunk_length, ci.message_start_time, ci.message_end_time)
        for ci in s.chunk_indexes
    ]


@pytest.mark.parametrize("how", ["crc", "opcode"])
def test_a_lost_chunk_is_counted_per_topic_and_never_a_stuck_module(
    clean: Clean, case: Path, tmp_path: Path, how: str
) -> None:
    """Gaps 1 and 3: a chunk dropped (bad CRC) or skipped (damaged opcode byte) under
    --recover: every lost message is reported against the summary, per topic, and the hole it
    leaves is a gap, not a stuck module."""
    log = case / TRIAL_LOG
    damaged(log, log, lambda _log: None, chunk_size=64 * 1024)  # ~1 s chunks
    chunks = _chunks(log)
    assert len(chunks) >= 5
    start, length, t_a, t_b = chunks[len(chunks) // 2]
    data = bytearray(log.read_bytes())
    if how == "crc":
        data[start + length - 5] ^= 0xFF
    else:
        data[start] = 0x86  # a private opcode: skipped as an unknown record
    log.write_bytes(bytes(data))
    p = tmp_path / "processed"
    manifest = case / "campaign.toml"
    r = llpipe("ingest", log, "--campaign", manifest, "--output", p / "ingest/t", "--recover")
    _ok(r)
    doc = _ingest_json(p)
    rec = doc["recovered"]
    assert isinstance(rec, dict)
    assert rec["messages_lost"] > 0  # type: ignore[operator]
    assert rec["messages_lost"] == rec["messages_in_summary"] - doc["n_messages"]  # type: ignore[operator]
    by_topic = rec["messages_lost_by_topic"]
    assert isinstance(by_topic, dict) and sum(by_topic.values()) == rec["messages_lost"]
    assert RING1 in by_topic and "lost per topic" in r.stderr
    assert not [w for w in doc["warnings"] if "absent" in w]  # type: ignore[attr-defined]
    clean_doc = json.loads((clean.processed / "ingest/t/ingest.json").read_text())
    stuck_before = [f for f in clean_doc["failures"] if f["kind"] == "stuck"]
    stuck = [f for f in doc["failures"] if f["kind"] == "stuck"]  # type: ignore[attr-defined]
    assert stuck == stuck_before, stuck
    assert "stuck" not in _problems(p) or stuck_before
    gaps = doc["streams"]["ring1"]["gaps"]  # type: ignore[index]
    assert gaps["longest_s"] > 0.5 * (t_b - t_a) / 1e9, (by_topic, gaps)  # the hole: a gap


@pytest.fixture(scope="module")
def ros2_trial(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A ROS 2 clean campaign's raw folder (its trial log is read, with the JSON campaign's
    manifest: one repeat, 9 logs written instead of 17, as chunk swaps need no twin)."""
    raw = tmp_path_factory.mktemp("reliability-ros2") / "raw"
    r = llpipe(
        "synth", "--output", raw, "--duration-scale", "0.1", "--clean", "--repeats", "1",
        "--encoding", "ros2",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    return raw


@pytest.mark.parametrize("encoding", ["json", "ros2"])
def test_inspect_and_ingest_agree_on_swapped_chunks(
    case: Path, ros2_trial: Path, tmp_path: Path, encoding: str
) -> None:
    """Issue 29: two chunks swapped, alone or with their MessageIndex records, first, middle
    and last pair: ``inspect`` exits 2 exactly when plain ``ingest`` refuses (a swap that puts
    a channel's messages before its Channel record is refused; a later swap is disorder that
    ingest sorts, and then both accept)."""
    log = tmp_path / TRIAL_LOG
    rechunk((case if encoding == "json" else ros2_trial) / TRIAL_LOG, log, 64 * 1024)
    data = log.read_bytes()
    n = len(_chunks(log))
    assert n >= 3, n
    manifest = case / "campaign.toml"
    outcomes = set()
    for i in sorted({0, n // 2, n - 2}):
        for with_indexes in (False, True):
            bad = tmp_path / f"swap-{i}-{with_indexes}.mcap"
            bad.write_bytes(swap_chunks(data, i, with_indexes))
            out = tmp_path / f"out-{i}-{with_indexes}"
            ing = llpipe("ingest", bad, "--campaign", manifest, "--output", out)
            ins = llpipe("inspect", bad, "--campaign", manifest)
            assert "Traceback" not in ing.stderr + ins.stderr + ins.stdout
            refused = ing.returncode != 0
            assert ins.returncode == (2 if refused else 0), (i, with_indexes, ing.stderr, ins)
            if refused:
                assert len(ing.stderr_lines) == 1 and bad.name in ing.stderr
                assert len(ins.stderr_lines) == 1 and bad.name in ins.stderr
                assert not out.exists()
            outcomes.add(refused)
    assert outcomes == {True, False}  # both kinds of swap are in the set


# ---- issue 17: faults of the machine ---------------------------------------------------------


def _fsize_limit(limit: int) -> Callable[[], None]:
    def set_limit() -> None:
        import resource
        import signal

        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG instead of being killed
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return set_limit


def test_a_full_disk_is_one_error_naming_the_file_and_keeps_the_old_output(
    clean: Clean, case: Path, tmp_path: Path
) -> None:
    """RLIMIT_FSIZE: any file beyond 200 kB fails with EFBIG, as a full disk fails with
    ENOSPC; the earlier output stays whole and nothing else is left."""
    out = tmp_path / "processed" / "ingest" / "t"
    manifest = case / "campaign.toml"
    _ok(llpipe("ingest", case / TRIAL_LOG, "--campaign", manifest, "--output", out))
    before = {k: (out / k).read_bytes() for k in tree(out)}
    r = llpipe(
        "ingest",
        case / TRIAL_LOG,
        "--campaign",
        manifest,
        "--output",
        out,
        preexec_fn=_fsize_limit(200_000),
    )
    _refused(r, str(out), "cannot write: File too large", out=out, before=set(before))
    assert {k: (out / k).read_bytes() for k in tree(out)} == before
    assert tree(out.parent) == {"t"} | {f"t/{k}" for k in before}  # no temporary left
    frc = tmp_path / "forces.parquet"
    r = llpipe(
        "forces",
        clean.processed / f"dynamic/{TRIAL}.parquet",
        "--campaign",
        manifest,
        "--output",
        frc,
        preexec_fn=_fsize_limit(20_000),
    )
    _refused(r, str(frc), "File too large", out=tmp_path / "none")
    assert not frc.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


needs_mounts = pytest.mark.skipif(
    not mount_namespaces(), reason="cannot mount in a private namespace (needs CAP_SYS_ADMIN)"
)


@needs_mounts
def test_a_really_full_disk(case: Path, tmp_path: Path) -> None:
    """A 64 kB tmpfs: ENOSPC in the middle of ingest is one line naming the output."""
    disk = tmp_path / "disk"
    disk.mkdir()
    out = disk / "ingest" / "t"
    r = llpipe(
        "ingest",
        case / TRIAL_LOG,
        "--campaign",
        case / "campaign.toml",
        "--output",
        out,
        wrap=in_mount_namespace(f"mount -t tmpfs -o size=64k tmpfs '{disk}'"),
    )
    _refused(r, str(out), "No space left on device", out=disk)


@needs_mounts
def test_a_read_only_raw_works_and_a_read_only_output_is_one_error(
    clean: Clean, case: Path, tmp_path: Path
) -> None:
    """RAW mounted read-only (inputs are only read): the chain gives the clean forces; an
    output folder on a read-only mount is refused at once, in one line."""
    hashes = {n: (case / n).read_bytes() for n in tree(case)}
    ro = in_mount_namespace(f"mount --bind -o ro '{case}' '{case}'")
    p = tmp_path / "processed"
    manifest = case / "campaign.toml"
    cal = clean.calibration
    r = llpipe("ingest", case / TRIAL_LOG, "--campaign", manifest, "--output", p / "t", wrap=ro)
    _ok(r)
    dyn = p / "dyn.parquet"
    args = ("--campaign", manifest, "--calibration", cal, "--trial", TRIAL, "--output", dyn)
    _ok(llpipe("dynamic", p / "t", *args, wrap=ro))
    _ok(llpipe("forces", dyn, "--campaign", manifest, "--output", p / "f.parquet", wrap=ro))
    pd.testing.assert_frame_equal(pd.read_parquet(p / "f.parquet"), clean.forces)
    assert {n: (case / n).read_bytes() for n in tree(case)} == hashes
    locked = tmp_path / "locked"
    locked.mkdir()
    r = llpipe(
        "ingest",
        case / TRIAL_LOG,
        "--campaign",
        manifest,
        "--output",
        locked / "t",
        wrap=in_mount_namespace(f"mount --bind -o ro '{locked}' '{locked}'"),
    )
    _refused(r, str(locked / "t"), "Read-only file system", out=locked)


def test_an_output_folder_without_permission_is_one_error(clean: Clean, tmp_path: Path) -> None:
    """As root file modes do not bite: the stage runs as user nobody (setpriv) on a folder
    it may read but not write."""
    import shutil as sh
    import tempfile

    if sh.which("setpriv") is None or os.geteuid() != 0:
        pytest.skip("needs root and setpriv to run a stage as another user")
    import subprocess
    import sys

    nobody = ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups"]
    probe = subprocess.run([*nobody, sys.executable, "-c", "import pipeline"], capture_output=True)
    if probe.returncode != 0:  # e.g. the checkout lies below a folder only root may enter
        pytest.skip("user nobody cannot import the checkout's package (folder permissions)")
    shared = Path(tempfile.mkdtemp(prefix="llpipe-perm-", dir="/tmp"))
    try:
        shared.chmod(0o755)
        raw = shared / "raw"  # the output beside the raw folder (never inside it)
        raw.mkdir(mode=0o755)
        for name in ("campaign.toml", TRIAL_LOG):
            sh.copy(clean.raw / name, raw / name)
        out = shared / "processed"
        out.mkdir()  # root's, mode 0755: nobody cannot write it
        r = llpipe(
            "ingest",
            raw / TRIAL_LOG,
            "--campaign",
            raw / "campaign.toml",
            "--output",
            out / "t",
            wrap=nobody,
        )
        _refused(r, str(out / "t"), "Permission denied", out=out)
    finally:
        sh.rmtree(shared, ignore_errors=True)


def test_paths_with_spaces_and_non_ascii_characters(clean: Clean, tmp_path: Path) -> None:
    """Every stage takes such paths; make, which cannot, refuses them at once in one line."""
    raw = tmp_path / "räw data ü"
    raw.mkdir()
    for name in ("campaign.toml", TRIAL_LOG, CAL_LOG):
        shutil.copy(clean.raw / name, raw / name)
    forces = _chain(raw, tmp_path / "prôcessed out", raw / TRIAL_LOG)
    pd.testing.assert_frame_equal(forces, clean.forces)
    import subprocess

    r = subprocess.run(
        ["make", "-C", str(REPO_ROOT), "all", f"RAW={raw}", f"PROCESSED={tmp_path / 'p'}"],
        capture_output=True,
        text=True,
        env={k: v for k, v in os.environ.items() if not k.startswith("MAKE")},
        timeout=60,
    )
    assert r.returncode != 0
    assert "spaces" in r.stderr and r.stderr.count("\n") <= 2, r.stderr
    assert not (tmp_path / "p").exists()
