"""Synthetic stage inputs built directly in the agreed formats (docs/contracts.md).

A small campaign (two rings of six modules) whose trials have a known sway trajectory, a known
plate sine and known forces, so the trial metrics and the MCAP export can be checked against
numbers fixed here rather than against another stage's output.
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
    on = tps > QUIET_S[1]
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


@pytest.fixture
def make_campaign(tmp_path: Path) -> Callable[[list[TrialSpec]], SynthCampaign]:
    """Factory: write a manifest (with empty log files) and the processed inputs."""

    def make(specs: list[TrialSpec]) -> SynthCampaign:
        raw = tmp_path / "raw"
        raw.mkdir(exist_ok=True)
        (raw / "calibration_1.mcap").write_bytes(b"cal")
        for s in specs:
            (raw / f"{s.name}.mcap").write_bytes(s.name.encode())
        manifest = raw / "campaign.toml"
        manifest.write_text(manifest_text([(s.name, s.controller, s.disturbance) for s in specs]))
        processed = tmp_path / "processed"
        rng = np.random.default_rng(7)
        for s in specs:
            write_trial(processed, s, rng)
        return SynthCampaign(manifest, processed, tmp_path / "reports", {s.name: s for s in specs})

    return make
