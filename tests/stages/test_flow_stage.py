"""`llpipe flow` as a stage: its outputs, one-line errors, inputs left alone (docs/flow.md).

Accuracy against a known flow is in tests/physics/test_flow_inversion.py (brute-force potential
flow) and tests/test_end_to_end_flow.py (the example campaign's truth).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
from click.testing import CliRunner
from conftest import Built

from pipeline.cli import main
from pipeline.physics.attitude import quaternion_from_roll_pitch_yaw

QUANTITIES = (
    ("rel_accel", "m_s2"),
    ("rel_flow", "m_s"),
    ("flow_accel_world", "m_s2"),
    ("flow_world", "m_s"),
)


def _digest(folder: Path) -> dict[str, str]:
    return {
        str(p): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def _add_pose(b: Built) -> None:
    """The builder's ingest folder has no mocap positions or quaternions: a hull held at the
    origin (1e-4 m of noise at 120 Hz) with the builder's attitude."""
    ingest = Path(b.ingest_dir)
    al = pd.read_parquet(ingest / "aligned.parquet")
    roll, pitch = al["roll_rad"].to_numpy(), al["pitch_rad"].to_numpy()
    q = quaternion_from_roll_pitch_yaw(
        np.nan_to_num(roll), np.nan_to_num(pitch), 0.0 * roll, b.campaign.vehicle.world_up
    )
    q[~np.isfinite(roll)] = np.nan
    for j, c in enumerate(("qx", "qy", "qz", "qw")):
        al[c] = q[:, j]
    al.to_parquet(ingest / "aligned.parquet", index=False)
    t = al["t_ns"].to_numpy()
    t_pose = np.arange(t.min(), t.max(), 8_333_333, dtype=np.int64)
    rng = np.random.default_rng(0)
    pos = rng.normal(0.0, 1e-4, (t_pose.size, 3))
    first = (al["ring"] == "ring1").to_numpy() & np.isfinite(roll)
    t1 = t[first].astype(float)
    qp = quaternion_from_roll_pitch_yaw(
        np.interp(t_pose, t1, roll[first]),
        np.interp(t_pose, t1, pitch[first]),
        np.zeros(t_pose.size),
        b.campaign.vehicle.world_up,
    )
    pose = {"t_ns": t_pose, "x_m": pos[:, 0], "y_m": pos[:, 1], "z_m": pos[:, 2]}
    pose |= {c: qp[:, j] for j, c in enumerate(("qx", "qy", "qz", "qw"))}
    pd.DataFrame(pose).to_parquet(ingest / "pose.parquet", index=False)


def _prepare(b: Built) -> tuple[Path, Path, Path]:
    _add_pose(b)
    raw = Path(b.ingest_dir).parent.parent  # holds the manifest: outputs go beside it
    root = raw.parent / f"{raw.name}-processed"
    dyn = root / "dynamic" / "trial-a.parquet"
    frc = root / "forces" / "trial-a.parquet"
    runner = CliRunner()
    for args in (
        ["dynamic", str(b.ingest_dir), "--campaign", str(b.campaign_path),
         "--calibration", str(b.calibration_path), "--output", str(dyn)],
        ["forces", str(dyn), "--campaign", str(b.campaign_path), "--output", str(frc)],
    ):  # fmt: skip
        r = runner.invoke(main, args)
        assert r.exit_code == 0, r.output
    return root, dyn, frc


def _flow(b: Built, dyn: Path, frc: Path, out: Path, *extra: str):  # type: ignore[no-untyped-def]
    args = ["flow", str(dyn), "--forces", str(frc), "--ingest", str(b.ingest_dir)]
    args += ["--campaign", str(b.campaign_path), "--output", str(out), *extra]
    return CliRunner().invoke(main, args)


def test_outputs_and_their_contract(builder: Callable[..., Built]) -> None:
    b = builder(duration_s=40.0)
    root, dyn, frc = _prepare(b)
    before = _digest(root / "dynamic") | _digest(root / "forces") | _digest(Path(b.ingest_dir))
    out = root / "flow" / "trial-a.parquet"
    r = _flow(b, dyn, frc, out)
    assert r.exit_code == 0, r.output
    after = _digest(root / "dynamic") | _digest(root / "forces") | _digest(Path(b.ingest_dir))
    assert before == after  # inputs never modified
    f = pd.read_parquet(out)
    np.testing.assert_array_equal(f["t_ns"], pd.read_parquet(frc)["t_ns"])
    for ring in ("ring1", "ring2"):
        for q, unit in QUANTITIES:
            cols = [f"{ring}_{q}_{a}_{unit}" for a in ("y", "z", "y_se", "z_se")]
            flag = f[f"{ring}_{q}_observable"].to_numpy()
            assert f[f"{ring}_{q}_observable"].dtype == bool
            if q.endswith("accel"):  # every sample with a fit and a pose
                assert flag.mean() > 0.9, (ring, q, flag.mean())
            values = f[cols].to_numpy()
            # a flag, not a number: NaN exactly where not observable
            assert np.isfinite(values[flag]).all()
            assert np.isnan(values[~flag]).all()
            assert (values[flag][:, 2:] > 0).all()
    # the velocity is not flagged within 3 time constants of the disturbance's onset (the
    # high-pass's transients, docs/flow.md "Flags")
    from pipeline import layout
    from pipeline.io.sidecars import read_quiet_window

    quiet = read_quiet_window(layout.dynamic_sidecar(dyn))
    assert quiet is not None
    settle_ns = 3.0 / (2 * np.pi * 0.1) * 1e9
    near = np.abs(f["t_ns"].to_numpy() - quiet[1]) < settle_ns
    assert near.any() and not f["ring1_rel_flow_observable"].to_numpy()[near].any()
    side = json.loads((root / "flow" / "trial-a.flow.json").read_text())
    assert side["trial"] == "trial-a" and side["hydrodynamics"] == "measured"
    assert set(side["rings"]) == {"ring1", "ring2"}
    for summary in side["rings"].values():
        assert {"dominant_frequency_hz", "amplitude_m_s", "direction_deg", "kc"} <= set(summary)
        # the measured model's passes contract (docs/flow.md "source"): a small loop gain
        assert summary["converged"] and summary["iteration_gain"] < 0.5
    # the stated SE's budget (docs/flow.md "The budget of the stated SE") is that SE's own
    # decomposition: its shares sum to one and its se_rms is the column's RMS where flagged
    disturbed = f["t_ns"].to_numpy() > quiet[1]
    for ring, summary in side["rings"].items():
        budget = summary["se_budget"]
        assert set(budget) == {"rel_accel", "flow_accel_world", "rel_flow"}
        assert {"latency", "noise", "mocap", "f4_mean_removal"} <= set(budget["rel_accel"]["y"])
        assert {"V1_noise", "V3_latency", "V8_start"} <= set(budget["rel_flow"]["y"])
        for q, per_axis in budget.items():
            unit = "m_s2" if "accel" in q else "m_s"
            ok = f[f"{ring}_{q}_observable"].to_numpy() & disturbed
            for axis, rec in per_axis.items():
                assert rec is not None, (ring, q, axis)
                shares = [v for k, v in rec.items() if k != "se_rms"]
                assert min(shares) >= 0 and abs(sum(shares) - 1.0) < 1e-6, (ring, q, axis)
                se = f[f"{ring}_{q}_{axis}_se_{unit}"].to_numpy()[ok]
                assert abs(rec["se_rms"] / np.sqrt(np.mean(se**2)) - 1.0) < 1e-9


def test_bad_inputs_are_one_line(builder: Callable[..., Built]) -> None:
    b = builder(duration_s=20.0)
    root, dyn, frc = _prepare(b)
    out = root / "flow" / "trial-a.parquet"
    r = _flow(b, dyn, root / "nope.parquet", out)
    assert r.exit_code == 2 and "nope.parquet: missing input file" in r.output
    assert len(r.output.strip().splitlines()) == 1
    r = _flow(b, dyn, frc, out, "--crossover-hz", "500")
    assert r.exit_code == 2 and "Nyquist" in r.output
    r = _flow(b, dyn, frc, out, "--crossover-hz", "0")
    assert r.exit_code == 2 and "must be positive" in r.output
    pd.read_parquet(frc).iloc[1:].to_parquet(root / "short.parquet")
    r = _flow(b, dyn, root / "short.parquet", out)
    assert r.exit_code == 2 and "does not match" in r.output
    assert not out.exists()  # nothing written on a failure


def test_mode_1_low_pass_removes_the_ports_white_noise(builder: Callable[..., Built]) -> None:
    """(F1) the default 8 Hz low-pass of m_1: above the flow's 3 Hz the relative acceleration
    holds only the ports' white noise, which it removes: the sample-to-sample differences, all
    noise at 200 Hz, shrink by more than 2x (here 2.7x: what is left is the mocap's hull
    acceleration, the same in both runs), and the white part of the standard error goes with
    it; ``--lowpass-hz 0`` keeps the unfiltered inversion."""
    b = builder(duration_s=30.0)
    root, dyn, frc = _prepare(b)
    runs = {}
    for name, extra in (("filtered", ()), ("raw", ("--lowpass-hz", "0"))):
        out = root / "flow" / f"{name}.parquet"
        r = _flow(b, dyn, frc, out, *extra)
        assert r.exit_code == 0, r.output
        runs[name] = pd.read_parquet(out)
        side = json.loads((root / "flow" / f"{name}.flow.json").read_text())
        assert side["lowpass_hz"] == (8.0 if name == "filtered" else None)
    for c in ("ring1_rel_accel_y_m_s2", "ring1_rel_accel_z_m_s2"):
        jumps = {k: float(np.nanstd(np.diff(f[c].to_numpy()))) for k, f in runs.items()}
        assert jumps["filtered"] < jumps["raw"] / 2, jumps
    se = {k: float(np.nanmedian(f["ring1_rel_accel_y_se_m_s2"])) for k, f in runs.items()}
    assert se["filtered"] < se["raw"], se
    r = _flow(b, dyn, frc, root / "flow" / "bad.parquet", "--lowpass-hz", "500")
    assert r.exit_code == 2 and "Nyquist" in r.output
    assert len(r.output.strip().splitlines()) == 1
