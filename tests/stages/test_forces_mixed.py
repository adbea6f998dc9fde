"""A mixed, tapered vehicle: one differential ring and one absolute ring of another radius.

The forces stage and the uncertainty weights fit each ring by its own model (the a_0 column
for absolute modules, docs/dynamic-forces.md "Absolute sensors") and scale by its own radius.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from mixed_vehicle import MIXED_VEHICLE

from pipeline.config import Campaign, Vehicle, load_campaign
from pipeline.estimation.forces import RingPressures, compute_forces
from pipeline.metrics import nrmse
from pipeline.physics.fourier import module_readings
from pipeline.physics.uncertainty import force_weights
from pipeline.stages.dynamic import run_dynamic
from pipeline.stages.forces import run_forces

MANIFEST = 'name = "mixed"\n\n' + MIXED_VEHICLE


@pytest.fixture()
def campaign(tmp_path: Path) -> Campaign:
    (tmp_path / "campaign.toml").write_text(MANIFEST)
    return load_campaign(tmp_path / "campaign.toml", check_logs=False)


def _field(t: np.ndarray, seed: int) -> np.ndarray:
    """Smooth coefficients [a_1..a_3, b_1..b_3] [Pa], shape (T, 6)."""
    rng = np.random.default_rng(seed)
    amp = rng.uniform(5, 30, 6)
    ph = rng.uniform(0, 2 * np.pi, 6)
    f = rng.uniform(0.2, 0.8, 6)
    return amp * np.sin(2 * np.pi * f * t[:, None] + ph)


def test_mixed_vehicle_forces_each_ring_by_its_own_model(campaign: Campaign) -> None:
    v = campaign.vehicle
    fore, aft = v.rings
    assert not fore.absolute and aft.absolute and aft.radius_m == 0.06
    t = np.arange(0, 10, 0.005)
    t_ns = (1_000_000_000 + t * 1e9).astype(np.int64)
    g = np.tile([0.0, 0.0, 1.0], (t.size, 1))
    rings, truth = [], {}
    for i, ring in enumerate(v.rings):
        c = _field(t, i)
        if not ring.absolute:
            c[:, 2] = c[:, 5] = 0.0  # six modules at odd 30 deg see three modes but not b_3
        a0 = 50.0 * np.sin(0.7 * t)  # a dynamic mean pressure: only absolute modules read it
        dp = module_readings(c, ring.gamma, ring.port_separation_rad, ring.absolute, a0)
        valid = np.ones(dp.shape, bool)
        valid[t > 6, 2] = False  # a module of each ring fails
        dp[~valid] = np.nan
        rings.append(RingPressures(t_ns, dp, valid, g, np.zeros(t.size), np.zeros(t.size)))
        # F_y = -pi R_i l_i b_1 with the ring's own radius
        truth[ring.name] = -math.pi * ring.radius_m * ring.segment_length_m * c[:, 3]
    res = compute_forces(campaign, rings, "mixed")
    f = res.table
    for ring in v.rings:
        np.testing.assert_allclose(f[f"{ring.name}_fy_n"], truth[ring.name], atol=1e-8)
    np.testing.assert_allclose(f["fy_n"], truth["fore"] + truth["aft"], atol=1e-8)
    # absolute ring of 8 modules: 3 modes and a_0 (rank 7); 7 modules after the failure: 3 modes
    assert (f["aft_n_modes"] == 3).all() and (f["aft_rank"] == 7).all()
    before = t <= 6
    assert (f["fore_n_modes"][before] == 3).all() and (f["fore_n_modes"][~before] == 2).all()
    # the same ring read as differential would be wrong: the model matters
    wrong = compute_forces(_as_differential(campaign), rings, "mixed").table["aft_fy_n"]
    assert np.nanmax(np.abs(wrong - truth["aft"])) > 1.0


def test_uncertainty_weights_follow_the_absolute_fit(campaign: Campaign) -> None:
    aft = campaign.vehicle.rings[1]
    rng = np.random.default_rng(3)
    p = rng.normal(1e5, 30, (40, aft.n_modules))
    valid = np.ones(p.shape, bool)
    valid[20:, 4] = False
    wy, _ = force_weights(
        valid,
        aft.gamma,
        aft.port_separation_rad,
        3,
        3,
        "observable",
        aft.radius_m,
        aft.segment_length_m,
        absolute=True,
    )
    ring = RingPressures(
        np.arange(40, dtype=np.int64) * 5_000_000,
        np.where(valid, p, np.nan),
        valid,
        np.tile([0.0, 0.0, 1.0], (40, 1)),
        np.zeros(40),
        np.zeros(40),
    )
    one = replace(campaign, vehicle=_only(campaign, 1))
    fy = compute_forces(one, [ring]).table["aft_fy_n"]
    np.testing.assert_allclose(np.nansum(wy * np.where(valid, p, 0.0), axis=1), fy, atol=1e-6)


def _only(campaign: Campaign, i: int) -> Vehicle:
    return replace(campaign.vehicle, rings=(campaign.vehicle.rings[i],))


def _as_differential(campaign: Campaign) -> Campaign:
    v = campaign.vehicle
    rings = (v.rings[0], replace(v.rings[1], ports=2))
    return replace(campaign, vehicle=replace(v, rings=rings))


def test_mixed_vehicle_from_counts_to_forces(builder: Callable[..., Any]) -> None:
    """dynamic + forces on a differential ring1 and an absolute, narrower ring2 (counts in
    pascals, heaving 5 cm): the static head (H1) is removed and the forces meet the bars."""
    b = builder(ring2_absolute=True, noise_counts=1.5, seed=4)
    fore, aft = b.campaign.vehicle.rings
    assert aft.absolute and aft.radius_m == 0.07 and not fore.absolute
    root = Path(b.ingest_dir).parent.parent
    dyn = root / "dynamic" / "trial-a.parquet"
    run_dynamic(b.ingest_dir, b.campaign_path, b.calibration_path, dyn)
    table = pd.read_parquet(dyn)
    rows = table[table["ring"] == "ring2"]
    # the absolute ring's static part is the head of ~0.6 m of water, not a difference
    assert rows["static_dp_pa"].between(4000, 8000).all()  # 0.6 m +- heave, pitch, radius
    f = run_forces(dyn, b.campaign_path, root / "forces" / "trial-a.parquet", b.calibration_path)
    m = b.disturbance()
    assert nrmse(f.table["fy_n"], b.truth_vehicle_fy, m) <= 0.05
    for ring in ("ring1", "ring2"):
        assert nrmse(f.table[f"{ring}_fy_n"], b.truth_fy[ring], m) <= 0.08
    assert (f.table["ring2_n_modes"] == 2).all() and (f.table["ring2_rank"] == 5).all()
