"""The simulated lateral line: one model with the hull, readings, noise at the stated level."""

import numpy as np
import pytest

from pipeline.physics.flow import drag_coefficient, reynolds
from pipeline.physics.forces import ring_force
from pipeline.physics.fourier import fit, port_differences
from pipeline.sim.control_config import load_config
from pipeline.sim.control_study import design, lateral_line, make_draws, noise_std_pa
from pipeline.sim.lateral_line import (
    SimulatedLateralLine,
    default_rings,
    held_hull_readings,
    mean_pressure_magnitude,
)
from pipeline.sim.sway import SwayHull

HULL = SwayHull(
    mass_kg=998.0 * np.pi * 0.01 * 1.12,
    added_mass_ratio=0.1,
    radius_m=0.1,
    length_m=1.12,
    density_kg_m3=998.0,
)
LINE = SimulatedLateralLine(HULL, default_rings(), n_modes=3)


def test_noise_free_force_is_the_hull_hydrodynamic_force() -> None:
    rng = np.random.default_rng(1)
    v, u, dv, du = (rng.normal(0, s, 200) for s in (0.2, 0.2, 0.8, 0.8))
    f_m = LINE.measure(v - u, dv - du)
    np.testing.assert_allclose(f_m, HULL.hydrodynamic_force(v, u, dv, du), rtol=1e-9, atol=1e-9)


def test_force_is_the_pipeline_fourier_fit_and_ring_force() -> None:
    rng = np.random.default_rng(2)
    dp = rng.normal(0, 5, (40, 2, 6))
    expected = np.zeros(40)
    for i, ring in enumerate(default_rings()):
        c = fit(dp[:, i], ring.gamma, ring.port_separation_rad, 3).coefficients
        expected += ring_force(c, 0.1, ring.segment_length_m)[0]
    np.testing.assert_allclose(LINE.force(dp), expected, rtol=1e-12, atol=1e-12)


def _s27(theta: np.ndarray, speed: float, dv_rel_dot_n: np.ndarray) -> np.ndarray:
    """S(27) written out: theta from the upstream stagnation point, added mass on body axes."""
    cd = float(drag_coefficient(reynolds(speed, 0.2, HULL.nu_m2_s)))
    ka = 0.1 * 998.0 * 0.2 / 2
    steady = 998.0 * cd / np.pi * speed**2 * (np.cos(2 * theta) + np.cos(theta) - 0.5)
    return ka * dv_rel_dot_n + steady


@pytest.mark.parametrize("v_rel", [-0.25, -0.04, 0.1, 0.3])
def test_readings_are_port_differences_of_the_s27_field(v_rel: float) -> None:
    dv_rel = 0.7
    ring = default_rings()[0]
    psi = np.pi / 2 if v_rel > 0 else -np.pi / 2  # direction of v_rel: +y is gamma = pi/2

    def p(g: np.ndarray) -> np.ndarray:
        return _s27(g - psi, abs(v_rel), dv_rel * np.sin(g))

    g, a = ring.gamma, ring.port_separation_rad
    expected = p(g + a / 2) - p(g - a / 2)
    got = LINE.readings(np.array([v_rel]), np.array([dv_rel]))[0, 0]
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("level", [0.1, 0.3])
def test_noise_is_injected_at_the_stated_level(level: float) -> None:
    cfg = load_config()
    d = design(cfg)
    draws = make_draws(cfg)
    t = np.arange(cfg.n_steps) / cfg.rate_hz
    du = cfg.flow.acceleration(t)
    v_rel, dv_rel = -cfg.flow.velocity(t), -du  # the held hull
    line = lateral_line(cfg)
    clean = line.readings(v_rel, dv_rel, du)
    noisy = line.noisy_readings(v_rel, dv_rel, noise_std_pa(level, d), draws.lateral_line[0], du)
    ratio = np.std(noisy - clean) / mean_pressure_magnitude(clean)
    assert ratio == pytest.approx(level, rel=0.03)
    ref = held_hull_readings(line, cfg.flow, cfg.duration_s, cfg.rate_hz)
    assert d.p_mean_pa == pytest.approx(mean_pressure_magnitude(ref), rel=1e-9)


def test_measured_line_reads_the_froude_krylov_force_of_the_held_hull() -> None:
    # the measured model: a held hull (v = 0) in an accelerating flow without velocity (U = 0
    # at this instant) reads (rho V + m_a) dU/dt = (1 + C_a) rho V dU/dt, C_a the potential
    # flow's 1 times the 3-D factor 0.909 of L/D = 5.6 (no KC)
    hull = SwayHull(HULL.mass_kg, 0.1, 0.1, 1.12, 998.0, hydrodynamics="measured")
    line = SimulatedLateralLine(hull, default_rings(), n_modes=3)
    du = np.array([-1.0, 0.3, 0.8])
    f_m = line.measure(np.zeros(3), -du, du=du)
    ca = float(np.asarray(hull.flow.added_mass_coefficient))
    assert ca == pytest.approx(0.909, abs=3e-3)
    np.testing.assert_allclose(f_m, (1 + ca) * hull.mass_kg * du, rtol=1e-9)
    # the printed S(26)/S(27) reading of the same flow: m_a dU/dt only
    np.testing.assert_allclose(LINE.measure(np.zeros(3), -du, du=du), 0.1 * HULL.mass_kg * du)


def test_measured_line_reads_the_sway_drag_with_the_mode_5_and_7_aliases() -> None:
    # the 3-mode fit of six modules at odd multiples of 30 deg sees b_5 as -b_1 and b_7 as +b_1
    ring = default_rings()[0]
    g, a = ring.gamma, ring.port_separation_rad
    alias = []
    for n in (5, 7):
        coef = np.zeros(2 * n)
        coef[n + n - 1] = 1.0  # b_n = 1 Pa
        dp = port_differences(coef, g, a)
        alias.append(fit(dp, g, a, 3).coefficients[3])  # fitted b_1
    np.testing.assert_allclose(alias, [-1.0, 1.0], atol=1e-12)
    hull = SwayHull(HULL.mass_kg, 0.1, 0.1, 1.12, 998.0, hydrodynamics="measured", kc=2.0)
    line = SimulatedLateralLine(hull, default_rings(), n_modes=3)
    s = hull.flow.shape
    v = np.array([0.2, -0.15])  # sway flows: psi = +-90 deg, b_n = k s_n sin(n psi)
    # the pressure carries the form drag only, (1 - friction) of the drag (skin friction)
    ratio = line.measure(v, 0 * v, du=0 * v) / hull.drag(v) / (1 - float(hull.flow.friction))
    # b_5 = +k s_5, b_7 = -k s_7 for psi = 90 deg: fitted b_1 = k (s_1 - s_5 - s_7)
    np.testing.assert_allclose(ratio, s[0] - s[4] - s[6], rtol=1e-9)
    assert 1.03 < ratio[0] < 1.05
    assert 0.2 < float(hull.flow.friction) < 0.4  # KC = 2: partly attached


def test_rings_of_their_own_radius_read_their_own_cylinder() -> None:
    """A tapered hull (docs/manifest.md "Rings of different radii"): each ring reads the field
    of a cylinder of its own radius. Independent construction for the ``source`` field of a
    held hull (v = 0): the force of ring i is S(24) written out on its strip,
    0.1 rho pi R_i^2 l_i dU/dt + (rho/2) C_d(Re_i) 2 R_i l_i |U| U, with White's C_d at the
    ring's own diameter."""
    from dataclasses import replace as _replace

    radii = (0.1, 0.065)
    rings = tuple(
        _replace(r, radius_m=radius) for r, radius in zip(default_rings(), radii, strict=True)
    )
    line = SimulatedLateralLine(HULL, rings, n_modes=3)
    rng = np.random.default_rng(4)
    u, du = rng.normal(0, 0.2, 50), rng.normal(0, 0.8, 50)
    got = line.force(line.readings(-u, -du, du))
    want = np.zeros(50)
    for radius, ring in zip(radii, rings, strict=True):
        cd = drag_coefficient(reynolds(np.abs(u), 2 * radius, HULL.nu_m2_s))
        l_i = ring.segment_length_m
        want += 0.1 * 998.0 * np.pi * radius**2 * l_i * du
        want += 0.5 * 998.0 * cd * 2 * radius * l_i * np.abs(u) * u
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)
    # and a ring at the hull's radius still reads the hull's own field
    same = SimulatedLateralLine(HULL, (rings[0],), 3)
    np.testing.assert_array_equal(
        same.readings(-u, -du, du)[:, 0], line.readings(-u, -du, du)[:, 0]
    )
