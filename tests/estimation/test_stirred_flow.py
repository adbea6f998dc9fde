"""The stirred flow's ring mean from the ring's own mode 2 (pipeline.estimation.stirred_flow,
(L6)): the ratio against the hull-flow model's field integrated around the ring, the estimate
against a simulated stirred field, and the calibration search with it taken out."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_latency import _ring, _rotating_log, _vehicle

from pipeline.estimation import latency
from pipeline.estimation.stirred_flow import (
    MIN_MODULES,
    mean_to_mode2_ratio,
    smoothing_gain,
    stirred_mean_pa,
)
from pipeline.physics.fourier import design_matrix
from pipeline.physics.hydro import MEASURED, HullFlow, mean_dynamic_pressure
from pipeline.physics.hysteresis import smoothed


def _field(flow: HullFlow, w_yz: np.ndarray, gamma: np.ndarray, rho: float) -> np.ndarray:
    """P(gamma) (T, G) [Pa] of the steady model's field for flows W (T, 2) [m/s], a_0 in."""
    zero = np.zeros_like(w_yz)
    coef = flow.coefficients(w_yz, zero, zero)
    n = flow.n_modes
    m = np.arange(1, n + 1)
    p = coef[:, :n] @ np.cos(np.outer(m, gamma)) + coef[:, n:] @ np.sin(np.outer(m, gamma))
    return p + mean_dynamic_pressure(w_yz, rho)[:, None]


@settings(max_examples=20, deadline=None)
@given(psi=st.floats(-math.pi, math.pi), speed=st.floats(0.01, 1.0), radius=st.floats(0.03, 0.3))
def test_the_ratio_is_the_fields_mean_over_its_mode_2_whatever_the_flows_direction(
    psi: float, speed: float, radius: float
) -> None:
    """r of (L6) against brute force: the model's field on 20000 azimuths, its mean and its
    mode-2 magnitude by numerical quadrature, for any flow direction and speed."""
    ring = _ring(6, 1.0, radius, 1, 0.0, 0.0)
    v = _vehicle(ring)
    flow = HullFlow.build(MEASURED, radius, v.length_m, v.fluid_density_kg_m3, kc=None)
    g = np.linspace(0.0, 2 * np.pi, 20_000, endpoint=False)
    w = speed * np.array([[math.sin(psi), math.cos(psi)]])
    p = _field(flow, w, g, v.fluid_density_kg_m3)[0]
    a0 = p.mean()
    c2 = 2 * np.mean(p * np.exp(-2j * g))
    assert mean_to_mode2_ratio(ring, v) == pytest.approx(a0 / abs(c2), rel=1e-9)
    assert mean_to_mode2_ratio(ring, v) < 0  # the Cp's mean is suction, its mode 2 a magnitude


def _stirred(n_k: int, seed: int, n_t: int = 2000):  # type: ignore[no-untyped-def]
    """A ring's residual readings of a sloshing stirred flow (its a_0 and modes 1-8, the
    hull rolled through it so that its direction in the ring turns) with any modes 0-1
    besides (a static reading and its lag error), each module's mean out as its linear fit
    takes it out: (ring, vehicle, residuals (T, K) [Pa], the flow's a_0 (T,) [Pa])."""
    rng = np.random.default_rng(seed)
    ring = _ring(n_k, 1.0, 0.1, 1, 0.0, rng.uniform(0, 6.3))
    v = _vehicle(ring)
    flow = HullFlow.build(MEASURED, 0.1, v.length_m, v.fluid_density_kg_m3, kc=None)
    t = np.linspace(0.0, 60.0, n_t)
    roll = 1.4 * np.sin(2 * np.pi * t / 30.0)
    wy, wz = 0.3 * np.sin(2.1 * t + 1.0), 0.15 * np.cos(3.3 * t)
    w = np.stack([wy * np.cos(roll) - wz * np.sin(roll), wy * np.sin(roll) + wz * np.cos(roll)], -1)
    p = _field(flow, w, ring.gamma, v.fluid_density_kg_m3)
    a0 = mean_dynamic_pressure(w, v.fluid_density_kg_m3)
    modes01 = rng.normal(0, 500, (n_t, 1)) + rng.normal(0, 300, (n_t, 2)) @ np.vstack(
        [np.cos(ring.gamma), np.sin(ring.gamma)]
    )
    e = p + modes01 + rng.normal(0, 75, n_k)
    return ring, v, e - e.mean(axis=0), a0


@pytest.mark.parametrize(("n_k", "tol"), [(12, 0.07), (8, 0.08), (7, 0.08), (6, 0.2)])
def test_the_ring_mean_of_a_stirred_field_comes_from_its_mode_2(n_k: int, tol: float) -> None:
    """(L6) on a simulated stirred field whatever its modes 0-1 (offsets, static reading, lag
    error): within the Cp mode that folds into mode 2 on K modules (K - 2: 0.05 of mode 2 on
    eight, 0.06 on seven, 0.17 on six; pipeline.estimation.stirred_flow) and the flow's mean
    mode 2, which the modules' means take out with their offsets, up to the constant that
    module offsets take up."""
    ring, v, p, a0 = _stirred(n_k, seed=n_k)
    got = stirred_mean_pa(ring, v, p)
    assert got is not None
    err = got - a0
    err -= err.mean()  # a constant: the module offsets take it up
    assert np.sqrt(np.mean(err**2)) < tol * np.sqrt(np.mean(a0**2))


def test_modes_0_and_1_alone_give_no_ring_mean() -> None:
    ring, v, p, _ = _stirred(6, seed=3)
    rng = np.random.default_rng(0)
    only = rng.normal(0, 400, (50, 1)) + rng.normal(0, 200, (50, 2)) @ np.vstack(
        [np.cos(ring.gamma), np.sin(ring.gamma)]
    )
    got = stirred_mean_pa(ring, v, only)
    assert got is not None
    np.testing.assert_allclose(got, 0.0, atol=1e-9)


def test_too_few_modules_or_a_differential_ring_take_nothing_out() -> None:
    ring, v, p, _ = _stirred(MIN_MODULES - 1, seed=1)
    assert stirred_mean_pa(ring, v, p) is None
    diff = _ring(8, 1.0, 0.1, 2, 0.0, 0.0)
    assert stirred_mean_pa(diff, _vehicle(diff), np.zeros((5, 8))) is None
    # a sample with too few modules left is unknown, the others fitted without the gap
    ring, v, p, a0 = _stirred(8, seed=2)
    p[0, :3] = np.nan
    p[1, :2] = np.nan
    got = stirred_mean_pa(ring, v, p)
    assert got is not None and np.isnan(got[0]) and np.isfinite(got[1:]).all()


def test_a_calibration_search_is_not_pulled_by_the_stirred_flows_ring_mean() -> None:
    """An absolute ring's rotating log (tests/estimation/test_latency.py) with a stirred flow
    whose ring mean follows the rate of the ring's mean static reading (as the flow comes with
    the rotations) and whose mode 2 the model ties to it, its direction turning in the ring:
    the search on the counts is pulled off the clock; on the counts with (L6)'s ring mean out
    it is not, and a differential ring's counts are left as they are."""
    tau = 0.037
    lags = np.arange(-0.04, 0.12 + 1e-9, 0.004)
    for seed in (4, 5):
        ring, v, t_p, g_pose, h_pose, rc = _rotating_log(tau, 1, seed=seed)
        t_true = rc.t_ns.astype(np.float64) - tau * 1e9
        g, _ = latency.gravity_at(t_p, g_pose, t_true, 1e9)
        h = np.interp(t_true, t_p, h_pose)
        mean_static = (latency.static_weights(ring, v) @ np.c_[g, h].T).mean(axis=0)
        rate = np.gradient(mean_static, rc.t_ns * 1e-9)
        a0 = 0.05 * (rate - rate.max()) - 20.0  # < 0: suction, as c_0 < 0
        mag = a0 / mean_to_mode2_ratio(ring, v)  # |C_2| > 0
        psi = 2 * np.pi * 0.05 * rc.t_ns * 1e-9
        mode2 = mag[:, None] * np.cos(2 * (ring.gamma[None, :] - psi[:, None]))
        counts = rc.counts + 4.0 * (a0[:, None] + mode2)  # slope 4 counts/Pa, as the log's

        def search(c: np.ndarray) -> latency.LatencyEstimate:
            r = latency.RingCounts(ring, rc.t_ns, c)  # noqa: B023
            return latency.estimate_offset([r], t_p, g_pose, v, 1.0, lags, h_pose=h_pose)  # noqa: B023

        raw = search(counts)
        assert abs(raw.offset_s - tau) > max(0.02, 5 * raw.se_s), raw
        out = latency.without_stirred_mean(
            ring, v, rc.t_ns.astype(np.float64), counts, t_p, g_pose, h_pose, 1.0
        )
        est = search(out)
        assert abs(est.offset_s - tau) < 2.5 * est.se_s < 0.005, (est.offset_s, est.se_s)
    diff = _ring(6, np.pi / 3, 0.1, 2, -0.3, np.pi / 6)
    same = latency.without_stirred_mean(
        diff, _vehicle(diff), rc.t_ns.astype(np.float64), counts, t_p, g_pose, None, 1.0
    )
    assert same is counts


@pytest.mark.parametrize("n", [0, 9, 21])
def test_the_smoothings_noise_gain_is_that_of_smoothed_white_noise(n: int) -> None:
    """g of (L6) against brute force: the variance of 200000 smoothed N(0, 1) samples."""
    x = np.random.default_rng(n).normal(size=(200_000, 1))
    brute = float(smoothed(x, n)[100:-100].var())
    assert smoothing_gain(n) == pytest.approx(brute, rel=0.02)


def test_noise_alone_reads_as_no_ring_mean() -> None:
    """Six modules of white noise and no flow: the signed root of the excess power leaves a
    ring mean of about -0.14 r sqrt(v) on average, where |C_2 hat| alone would read
    0.89 r sqrt(v) (pipeline.estimation.stirred_flow): a zero shift the holds' offsets would
    take up."""
    ring = _ring(6, 1.0, 0.1, 1, 0.0, 0.3)
    v = _vehicle(ring)
    e = np.random.default_rng(7).normal(0.0, 2.8, (200_000, 6))
    e -= e.mean(axis=0)
    got = stirred_mean_pa(ring, v, e, 21)
    assert got is not None
    r = mean_to_mode2_ratio(ring, v)
    pinv = np.linalg.pinv(design_matrix(ring.gamma, 1.0, 2, True))
    sd = math.sqrt(smoothing_gain(21) * 2.8**2 * float(np.sum(pinv[[1, 3]] ** 2)))
    assert float(np.mean(got)) == pytest.approx(-0.14 * r * sd, abs=0.03 * abs(r) * sd)
    assert abs(float(np.mean(got))) < 0.2 * abs(r) * sd
