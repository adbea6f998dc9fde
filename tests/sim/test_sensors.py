"""ADC model: linear response, noise, quantisation, clamp, hysteresis walk, failures."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.physics.sensor import clamp_limits, dp_from_counts
from pipeline.sim.sensors import (
    TABLE2_OFFSETS,
    TABLE2_SLOPES,
    Failure,
    RingElectronics,
    adc_counts,
    apply_failures,
    drifted,
    hysteresis_walk,
    plausible_ring,
)

RING = RingElectronics(TABLE2_SLOPES, TABLE2_OFFSETS, 1.5)


def test_counts_are_linear_in_pressure_with_the_set_noise() -> None:
    rng = np.random.default_rng(0)
    dp = np.tile(np.linspace(-400, 400, 6), (20000, 1))
    h = np.array([10.0, -5.0, 0.0, 3.0, -12.0, 7.0])
    c = adc_counts(dp, RING, h, 12, rng)
    assert np.all(c == np.round(c))
    back = dp_from_counts(c, TABLE2_SLOPES, TABLE2_OFFSETS)
    np.testing.assert_allclose(back.mean(axis=0), dp[0] + h, atol=0.1)
    # noise + quantisation: sqrt(1.5^2 + 1/12) counts
    np.testing.assert_allclose(c.std(axis=0), np.sqrt(1.5**2 + 1 / 12), rtol=0.03)


def test_clamp_keeps_healthy_codes_inside_5_to_95_percent() -> None:
    rng = np.random.default_rng(1)
    dp = np.array([[-1e5, 1e5, 0, 0, 0, 0]])
    c = adc_counts(dp, RING, np.zeros(6), 12, rng)
    lo, hi = clamp_limits(12)
    assert c[0, 0] == np.round(lo) and c[0, 1] == np.round(hi)
    assert np.all((c >= np.round(lo)) & (c <= np.round(hi)))


def test_failures_rail_or_go_silent_from_their_time() -> None:
    t = np.linspace(0, 10, 11)
    c = np.full((11, 6), 2000.0)
    fails = (
        Failure("ring1", 2, "rail_high", 4.0),
        Failure("ring1", 5, "silent", 7.0),
        Failure("ring1", 6, "rail_low", 9.5),
        Failure("ring2", 1, "rail_low", 0.0),
    )
    out = apply_failures(c, t, "ring1", fails, 12)
    assert np.all(out[t < 4, 1] == 2000) and np.all(out[t >= 4, 1] == 4095)
    assert np.all(np.isnan(out[t >= 7, 4])) and np.all(np.isfinite(out[t < 7, 4]))
    assert np.all(out[t >= 9.5, 5] == 0)
    assert np.all(out[:, 0] == 2000)  # the ring2 failure does not touch ring1
    assert np.all(c == 2000)  # input not modified
    with pytest.raises(ValueError, match="melted"):
        apply_failures(c, t, "ring1", (Failure("ring1", 1, "melted", 0.0),), 12)


def test_hysteresis_is_a_random_walk_across_logs() -> None:
    rng = np.random.default_rng(2)
    h = hysteresis_walk(rng, 4000, 6, 12.0, 5.0)
    assert h.shape == (4000, 6)
    steps = np.diff(h, axis=0)
    np.testing.assert_allclose(steps.std(), 5.0, rtol=0.03)
    np.testing.assert_allclose(h[0].std(), 12.0, rtol=0.8)
    # a walk: variance grows along the campaign
    assert np.var(h[-1] - h[0]) > 10 * 5.0**2


def test_other_rings_and_drift_stay_in_the_table_2_range() -> None:
    rng = np.random.default_rng(3)
    r2 = plausible_ring(rng, 6, 1.0)
    assert min(TABLE2_SLOPES) <= min(r2.slope_counts_per_pa)
    assert max(r2.slope_counts_per_pa) <= max(TABLE2_SLOPES)
    d = drifted(RING, rng, 0.01, 3.0)
    rel = np.asarray(d.slope_counts_per_pa) / np.asarray(TABLE2_SLOPES) - 1
    assert 0 < np.abs(rel).max() < 0.05
    assert 0 < np.abs(np.subtract(d.offset_counts, TABLE2_OFFSETS)).max() < 15
