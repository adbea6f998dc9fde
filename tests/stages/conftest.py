"""Builder of synthetic ingest folders and calibrations with known truth, from the physics.

The ingest and calibrate stages are written in parallel, so these tests build their outputs
(docs/contracts.md "ingest" and "calibrate") directly: a hull that rests at a fixed attitude
during a quiet window, then rolls (up to ``roll_max_deg``) and pitches while an oscillating
cross flow (the corrected S(27) field of :func:`pipeline.physics.flow.pressure_coefficients`)
acts on it. Readings are static + dynamic + hysteresis offset, through the ADC model with
Gaussian noise, quantisation and the 5-95 % clamp; failures are injected on request.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd
import pytest
from calib_fixtures import cal_log  # noqa: F401  (fixture of the calibration tests)

from pipeline.config import Campaign, load_campaign
from pipeline.physics.attitude import gravity_from_roll_pitch
from pipeline.physics.flow import pressure_coefficients
from pipeline.physics.forces import ring_force
from pipeline.physics.fourier import module_readings
from pipeline.physics.hydrostatics import height_m, static_reading
from pipeline.physics.sensor import counts_from_dp, quantise

FloatArray = npt.NDArray[np.float64]

GAMMA = [np.pi / 6 * (2 * k + 1) for k in range(6)]
ALPHA = np.pi / 3
RING_NAMES = ("ring1", "ring2")
#: ring2's extra keys in ``build(ring2_absolute=True)``: absolute modules, a narrower section
ABSOLUTE_RING = "ports = 1\nradius_m = 0.07\nx_m = -0.28\nadc_bits = 17\n"


@dataclass(frozen=True)
class Failure:
    """An injected failure: ``kind`` in rail_high, rail_low, silent, stuck."""

    ring: str
    module: int
    kind: str
    t_from_s: float
    t_to_s: float = float("inf")


@dataclass
class Built:
    """What the builder wrote, and the truth."""

    campaign_path: Path
    campaign: Campaign
    ingest_dir: Path
    calibration_path: Path
    t_ns: dict[str, npt.NDArray[np.int64]]
    truth_fy: dict[str, FloatArray]
    truth_fz: dict[str, FloatArray]
    truth_offset_pa: dict[str, FloatArray]
    truth_dynamic_pa: dict[str, FloatArray]
    disturbance_start_ns: int
    quiet_s: float
    extra: dict[str, Any] = field(default_factory=dict)

    def disturbance(self, ring: str = "ring1") -> npt.NDArray[np.bool_]:
        """Samples of the disturbance part of the trial (from 1 s after its start)."""
        out: npt.NDArray[np.bool_] = self.t_ns[ring] >= self.disturbance_start_ns + 1_000_000_000
        return out

    @property
    def truth_vehicle_fy(self) -> FloatArray:
        return self.truth_fy["ring1"] + self.truth_fy["ring2"]


def _ramp(t: FloatArray, t0: float, width: float = 1.0) -> FloatArray:
    x = np.clip((t - t0) / width, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def build(
    root: Path,
    *,
    duration_s: float = 20.0,
    rate_hz: float = 200.0,
    quiet_s: float = 5.0,
    roll_max_deg: float = 30.0,
    rest_roll_deg: float = 10.0,
    flow_amplitude_m_s: float = 0.5,
    noise_counts: float = 1.5,
    noiseless: bool = False,
    events: bool = True,
    plate: bool = True,
    failures: Sequence[Failure | tuple[Any, ...]] = (),
    calibration_failed: Sequence[tuple[str, int]] = (),
    ring2_time_shift_ns: int = 0,
    quiet_window_s: tuple[float, float] | None = None,
    pose_gap_s: tuple[float, float] | None = None,
    seed: int = 1,
    trial: str = "trial-a",
    ring2_absolute: bool = False,
) -> Built:
    """Write campaign.toml, an ingest folder and a calibration JSON under ``root``.

    ``ring2_absolute``: ring2 is a ring of absolute modules (``ports = 1``) on a narrower hull
    section (R = 0.07 m, 0.28 m aft), its readings P(gamma_k) plus the head of its depth (H1)
    with the vehicle heaving 5 cm about z = -0.6 m; the aligned table then carries positions.
    """
    rng = np.random.default_rng(seed)
    root.mkdir(parents=True, exist_ok=True)
    qw = f"quiet_window_s = [{quiet_window_s[0]}, {quiet_window_s[1]}]\n" if quiet_window_s else ""
    rings_toml = "".join(
        f"""
[[vehicle.rings]]
name = "{name}"
segment_length_m = 0.56
port_separation_rad = {ALPHA!r}
module_angles_rad = {GAMMA!r}
{ABSOLUTE_RING if ring2_absolute and name == "ring2" else ""}"""
        for name in RING_NAMES
    )
    (root / "campaign.toml").write_text(
        f"""name = "fixture"

[vehicle]
radius_m = 0.1
length_m = 1.12
fluid_density_kg_m3 = 998.0
gravity_m_s2 = 9.81
adc_bits = 12
{rings_toml}
[[calibration]]
name = "cal-1"
log = "calibration_1.mcap"

[[trial]]
name = "{trial}"
log = "{trial}.mcap"
calibration = "cal-1"
controller = "passive"
disturbance = "low"
{qw}""",
        encoding="utf-8",
    )
    campaign = load_campaign(root / "campaign.toml", check_logs=False)
    v = campaign.vehicle
    ingest = root / "ingest" / trial
    ingest.mkdir(parents=True)
    t0_ns = 1_700_000_000_000_000_000
    n = int(duration_s * rate_hz)
    sensors: list[dict[str, Any]] = []
    aligned: list[pd.DataFrame] = []
    built = Built(
        campaign_path=root / "campaign.toml",
        campaign=campaign,
        ingest_dir=ingest,
        calibration_path=root / "cal-1.json",
        t_ns={},
        truth_fy={},
        truth_fz={},
        truth_offset_pa={},
        truth_dynamic_pa={},
        disturbance_start_ns=t0_ns + int(quiet_s * 1e9),
        quiet_s=quiet_s,
    )
    for r_i, ring in enumerate(v.rings):
        shift = ring2_time_shift_ns if r_i == 1 else 0
        t_ns = t0_ns + shift + np.round(np.arange(n) * 1e9 / rate_hz).astype(np.int64)
        t = (t_ns - t0_ns) * 1e-9
        ramp = _ramp(t, quiet_s)
        tau = t - quiet_s
        roll = np.deg2rad(rest_roll_deg + (roll_max_deg - rest_roll_deg) * ramp * np.sin(0.9 * tau))
        pitch = np.deg2rad(3.0 + 4.0 * ramp * np.sin(0.6 * tau))
        g_b = gravity_from_roll_pitch(roll, pitch)
        w = 2 * np.pi * 0.5
        amp = flow_amplitude_m_s * (1.0 - 0.2 * r_i)
        vy = amp * ramp * np.sin(w * tau + 0.3 * r_i)
        vz = 0.2 * amp * ramp * np.sin(0.5 * w * tau)
        v_rel = np.stack([vy, vz], axis=-1)
        dv = np.gradient(v_rel, t, axis=0)
        coef = pressure_coefficients(v_rel, dv, ring.radius_m, v.fluid_density_kg_m3, 0.1)
        dyn = module_readings(coef, ring.gamma, ring.port_separation_rad, ring.absolute)
        fy, fz = ring_force(coef, ring.radius_m, ring.segment_length_m)
        z_m = -0.6 + 0.05 * np.sin(0.4 * t)
        pos = np.stack([np.full(n, 1.0), np.full(n, 2.0), z_m], axis=-1)
        stat = static_reading(
            g_b,
            height_m(pos, v.world_up),
            ring.gamma,
            ring.port_separation_rad,
            v.fluid_density_kg_m3,
            v.gravity_m_s2,
            ring.radius_m,
            ring.absolute,
            ring.x_m,
        )
        hyst = rng.uniform(-30, 30, ring.n_modules)
        slope = rng.uniform(0.5, 0.7, ring.n_modules)
        offset = rng.uniform(1900, 2200, ring.n_modules)
        if ring.absolute:  # pascals with a gain error; the offset holds the atmosphere
            slope = 1.0 + rng.normal(0, 1e-3, ring.n_modules)
            offset = slope * 101325.0 + rng.normal(0, 75, ring.n_modules)
        ideal = counts_from_dp(dyn + stat + hyst, slope, offset)
        if noiseless:
            counts = ideal
        else:
            counts = quantise(ideal + rng.normal(0, noise_counts, ideal.shape), ring.adc_bits)
        for f_any in failures:
            f = f_any if isinstance(f_any, Failure) else Failure(*f_any)
            if f.ring != ring.name:
                continue
            sel = (t >= f.t_from_s) & (t < f.t_to_s)
            k = f.module - 1
            if f.kind == "rail_high":
                counts[sel, k] = v.adc_max
            elif f.kind == "rail_low":
                counts[sel, k] = 0.0
            elif f.kind == "silent":
                counts[sel, k] = np.nan
            elif f.kind == "stuck":
                counts[sel, k] = counts[np.flatnonzero(sel)[0], k]
            else:
                raise ValueError(f.kind)
        pd.DataFrame(
            {"t_ns": t_ns, **{f"m{k + 1}_counts": counts[:, k] for k in range(ring.n_modules)}}
        ).to_parquet(ingest / f"{ring.name}.parquet", index=False)
        pose_valid = np.ones(n, dtype=bool)
        if pose_gap_s is not None:
            pose_valid &= ~((t >= pose_gap_s[0]) & (t < pose_gap_s[1]))
        g_w = np.where(pose_valid[:, None], g_b, np.nan)
        plate_pos = 0.02 * ramp * np.sin(w * tau)
        aligned.append(
            pd.DataFrame(
                {
                    "ring": ring.name,
                    "t_ns": t_ns,
                    "pose_valid": pose_valid,
                    "gx": g_w[:, 0],
                    "gy": g_w[:, 1],
                    "gz": g_w[:, 2],
                    "roll_rad": np.where(pose_valid, roll, np.nan),
                    "pitch_rad": np.where(pose_valid, pitch, np.nan),
                    "plate_position_m": plate_pos if plate else np.nan,
                    "plate_valid": np.full(n, plate),
                }
                | ({"x_m": pos[:, 0], "y_m": pos[:, 1], "z_m": z_m} if ring2_absolute else {})
            )
        )
        for k in range(ring.n_modules):
            sensors.append(
                {
                    "ring": ring.name,
                    "module": k + 1,
                    "gamma_rad": float(ring.gamma[k]),
                    "slope_counts_per_pa": float(slope[k]),
                    "offset_counts": float(offset[k]),
                    "r2": 1.0,
                    "n_holds": 7,
                    "failed": (ring.name, k + 1) in calibration_failed,
                }
            )
        built.t_ns[ring.name] = t_ns
        built.truth_fy[ring.name] = fy
        built.truth_fz[ring.name] = fz
        built.truth_offset_pa[ring.name] = hyst
        built.truth_dynamic_pa[ring.name] = dyn
    pd.concat(aligned, ignore_index=True).to_parquet(ingest / "aligned.parquet", index=False)
    if events:
        pd.DataFrame(
            {
                "t_ns": [t0_ns + 500_000_000, built.disturbance_start_ns],
                "label": ["quiet_start", "disturbance_start"],
            }
        ).to_parquet(ingest / "events.parquet", index=False)
    (ingest / "ingest.json").write_text(json.dumps({"log": f"{trial}.mcap"}), encoding="utf-8")
    built.calibration_path.write_text(
        json.dumps({"calibration": "cal-1", "sensors": sensors, "holds": []}), encoding="utf-8"
    )
    return built


@pytest.fixture
def builder(tmp_path: Path) -> Callable[..., Built]:
    """``builder(**options)`` -> :class:`Built` under a fresh temporary folder."""
    counter = iter(range(1000))

    def make(**kw: Any) -> Built:
        return build(tmp_path / f"case{next(counter)}", **kw)

    return make


# The shared test-log builder (tests/io/logs.py) is importable as ``logs`` from stage tests.
_IO = str(Path(__file__).resolve().parents[1] / "io")
if _IO not in sys.path:
    sys.path.insert(0, _IO)
