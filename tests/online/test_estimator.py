"""The online estimator's own properties (docs/online.md "Cost"): its static map is the
physics function's, and many updates leave no memory behind."""

from __future__ import annotations

import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from mixed_vehicle import MIXED_VEHICLE

from pipeline.config import Campaign, load_campaign
from pipeline.estimation.dynamic import Corrections, SensorCalibration
from pipeline.online import OnlineEstimator
from pipeline.online.estimator import _static_map
from pipeline.physics.hydrostatics import ring_static_reading

MANIFEST = 'name = "online"\n\n' + MIXED_VEHICLE


@pytest.fixture()
def campaign(tmp_path: Path) -> Campaign:
    (tmp_path / "campaign.toml").write_text(MANIFEST)
    return load_campaign(tmp_path / "campaign.toml", check_logs=False)


def _estimator(campaign: Campaign) -> OnlineEstimator:
    cal = {
        (r.name, k + 1): SensorCalibration(0.6 if not r.absolute else 1.0, 2000.0, False)
        for r in campaign.vehicle.rings
        for k in range(r.n_modules)
    }
    widths = {("fore", 2): 4.0, ("aft", 3): 2.0}
    return OnlineEstimator(campaign, cal, Corrections(0.02, "manifest", widths), None, 200.0)


def test_the_static_map_is_the_physics_function(campaign: Campaign) -> None:
    rng = np.random.default_rng(1)
    g = rng.normal(size=(50, 3))
    g /= np.linalg.norm(g, axis=1)[:, None]
    h = rng.uniform(-2, 0, 50)
    for ring in campaign.vehicle.rings:
        a, c = _static_map(ring, campaign)
        want = ring_static_reading(g, h if ring.absolute else None, ring, campaign.vehicle)
        got = np.column_stack([g, h]) @ a.T + c
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("own_stamps", [False, True])
def test_many_updates_leave_no_memory_behind(campaign: Campaign, own_stamps: bool) -> None:
    """Also with the rings after the first on their own stamps, held and interpolated."""
    est = _estimator(campaign)
    rng = np.random.default_rng(2)
    ks = [r.n_modules for r in campaign.vehicle.rings]

    def run(n: int, start: int) -> None:
        for i in range(start, start + n):
            t = 1_000_000_000 + i * 5_000_000
            counts = [2000 + rng.normal(0, 2, k).round() for k in ks]
            roll = 0.2 * np.sin(i * 0.01)
            g = np.array([0.0, np.sin(roll), np.cos(roll)])
            stamps = [t - 1_700_000 * r for r in range(len(ks))] if own_stamps else None
            est.update(t, counts, g, -0.5, ring_t_ns=stamps)

    run(2000, 0)  # past the quiet window (3 s): the running phase, untraced
    assert est.phase == "running" and est.estimate.valid
    tracemalloc.start()
    run(1000, 2000)  # tracemalloc's own tables and any one-off cache settle
    first, _ = tracemalloc.get_traced_memory()
    run(2000, 3000)
    after, _ = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    # bytes: under 1 B per update, less than any object a growing buffer keeps per sample
    # (measured 64 B over these 2000 updates; one float kept every 32nd update gives 2120 B,
    # every 16th 4312 B). Traced updates cost about 2 ms each: 2000 of them prove what 20000
    # did at the same bar per update, in a sixth of the time.
    assert after - first < 2000, (first, after)
    assert np.isfinite(est.estimate.fy_n) and est.estimate.fy_se_n > 0
    assert est.estimate.delay_ns == (10_000_000 if own_stamps else 0)
