"""Heaving-plate wave generator: dispersion, plate motion, arrival, phase lag between rings."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.sim.wavegen import (
    Envelope,
    PlateRun,
    TankGeometry,
    arrival_time_s,
    flow_and_rate,
    plate_flow,
    residual_flow,
    wave_number,
    wave_speeds,
)


@given(st.floats(0.1, 2.0), st.floats(0.2, 5.0))
@settings(max_examples=50, deadline=None)
def test_wave_number_solves_the_dispersion_relation(f: float, h: float) -> None:
    k = wave_number(f, h)
    assert math.isclose((2 * math.pi * f) ** 2, 9.81 * k * math.tanh(k * h), rel_tol=1e-9)


def test_wave_speed_limits() -> None:
    # shallow water: c = c_g = sqrt(g h); deep water: c = g / omega, c_g = c / 2
    c, cg = wave_speeds(0.01, 1.0)
    assert math.isclose(c, math.sqrt(9.81), rel_tol=1e-3)
    assert math.isclose(cg, c, rel_tol=1e-3)
    c, cg = wave_speeds(2.0, 50.0)
    assert math.isclose(c, 9.81 / (2 * math.pi * 2.0), rel_tol=1e-6)
    assert math.isclose(cg, c / 2, rel_tol=1e-6)


def test_plate_position_is_a_sinusoid_of_the_set_amplitude() -> None:
    plate = PlateRun(0.3, 0.05, t_on_s=7.0, t_off_s=60.0)
    t = np.arange(0.0, 70.0, 0.001)
    z = plate.position(t)
    assert np.all(z[t < 7.0] == 0.0)
    steady = (t > 20) & (t < 50)
    assert math.isclose(np.abs(z[steady]).max(), 0.05, rel_tol=1e-3)
    assert np.abs(z[t > 63.0]).max() < 1e-4  # stopped
    # the dominant frequency is f
    spec = np.abs(np.fft.rfft(z[steady]))
    freqs = np.fft.rfftfreq(int(steady.sum()), 0.001)
    assert math.isclose(freqs[np.argmax(spec)], 0.3, abs_tol=0.04)


def test_flow_arrives_after_the_travel_time_and_differs_between_rings() -> None:
    plate = PlateRun(0.6, 0.022, t_on_s=7.0, t_off_s=50.0)
    tank = TankGeometry()
    rng = np.random.default_rng(1)
    fore = plate_flow(plate, tank, 0.28, rng)
    aft = plate_flow(plate, tank, -0.28, rng)
    t = np.arange(0.0, 60.0, 0.002)
    u_f = fore.velocity(t)[:, 0]
    u_a = aft.velocity(t)[:, 0]
    t_arr = min(arrival_time_s(plate, tank, x) for x in (0.28, -0.28))
    assert t_arr > plate.t_on_s
    assert np.all(u_f[t < t_arr] == 0) and np.all(u_a[t < t_arr] == 0)
    # at least the fundamental's amplitude G A omega (1 + spread x) at the fore ring
    u0 = tank.transfer * plate.amplitude_m * plate.omega_rad_s * (1 + tank.spread * 0.28)
    assert np.abs(u_f[(t > 20) & (t < 45)]).max() > 0.9 * u0
    # phase lag between rings: the cross-correlation peak sits at dx sin(beta) / c
    c, _ = wave_speeds(plate.frequency_hz, tank.depth_m)
    expected = 0.56 * math.sin(tank.incidence_rad) / c
    w = (t > 20) & (t < 45)
    lags = np.arange(-150, 151)
    xc = [np.dot(u_f[w], np.roll(u_a, -k)[w]) for k in lags]
    lag_s = lags[int(np.argmax(xc))] * 0.002
    assert abs(-lag_s - expected) < 0.02 or abs(lag_s - expected) < 0.02
    assert np.corrcoef(u_f[w], u_a[w])[0, 1] < 0.98  # not a uniform flow


def test_flow_rate_is_the_time_derivative() -> None:
    flow = plate_flow(PlateRun(0.3, 0.05, 1.0, 30.0), TankGeometry(), 0.0, np.random.default_rng(2))
    t = np.arange(0.0, 40.0, 0.001)
    u, du = flow_and_rate(flow, t)
    num = np.gradient(u[:, 0], t)
    err = np.abs(du[10:-10, 0] - num[10:-10])
    # equal to second order everywhere except at the envelope's few kinks (start, stop)
    assert np.percentile(err, 99.5) < 1e-4 * np.abs(du[:, 0]).max()
    assert err.max() < 0.05 * np.abs(du[:, 0]).max()


def test_envelope_and_residual_flow_decay() -> None:
    env = Envelope(1.0, 2.0, 5.0, 1.5)
    e = env(np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.5]))
    np.testing.assert_allclose(e[:6], [0, 0, 0.5, 1, 1, 1], atol=1e-12)
    assert math.isclose(e[6], math.exp(-1.0), rel_tol=1e-12)
    flow = residual_flow(10.0, 16.0, 0.03, 1.2, np.random.default_rng(3))
    t = np.arange(0.0, 40.0, 0.01)
    speed = np.hypot(*flow.velocity(t).T)
    assert speed[t < 10].max() == 0
    assert speed[(t > 12) & (t < 16)].max() > 0.01
    assert speed[t > 24].max() < 0.03 * math.exp(-8 / 1.2) * 3


@pytest.mark.parametrize("f_hz", [0.3, 0.6])
def test_oblique_wave_kinematics_and_hessian_against_a_brute_force_airy_potential(
    f_hz: float,
) -> None:
    """The 3-D Airy potential of a wave travelling at 35 degrees, differentiated numerically.

    Velocity = grad phi (all three components), pressure = -rho dphi/dt, its Hessian by
    central differences, and the field's mode 2 against the ambient pressure's mode 2 on the
    hull section (doubled by the cylinder): nothing here uses the model's closed forms.
    """
    from pipeline.physics.attitude import quaternion_from_roll_pitch_yaw, rotation_matrices
    from pipeline.physics.hydro import MEASURED, HullFlow
    from pipeline.physics.waves import potential
    from pipeline.physics.waves import wave_number as k_of_omega
    from pipeline.sim.field import ring_coefficients
    from pipeline.sim.wavegen import flow_amplitude_m_s, pressure_hessian_world

    rho, r_hull, x_ring = 998.0, 0.1, 0.28
    tank = TankGeometry(harmonic2=0.0)
    beta = tank.incidence_rad
    assert math.degrees(beta) == pytest.approx(35.0)
    plate = PlateRun(f_hz, 0.03, t_on_s=1.0, t_off_s=80.0)
    flow = plate_flow(plate, tank, x_ring, np.random.default_rng(0), n_turbulence=0)
    w, h, eta = plate.omega_rad_s, tank.depth_m, tank.depth_m - tank.hull_depth_m
    k = k_of_omega(w, h)
    u_h = flow_amplitude_m_s(plate, tank, x_ring) / math.cos(beta)  # along the travel
    amp = u_h * math.sinh(k * h) / (w * math.cosh(k * eta))  # surface amplitude
    c, _ = wave_speeds(plate.frequency_hz, h)
    s_a = (w * (tank.distance_m / c + plate.t_on_s) + math.pi / 2) / k
    dx, dy = -math.sin(beta), math.cos(beta)  # direction of travel in world (x, y)
    x0, y0, z0 = -x_ring, 0.0, -tank.hull_depth_m  # the ring (body x = world -x)

    def phi(x: float, y: float, z: float, t: float) -> float:
        return float(potential(amp, w, h, s_a + dx * x + dy * y, z, t))

    def p(x: float, y: float, z: float, t: float) -> float:
        return -rho * (phi(x, y, z, t + 1e-4) - phi(x, y, z, t - 1e-4)) / 2e-4

    e = 1e-3
    steps = np.eye(3) * e
    for t0 in (40.0, 40.7, 41.9):
        pt = np.array([x0, y0, z0])
        grad = [(phi(*(pt + d), t0) - phi(*(pt - d), t0)) / (2 * e) for d in steps]
        model_u = flow.velocity3(np.array([t0]))[0]
        np.testing.assert_allclose(model_u, grad, rtol=1e-5, atol=1e-7 * u_h)
        hess = np.empty((3, 3))
        for i in range(3):
            for j in range(3):
                di, dj = steps[i], steps[j]
                hess[i, j] = (
                    p(*(pt + di + dj), t0)
                    - p(*(pt + di - dj), t0)
                    - p(*(pt - di + dj), t0)
                    + p(*(pt - di - dj), t0)
                ) / (4 * e * e)
        model_h = pressure_hessian_world(flow, np.array([t0]), rho)[0]
        scale = float(np.abs(hess).max())
        np.testing.assert_allclose(model_h, hess, atol=2e-3 * scale)
        # p_yy = -cos^2(beta) p_zz, not -p_zz
        assert hess[1, 1] == pytest.approx(-(math.cos(beta) ** 2) * hess[2, 2], rel=2e-3)
    # the ratios the issue names: U_z / U_y = tanh(k eta) / cos(beta), U_x / U_y = -tan(beta)
    r1, _ = tank.vertical_ratios(f_hz)
    assert r1 == pytest.approx(math.tanh(k * eta) / math.cos(beta), rel=1e-12)
    # the field's mode 2 is twice the ambient pressure's mode 2 on the hull (upright hull)
    t0 = 40.3
    g = (np.arange(2048) + 0.5) * 2 * np.pi / 2048
    amb = np.array(
        [p(x0, y0 + r_hull * np.sin(gi), z0 - r_hull * np.cos(gi), t0) for gi in g]
    )  # body y = world y, body z is down
    a2_amb = 2 * np.mean(amb * np.cos(2 * g))
    b2_amb = 2 * np.mean(amb * np.sin(2 * g))
    q = quaternion_from_roll_pitch_yaw(np.zeros(1), np.zeros(1), np.full(1, np.pi))
    hull = HullFlow.build(MEASURED, r_hull, 1.12, rho)
    zero = np.zeros((1, 3))
    model_h = pressure_hessian_world(flow, np.array([t0]), rho)
    coef = ring_coefficients(hull, rotation_matrices(q), zero, zero, zero, model_h)[0]
    n = hull.n_modes
    np.testing.assert_allclose(
        [coef[1], coef[n + 1]], [2 * a2_amb, 2 * b2_amb], rtol=0.05, atol=0.02
    )
    assert abs(coef[1]) + abs(coef[n + 1]) > 0.3  # Pa: a visible mode 2
