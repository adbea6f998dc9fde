"""The hull-flow model against brute-force integration and independent constructions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.physics.forces import ring_force
from pipeline.physics.fourier import field
from pipeline.physics.hydro import (
    MEASURED,
    SOURCE,
    HullFlow,
    keulegan_carpenter,
    load_tables,
)

R, L, RHO = 0.1, 1.12, 998.0
SEG = 0.56
GAMMA = np.linspace(0.0, 2 * np.pi, 4001)[:-1]  # quadrature points around the ring


def brute_force(coef: np.ndarray, seg: float = SEG) -> np.ndarray:
    """F = -l R int P(gamma) n(gamma) d gamma by the rectangle rule (exact for trig sums)."""
    p = field(coef, GAMMA)  # (..., G)
    dg = GAMMA[1] - GAMMA[0]
    fy = -seg * R * np.sum(p * np.sin(GAMMA), axis=-1) * dg
    fz = -seg * R * np.sum(p * np.cos(GAMMA), axis=-1) * dg
    return np.stack([fy, fz], axis=-1)


def model(kind: str = MEASURED, kc: float | None = None, ca: float | None = None) -> HullFlow:
    return HullFlow.build(kind, R, L, RHO, kc=kc, added_mass_coefficient=ca)


def model_2d() -> HullFlow:
    """The model with the 2-D potential-flow C_a = 1 (the constructions below are 2-D)."""
    return model(ca=1.0)


def test_held_hull_in_accelerating_flow_feels_froude_krylov_plus_added_mass() -> None:
    rng = np.random.default_rng(1)
    du = rng.normal(0.0, 1.0, (50, 2))
    m = model_2d()
    # held: v = 0 and dv/dt = 0, so v_rel = -U (= 0 at this instant), dv_rel = -dU
    coef = m.coefficients(np.zeros_like(du), -du, du)
    f = brute_force(coef)
    m_disp = RHO * math.pi * R**2 * SEG
    expected = (m_disp + m.added_mass_kg(SEG)) * du  # (rho V + m_a) dU/dt
    np.testing.assert_allclose(f, expected, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(f, 2 * m_disp * du, rtol=1e-9)  # 2 rho pi R^2 l for C_a = 1


def test_held_hull_pressure_is_minus_rho_dphi_dt_of_the_potential() -> None:
    # independent construction: phi = U . x (1 + R^2 / r^2) around the held cylinder, so on
    # r = R the unsteady pressure is -rho d phi/dt = -2 rho R dU/dt . n (U = 0 at this instant)
    du = np.array([0.7, -0.3])
    m = model_2d()
    p = field(m.coefficients(np.zeros(2), -du, du), GAMMA)
    expected = -2 * RHO * R * (du[0] * np.sin(GAMMA) + du[1] * np.cos(GAMMA))
    np.testing.assert_allclose(p, expected, atol=1e-9)


def test_hull_accelerating_in_still_water_feels_minus_added_mass() -> None:
    rng = np.random.default_rng(2)
    dv = rng.normal(0.0, 1.0, (50, 2))
    m = model_2d()
    coef = m.coefficients(np.zeros_like(dv), dv, np.zeros_like(dv))
    np.testing.assert_allclose(brute_force(coef), -m.added_mass_kg(SEG) * dv, rtol=1e-9, atol=1e-9)
    # and the pressure is -rho d phi/dt of phi = -R^2 (V . x) / r^2: rho R dV/dt . n on r = R
    p = field(coef[0], GAMMA)
    np.testing.assert_allclose(
        p, RHO * R * (dv[0, 0] * np.sin(GAMMA) + dv[0, 1] * np.cos(GAMMA)), atol=1e-9
    )


def test_printed_s24_s26_s29_fail_the_froude_krylov_test() -> None:
    """S(26)/S(27) (m_a dU/dt, 'or equivalently acceleration of the body') miss rho V dU/dt."""
    du = np.array([[1.0, 0.0]])
    m_disp = RHO * math.pi * R**2 * SEG
    for ca in (0.1, 1.0):  # the source's m_a = 0.1 m, and even the potential-flow m_a
        printed = HullFlow.build(SOURCE, R, L, RHO, added_mass_coefficient=ca)
        f = brute_force(printed.coefficients(np.zeros((1, 2)), -du, du))
        correct = (m_disp + ca * m_disp) * du
        assert abs(f[0, 0] - correct[0, 0]) > 0.9 * m_disp  # misses the whole rho V dU/dt
        np.testing.assert_allclose(f, ca * m_disp * du, rtol=1e-9, atol=1e-12)  # only m_a dU/dt
    # S(29a,b) as printed: (m + m_a) dv/dt = m_a dU/dt: a free neutrally buoyant cylinder
    # (C_a = 1) would lag the fluid at half its acceleration; with the Froude-Krylov force it
    # moves with the fluid, dv/dt = (rho V + m_a) dU/dt / (m + m_a) = dU/dt exactly
    m = model_2d()
    mass = m.displaced_mass_kg()
    free_correct = m.flow_inertia_kg() / (mass + m.added_mass_kg())
    free_printed = m.added_mass_kg() / (mass + m.added_mass_kg())
    assert free_correct == pytest.approx(1.0)
    assert free_printed == pytest.approx(0.5)


def test_field_integrates_to_the_pressure_force() -> None:
    rng = np.random.default_rng(3)
    v = rng.normal(0.0, 0.4, (200, 2))
    dv = rng.normal(0.0, 1.0, (200, 2))
    du = rng.normal(0.0, 1.0, (200, 2))
    for m in (model(kc=7.0), model(kc=3.0), model(), model(SOURCE)):
        coef = m.coefficients(v, dv, du)
        assert coef.shape == (200, 2 * m.n_modes)
        np.testing.assert_allclose(brute_force(coef), m.pressure_force(v, dv, du, SEG), atol=1e-9)
        # the strip force adds the skin friction no pressure carries: -(rho/2) f C_d D l |v| v
        speed = np.hypot(v[:, 0], v[:, 1])[:, None]
        cd = m.drag_coefficient(speed[:, 0])[:, None]
        friction = -0.5 * RHO * float(np.asarray(m.friction)) * cd * 2 * R * SEG * speed * v
        np.testing.assert_allclose(
            m.segment_force(v, dv, du, SEG) - brute_force(coef), friction, atol=1e-9
        )
        fy, fz = ring_force(coef, R, SEG)
        np.testing.assert_allclose(np.stack([fy, fz], -1), brute_force(coef), atol=1e-9)


def test_drag_opposes_and_lift_is_across_the_relative_flow() -> None:
    rng = np.random.default_rng(4)
    v = rng.normal(0.0, 0.4, (100, 2))
    m = model(kc=8.0)
    assert m.cl > 0.3
    drag_only = HullFlow.build(MEASURED, R, L, RHO, kc=8.0)
    f = m.velocity_force(v, SEG)
    speed = np.hypot(v[:, 0], v[:, 1])
    drag = -0.5 * RHO * m.cd * 2 * R * SEG * speed[:, None] * v
    lift = f - drag
    np.testing.assert_allclose(np.sum(lift * v, axis=-1), 0.0, atol=1e-9)  # perpendicular
    np.testing.assert_allclose(lift[:, 1], 0.5 * RHO * m.cl * 2 * R * SEG * v[:, 0] ** 2)
    assert drag_only.cd is not None


def test_field_turns_with_the_relative_flow() -> None:
    # the velocity part of the field, seen from the stagnation point, does not depend on psi
    m = model(kc=5.0)
    m = HullFlow(**{**m.__dict__, "cl": 0.0})
    speed = 0.3
    base = None
    for psi in np.linspace(-np.pi, np.pi, 9):
        v = speed * np.array([np.sin(psi), np.cos(psi)])
        p = field(m.coefficients(v, np.zeros(2), np.zeros(2)), psi + GAMMA)
        if base is None:
            base = p
        np.testing.assert_allclose(p, base, atol=1e-9)


def test_tabulated_cp_is_reproduced_by_its_fourier_expansion() -> None:
    t = load_tables()
    modes = t.cp_modes
    assert modes.size == t.n_modes + 1 >= 7  # at least 6 modes
    # the exact polyline integration against brute-force quadrature
    th = np.linspace(0.0, np.pi, 200001)
    cp = t.cp_at(th)
    for n in range(t.n_modes + 1):
        w = (1.0 if n == 0 else 2.0) / np.pi
        assert modes[n] == pytest.approx(w * np.trapezoid(cp * np.cos(n * th), th), abs=1e-6)
    # the expansion reproduces the table within its stated reading precision
    rebuilt = sum(modes[n] * np.cos(n * np.radians(t.theta_deg)) for n in range(t.n_modes + 1))
    assert np.max(np.abs(rebuilt - t.cp)) <= 0.05
    # a measured separated flow: base pressure well below the S(27) shape, and the published
    # ratio pattern (strong modes 2 and 3, a small negative mode 5)
    assert t.cp[-1] < -1.0
    assert 0.6 < modes[2] / modes[1] < 0.9
    assert 0.3 < modes[3] / modes[1] < 0.6
    assert -0.1 < modes[5] / modes[1] < 0.0
    assert 1.0 < t.cd_steady < 1.3  # subcritical C_d


def test_model_field_base_pressure_matches_the_table() -> None:
    # a hull moving at speed W through still fluid: the field behind it is (rho/2) W^2 C_d/C_d0 Cp
    t = load_tables()
    m = HullFlow.build(MEASURED, R, L, RHO)
    w = 0.25
    p = field(
        m.coefficients(np.array([w, 0.0]), np.zeros(2), np.zeros(2)), np.radians([90.0, 270.0])
    )
    scale = 0.5 * RHO * w**2 * (1 - m.friction) * m.cd / t.cd_steady
    c = t.cp_modes
    n = np.arange(1, c.size)
    expected = scale * np.array([np.sum(c[1:]), np.sum(c[1:] * np.cos(n * np.pi))])
    np.testing.assert_allclose(p, expected, rtol=1e-9)


def test_kc_coefficients_and_end_effect() -> None:
    t = load_tables()
    cd, cm, cl = t.oscillatory(t.kc)
    np.testing.assert_allclose(cd, t.cd)
    np.testing.assert_allclose(cm, t.cm)
    np.testing.assert_allclose(cl, t.cl)
    assert 0.55 < t.end_factor(L / (2 * R)) < 0.7
    assert t.end_factor(1e6) == pytest.approx(1.0, abs=1e-3)
    assert keulegan_carpenter(0.4, 0.3, 0.2) == pytest.approx(0.4 / 0.06)
    m = model(kc=3.0)  # C_m(KC) - 1, times the 3-D factor (test below)
    ca_3d = t.added_mass_factor(L / (2 * R))
    assert m.added_mass_coefficient == pytest.approx((float(t.oscillatory(3.0)[1]) - 1.0) * ca_3d)


def test_3d_added_mass_factor_is_the_spheroid_k2_by_quadrature() -> None:
    """k_2 = beta_0 / (2 - beta_0), beta_0 = a b^2 int_0^inf dl / ((b^2 + l)^2 sqrt(a^2 + l))
    (Lamb 1932 art. 373), integrated numerically: an independent construction of the table."""
    from scipy.integrate import quad

    t = load_tables()

    def k2(l_over_d: float) -> float:
        a, b = l_over_d, 1.0  # semi-axes in units of the radius
        beta0 = (
            a
            * b
            * b
            * quad(lambda x: 1.0 / ((b * b + x) ** 2 * math.sqrt(a * a + x)), 0, np.inf)[0]
        )
        return beta0 / (2.0 - beta0)

    for x, f in zip(t.ca_l_over_d, t.ca_factor, strict=True):
        assert f == pytest.approx(k2(float(x)), abs=2e-4)
    assert t.added_mass_factor(L / (2 * R)) == pytest.approx(k2(L / (2 * R)), abs=3e-3)
    assert model().added_mass_coefficient == pytest.approx(0.909, abs=3e-3)
    assert model(kc=3.0).added_mass_coefficient == pytest.approx(
        (float(t.oscillatory(3.0)[1]) - 1.0) * t.added_mass_factor(L / (2 * R))
    )


def test_low_kc_drag_follows_stokes_wang_and_friction_is_not_in_the_pressure() -> None:
    """Below KC = 1, C_d KC is constant (the Stokes-Wang law at fixed beta, whose formula is
    evaluated here independently); it joins the table at KC = 1."""
    t = load_tables()
    end = t.end_factor(L / (2 * R))

    def stokes_wang(kc: float, beta: float) -> float:
        pb = math.pi * beta
        return 1.5 * math.pi**3 / kc * (pb**-0.5 + 1.0 / pb - 0.25 * pb**-1.5)

    beta = 0.2**2 / (1e-6 * 1.0 / 0.6)
    for kc in (0.3, 0.5, 0.8):
        ratio = t.drag_at(kc) / t.drag_at(1.0)
        assert ratio == pytest.approx(stokes_wang(kc, beta) / stokes_wang(1.0, beta), rel=1e-9)
        assert model(kc=kc).cd == pytest.approx(t.drag_at(kc) * end)
    assert t.drag_at(1.0) == pytest.approx(float(t.cd[0]))
    assert t.drag_at(1.0 - 1e-9) == pytest.approx(t.drag_at(1.0), rel=1e-6)
    assert t.drag_at(4.0) == pytest.approx(float(t.oscillatory(4.0)[0]))
    # attached flow: half the attached drag is friction; separated: a few per cent
    m = model(kc=0.5)
    assert 0.3 < float(m.friction) < 0.5
    assert float(model().friction) == pytest.approx(0.02)
