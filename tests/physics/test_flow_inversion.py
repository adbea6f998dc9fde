"""The flow inversion against an independent construction: brute-force potential flow."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.physics.flow_inversion import (
    InertiaInverse,
    complementary_velocity,
    dominant_frequency_hz,
    integrate,
    low_pass,
)
from pipeline.physics.fourier import fit
from pipeline.physics.hydro import MEASURED, SOURCE, HullFlow

R, L, RHO = 0.1, 1.12, 998.0
GAMMA6 = np.pi / 6 + np.arange(6) * np.pi / 3  # the example vehicle's modules
ALPHA = np.pi / 3
FS = 200.0


def potential_model() -> HullFlow:
    """Attached potential flow: C_a = 1, Froude-Krylov, no separation (cd = 0), no lift."""
    return HullFlow(MEASURED, R, L, RHO, 1e-6, 1.0, 1.0, 0.0, 0.0, 1.0, (1.0, 0.0, 0.0), 1.0)


def phi(u: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Velocity potential of uniform flow u = (u_y, u_z) past a held circle of radius R."""
    r2 = y * y + z * z
    return (u[..., 0:1] * y + u[..., 1:2] * z) * (1.0 + R * R / r2)


def surface_pressure(u_of_t, t: np.ndarray, gamma: np.ndarray) -> np.ndarray:  # type: ignore[no-untyped-def]
    """p(gamma) = -rho (d phi/dt + |grad phi|^2 / 2) on r = R, by finite differences of phi
    in space and time (unsteady Bernoulli; the constant dropped), shape (T, G) [Pa]."""
    h, dt = 1e-6, 1e-5
    y, z = R * np.sin(gamma)[None, :], R * np.cos(gamma)[None, :]
    u0 = u_of_t(t)
    dphi_dt = (phi(u_of_t(t + dt), y, z) - phi(u_of_t(t - dt), y, z)) / (2 * dt)
    gy = (phi(u0, y + h, z) - phi(u0, y - h, z)) / (2 * h)
    gz = (phi(u0, y, z + h) - phi(u0, y, z - h)) / (2 * h)
    return -RHO * (dphi_dt + 0.5 * (gy * gy + gz * gz))


def module_readings(u_of_t, t: np.ndarray) -> np.ndarray:  # type: ignore[no-untyped-def]
    """dP_k = p(gamma_k + alpha/2) - p(gamma_k - alpha/2) of the brute-force field."""
    hi = surface_pressure(u_of_t, t, GAMMA6 + ALPHA / 2)
    lo = surface_pressure(u_of_t, t, GAMMA6 - ALPHA / 2)
    return hi - lo


def oscillating(amp: float, freq: float, angle: float, mean: float = 0.0):  # type: ignore[no-untyped-def]
    """U(t) = (mean + amp sin w t) e(angle), e = (sin angle, cos angle) in (y, z)."""
    e = np.array([math.sin(angle), math.cos(angle)])
    w = 2 * math.pi * freq

    def u(t: np.ndarray) -> np.ndarray:
        return (mean + amp * np.sin(w * np.asarray(t)))[:, None] * e

    def du(t: np.ndarray) -> np.ndarray:
        return (amp * w * np.cos(w * np.asarray(t)))[:, None] * e

    return u, du


def invert(dp: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(w, |u|_2, axis psi) of a held hull from readings, by the project's fit."""
    c = fit(dp, GAMMA6, ALPHA, 3).coefficients
    inv = InertiaInverse.of(potential_model())
    m1 = np.stack([c[:, 3], c[:, 0]], -1)
    w = inv.ambient_acceleration(m1, np.zeros_like(m1))
    speed, psi = inv.speed_from_mode2(np.stack([c[:, 1], c[:, 4]], -1))
    return w, speed, psi


def test_brute_force_potential_flow_gives_back_du_dt_and_the_speed() -> None:
    t = np.arange(0.0, 20.0, 1.0 / FS)
    u, du = oscillating(0.08, 0.4, math.radians(25.0))
    w, speed, _ = invert(module_readings(u, t))
    assert np.max(np.abs(w - du(t))) < 1e-4 * np.max(np.abs(du(t)))
    s_true = np.linalg.norm(u(t), axis=1)
    assert np.max(np.abs(speed - s_true)) < 1e-3 * s_true.max()


def test_brute_force_velocity_from_the_integral_and_mode_2() -> None:
    """The filter (F3) on the brute-force field: a current plus an oscillation, both back."""
    t = np.arange(0.0, 120.0, 1.0 / FS)
    u, du = oscillating(0.06, 0.3, math.radians(-40.0), mean=0.1)
    w, speed, psi = invert(module_readings(u, t))
    axis = np.stack([np.sin(psi), np.cos(psi)], -1)
    est = complementary_velocity(integrate(w, t), speed, axis, FS, 0.05)
    inner = (t > 30.0) & (t < 90.0)
    # the current's sign is in neither branch (docs/flow.md): the estimate is u, or u with
    # the current reversed
    e = np.array([math.sin(math.radians(-40.0)), math.cos(math.radians(-40.0))])
    mirrored = u(t) - 2 * 0.1 * e
    err = np.minimum(
        np.linalg.norm(est[inner] - u(t)[inner], axis=1).max(),
        np.linalg.norm(est[inner] - mirrored[inner], axis=1).max(),
    )
    assert err < 0.02 * np.linalg.norm(u(t)[inner], axis=1).max()
    # the integral alone loses the current: the test can fail
    hp = integrate(w, t) - low_pass(integrate(w, t), FS, 0.05)
    assert np.linalg.norm(hp[inner] - u(t)[inner], axis=1).max() > 0.05


@settings(max_examples=40, deadline=None)
@given(angle=st.floats(-math.pi, math.pi), speed=st.floats(0.01, 0.5))
def test_direction_over_all_angles(angle: float, speed: float) -> None:
    """Mode 2 gives the flow's axis (psi mod pi), mode 1 the acceleration's direction."""
    t = np.arange(0.0, 1.0, 1.0 / FS)
    e = np.array([math.sin(angle), math.cos(angle)])

    def u_ramp(tt: np.ndarray) -> np.ndarray:  # speed growing along e: dU/dt = 0.2 speed e
        return (speed * (1.0 + 0.2 * np.asarray(tt)))[:, None] * e

    w, _, psi = invert(module_readings(u_ramp, t))
    d = (psi - angle + math.pi / 2) % math.pi - math.pi / 2  # the axis: modulo pi
    assert np.max(np.abs(d)) < 1e-4
    ang_w = math.atan2(w[50, 0], w[50, 1])
    assert abs((ang_w - angle + math.pi) % (2 * math.pi) - math.pi) < 1e-4


def _model_field(flow: HullFlow, w: np.ndarray, a: np.ndarray, v_rel: np.ndarray) -> np.ndarray:
    return flow.coefficients(v_rel, a - w, w)


def test_the_body_acceleration_is_removed() -> None:
    """A hull accelerating in an accelerating flow: w comes back only with a removed."""
    rng = np.random.default_rng(4)
    for kind, kc in ((MEASURED, 0.8), (MEASURED, 9.0), (SOURCE, 3.0)):
        flow = HullFlow.build(kind, R, L, RHO, kc=kc)
        inv = InertiaInverse.of(flow)
        w = rng.normal(0.0, 0.3, (200, 2))
        a = rng.normal(0.0, 0.3, (200, 2))
        v_rel = rng.normal(0.0, 0.1, (200, 2))
        c = _model_field(flow, w, a, v_rel)
        n = flow.n_modes
        m1 = np.stack([c[:, n], c[:, 0]], -1)
        got = inv.ambient_acceleration(m1, a, v_rel)
        assert np.max(np.abs(got - w)) < 1e-9
        g = got - a  # the relative-flow acceleration
        assert np.max(np.abs(g - (w - a))) < 1e-9
        # leaving the hull's acceleration in is a different, wrong answer
        wrong = inv.ambient_acceleration(m1, np.zeros_like(a), v_rel)
        assert np.sqrt(np.mean((wrong - w) ** 2)) > 0.05 * np.sqrt(np.mean(a**2))


def test_source_inverts_the_source_model_without_the_body_for_g() -> None:
    """``source`` has no Froude-Krylov term: m_1 depends on g = w - a alone."""
    flow = HullFlow.build(SOURCE, R, L, RHO)
    inv = InertiaInverse.of(flow)
    assert np.allclose(inv.l_u, 0.0)
    assert inv.observes_speed


def test_standard_errors_by_monte_carlo() -> None:
    flow = HullFlow.build(MEASURED, R, L, RHO, kc=1.0)
    inv = InertiaInverse.of(flow)
    rng = np.random.default_rng(7)
    se_m1, se_a = np.array([2.0, 1.0]), np.array([0.01, 0.02])
    m1 = rng.normal(0.0, 1.0, (1, 2)) + rng.normal(0.0, 1.0, (20000, 2)) * se_m1
    a = rng.normal(0.0, 1.0, (20000, 2)) * se_a
    w = inv.ambient_acceleration(m1, a)
    var_w, var_g = inv.acceleration_variance(se_m1**2, se_a**2)
    assert np.allclose(np.var(w, axis=0), var_w, rtol=0.05)
    assert np.allclose(np.var(w - a, axis=0), var_g, rtol=0.05)


def test_dominant_frequency_of_the_velocity_not_of_the_acceleration() -> None:
    t = np.arange(0.0, 60.0, 1.0 / FS)
    # a slow large flow and a fast small one whose acceleration is larger
    acc = np.stack([0.3 * np.cos(2 * np.pi * 0.3 * t) + 0.5 * np.cos(2 * np.pi * 3 * t)] * 2, -1)
    assert abs(dominant_frequency_hz(acc, FS, (0.05, 5.0)) - 3.0) < 0.05
    assert abs(dominant_frequency_hz(acc, FS, (0.05, 5.0), integrate_once=True) - 0.3) < 0.05
