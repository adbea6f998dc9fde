"""The clock-offset search (pipeline.estimation.latency): the static reading as a linear map, and
the whole search against a brute-force one (a least-squares line per lag and module)."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.config import Ring, Vehicle
from pipeline.estimation import latency
from pipeline.physics import attitude
from pipeline.physics.hydrostatics import static_reading


def _vehicle(ring: Ring) -> Vehicle:
    return Vehicle(
        radius_m=0.1,
        length_m=1.2,
        fluid_density_kg_m3=998.0,
        gravity_m_s2=9.81,
        adc_bits=16,
        world_up=(0.0, 0.0, 1.0),
        body_in_rigid_body=(0.0, 0.0, 0.0, 1.0),
        rings=(ring,),
    )


def _ring(n_k: int, alpha: float, radius: float, ports: int, x_m: float, phase: float) -> Ring:
    return Ring(
        name="r",
        segment_length_m=0.3,
        port_separation_rad=alpha,
        module_angles_rad=tuple(phase + 2 * np.pi * k / n_k for k in range(n_k)),
        topic="/r",
        radius_m=radius,
        ports=ports,
        x_m=x_m,
    )


@settings(max_examples=40, deadline=None)
@given(
    n_k=st.integers(3, 10),
    alpha=st.floats(0.1, 3.0),
    radius=st.floats(0.02, 0.5),
    ports=st.sampled_from([1, 2]),
    x_m=st.floats(-1.0, 1.0),
    phase=st.floats(0.0, 6.28),
    seed=st.integers(0, 2**31),
)
def test_static_weights_reproduce_the_static_reading(
    n_k: int, alpha: float, radius: float, ports: int, x_m: float, phase: float, seed: int
) -> None:
    ring = _ring(n_k, alpha, radius, ports, x_m, phase)
    v = _vehicle(ring)
    rng = np.random.default_rng(seed)
    g = rng.normal(size=(50, 3))
    g /= np.linalg.norm(g, axis=1, keepdims=True)
    h = rng.normal(size=50)
    want = static_reading(g, h, ring.gamma, alpha, 998.0, 9.81, radius, ring.absolute, x_m)
    a = latency.static_weights(ring, v)
    np.testing.assert_allclose(np.c_[g, h] @ a.T, want, rtol=1e-12, atol=1e-9)


def _rotating_log(tau_s: float, ports: int, seed: int):  # type: ignore[no-untyped-def]
    """60 s of a hull rolling and pitching (and heaving) at 100 Hz poses, a ring's counts
    stamped tau_s late at 100 Hz, with noise."""
    rng = np.random.default_rng(seed)
    ring = _ring(6, np.pi / 3, 0.1, ports, -0.3, np.pi / 6)
    v = _vehicle(ring)
    t_pose = np.arange(0, 60.0, 0.01)
    roll = 0.5 * np.sin(2 * np.pi * 0.11 * t_pose)
    pitch = 0.3 * np.sin(2 * np.pi * 0.07 * t_pose + 1.0)
    g_pose = attitude.gravity_from_roll_pitch(roll, pitch)
    h_pose = -0.5 + 0.05 * np.sin(2 * np.pi * 0.13 * t_pose)
    t_p = (t_pose * 1e9).astype(np.int64)
    t_ring = (np.arange(0.3, 59.7, 0.01) * 1e9).astype(np.int64)
    t_true = t_ring.astype(np.float64) - tau_s * 1e9
    g, _ = latency.gravity_at(t_p, g_pose, t_true, 1e9)
    h = np.interp(t_true, t_p, h_pose)
    x = latency.static_weights(ring, v) @ np.c_[g, h].T
    counts = 30000.0 + 4.0 * x.T + rng.normal(size=x.T.shape) * 20.0
    counts[rng.random(counts.shape) < 0.01] = np.nan
    return v.rings[0], v, t_p, g_pose, h_pose, latency.RingCounts(v.rings[0], t_ring, counts)


def _brute_force_curve(
    rc: latency.RingCounts,
    v: Vehicle,
    t_p: npt.NDArray[np.int64],
    g_pose: npt.NDArray[np.float64],
    h_pose: npt.NDArray[np.float64],
    lags: npt.NDArray[np.float64],
) -> npt.NDArray[np.float64]:
    """RSS / n per lag: attitude and height interpolated at each lag, np.polyfit per module."""
    per = []
    for tau in lags:
        tq = rc.t_ns.astype(np.float64) - tau * 1e9
        g, ok = latency.gravity_at(t_p, g_pose, tq, 1e9)
        h = np.interp(tq, t_p, h_pose)
        x = static_reading(
            g,
            h,
            rc.ring.gamma,
            rc.ring.port_separation_rad,
            998.0,
            9.81,
            0.1,
            rc.ring.absolute,
            rc.ring.x_m,
        )
        rss, n = 0.0, 0
        for k in range(x.shape[1]):
            u = ok & np.isfinite(rc.counts[:, k])
            s, o = np.polyfit(x[u, k], rc.counts[u, k], 1)
            rss += float(np.sum((rc.counts[u, k] - o - s * x[u, k]) ** 2))
            n += int(u.sum())
        per.append(rss / n)
    return np.asarray(per)


def test_the_search_matches_a_brute_force_search_and_finds_the_offset() -> None:
    for ports in (2, 1):
        ring, v, t_p, g_pose, h_pose, rc = _rotating_log(0.037, ports, seed=ports)
        lags = np.arange(-0.06, 0.1 + 1e-9, 0.004)
        est = latency.estimate_offset(
            [rc], t_p, g_pose, v, 1.0, lags, h_pose=h_pose if ports == 1 else None
        )
        if ports == 2:
            want = _brute_force_curve(rc, v, t_p, g_pose, np.zeros_like(h_pose), lags)
        else:
            want = _brute_force_curve(rc, v, t_p, g_pose, h_pose, lags)
        np.testing.assert_allclose(est.residual_rms_counts**2, want, rtol=1e-9)
        assert abs(est.offset_s - 0.037) < 0.002
        assert math.isfinite(est.se_s) and est.se_s < 0.005


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(1, 60))
def test_gravity_at_is_np_interp_per_component_renormalised(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    t_pose = np.cumsum(rng.integers(1, 30, n)) * 1_000_000
    t_pose[n // 2 :] += 500_000_000  # one long gap
    g_pose = rng.normal(size=(n, 3))
    g_pose /= np.linalg.norm(g_pose, axis=1, keepdims=True)
    tq = np.r_[rng.uniform(t_pose[0] - 5e7, t_pose[-1] + 5e7, 200), t_pose.astype(float)]
    g, ok = latency.gravity_at(t_pose, g_pose, tq, 1e8)
    want = np.stack([np.interp(tq, t_pose, g_pose[:, j]) for j in range(3)], axis=1)
    want /= np.linalg.norm(want, axis=1, keepdims=True)
    np.testing.assert_allclose(g, want, atol=1e-12)
    i = np.searchsorted(t_pose, tq, side="right") - 1
    inside = (i >= 0) & (i < n - 1)
    gap = np.where(inside, np.diff(t_pose, append=t_pose[-1])[np.clip(i, 0, n - 1)], 0)
    np.testing.assert_array_equal(ok, inside & (gap <= 1e8))


def test_a_search_on_attitude_made_once_equals_one_that_makes_it() -> None:
    ring, v, t_p, g_pose, h_pose, rc = _rotating_log(0.02, 2, seed=7)
    lags = np.arange(-0.05, 0.09 + 1e-9, 0.002)
    lagged = latency.lagged_attitude([rc], t_p, g_pose, v, 1.0, lags)
    assert lagged is not None
    a = latency.estimate_offset([rc], t_p, g_pose, v, 1.0, lags, lagged=lagged)
    b = latency.estimate_offset([rc], t_p, g_pose, v, 1.0, lags)
    np.testing.assert_allclose(a.residual_rms_counts, b.residual_rms_counts, rtol=1e-12)
    np.testing.assert_allclose([a.offset_s, a.se_s], [b.offset_s, b.se_s], rtol=1e-9)
    short = latency.RingCounts(rc.ring, rc.t_ns[:-5], rc.counts[:-5])
    with pytest.raises(ValueError, match="other stamps"):
        latency.estimate_offset([short], t_p, g_pose, v, 1.0, lags, lagged=lagged)


def test_searches_through_one_lagged_attitude_equal_fresh_ones_bit_for_bit() -> None:
    """The second search reuses the first one's feature moments (the same usable samples and
    blocks, other counts) and its static rate."""
    ring, v, t_p, g_pose, h_pose, rc = _rotating_log(0.02, 2, seed=7)
    lags = np.arange(-0.05, 0.09 + 1e-9, 0.002)
    lagged = latency.lagged_attitude([rc], t_p, g_pose, v, 1.0, lags)
    assert lagged is not None
    first = latency.estimate_offset([rc], t_p, g_pose, v, 1.0, lags, lagged=lagged)
    other = latency.RingCounts(rc.ring, rc.t_ns, rc.counts * 1.01 + 3.0)
    again = latency.estimate_offset(
        [other], t_p, g_pose, v, 1.0, lags, lagged=lagged, static_rate=first.static_rate_pa_s
    )
    new = latency.lagged_attitude([rc], t_p, g_pose, v, 1.0, lags)  # no moments kept yet
    fresh = latency.estimate_offset([other], t_p, g_pose, v, 1.0, lags, lagged=new)
    assert np.array_equal(again.residual_rms_counts, fresh.residual_rms_counts)
    assert (again.offset_s, again.se_s, again.static_rate_pa_s) == (
        fresh.offset_s,
        fresh.se_s,
        fresh.static_rate_pa_s,
    )


@pytest.mark.parametrize("cache_pairs", [latency.LAG_CACHE_PAIRS, 1])
def test_searches_sharing_lagged_features_equal_fresh_ones_bit_for_bit(
    monkeypatch: pytest.MonkeyPatch, cache_pairs: int
) -> None:
    """The trial clock check's searches (rings together, then each alone) through one
    FeatureShare: the same estimates to the last bit, each ring's features made once per lag
    batch (several batches here); past the budget nothing is kept and they are made again."""
    ring, v, t_p, g_pose, h_pose, rc = _rotating_log(0.02, 2, seed=7)
    rng = np.random.default_rng(3)
    keep = np.sort(rng.choice(rc.t_ns.size, rc.t_ns.size - 40, replace=False))
    other = latency.RingCounts(rc.ring, rc.t_ns[keep], rc.counts[keep] * 1.01 + 3.0)
    lags = np.arange(-0.05, 0.09 + 1e-9, 0.002)
    monkeypatch.setattr(latency, "LAG_BATCH_PAIRS", 7 * rc.t_ns.size)  # 7 lags a batch
    monkeypatch.setattr(latency, "LAG_CACHE_PAIRS", cache_pairs)
    made = []
    real = latency._lagged_features

    def spy(r: latency.RingCounts, *args: object, **kw: object) -> object:
        made.append(id(r))
        return real(r, *args, **kw)  # type: ignore[arg-type]

    def searches(shared: latency.FeatureShare | None) -> list[latency.LatencyEstimate]:
        return [
            latency.estimate_offset(part, t_p, g_pose, v, 1.0, lags, h_pose=h_pose, shared=shared)
            for part in ([rc, other], [rc], [other])
        ]

    monkeypatch.setattr(latency, "_lagged_features", spy)
    fresh = searches(None)
    n_fresh = len(made)
    made.clear()
    shared = searches(latency.FeatureShare())
    for a, b in zip(shared, fresh, strict=True):
        assert np.array_equal(a.residual_rms_counts, b.residual_rms_counts, equal_nan=True)
        assert (a.offset_s, a.se_s, a.n_samples) == (b.offset_s, b.se_s, b.n_samples)
    batches = -(-lags.size // 7)
    assert n_fresh == 4 * batches
    assert len(made) == (2 * batches if cache_pairs > 1 else 4 * batches)
