"""Each correction of the source (docs/errata.md) fails under the printed form."""

import numpy as np
import pytest

from pipeline.physics import attitude, flow, forces, fourier, hydrostatics

RHO, G, R, L = 998.0, 9.81, 0.1, 1.12
V = np.pi * R**2 * L
GAMMA = np.arange(1, 12, 2) * np.pi / 6
ALPHA = np.pi / 3


def port_pressures_from_geometry(roll: float, pitch: float) -> np.ndarray:
    """Hydrostatic dP per module, from the depth of each port of the rotated hull."""
    q = attitude.quaternion_from_roll_pitch_yaw(roll, pitch, 0.0)
    r = attitude.rotation_matrices(q)

    def p(g: np.ndarray) -> np.ndarray:
        pts = np.stack([0 * g, R * np.sin(g), R * np.cos(g)])
        return -RHO * G * (np.array([0, 0, 1.0]) @ (r @ pts))

    return p(GAMMA + ALPHA / 2) - p(GAMMA - ALPHA / 2)


def printed_s1(theta: float, phi: float, with_g: bool) -> np.ndarray:
    """S(1) as printed (theta called roll, phi pitch), optionally with the missing g."""
    k = RHO * R * (G if with_g else 1.0) * np.cos(theta)
    cos_d = np.cos(GAMMA + ALPHA / 2) - np.cos(GAMMA - ALPHA / 2)
    sin_d = np.sin(GAMMA + ALPHA / 2) - np.sin(GAMMA - ALPHA / 2)
    return k * (np.cos(phi) * cos_d - np.sin(phi) * sin_d)


def test_item1_printed_s1_fails_and_ours_matches_the_geometry() -> None:
    roll, pitch = np.radians(52.0), np.radians(6.0)
    truth = port_pressures_from_geometry(roll, pitch)
    ours = hydrostatics.static_dp(
        attitude.gravity_from_roll_pitch(roll, pitch)[None], GAMMA, ALPHA, RHO, G, R
    )[0]
    np.testing.assert_allclose(ours, truth, atol=1e-9)
    scale = np.abs(truth).max()
    # printed: no g, and roll/pitch named the other way round
    assert np.abs(printed_s1(roll, pitch, with_g=False) - truth).max() > 0.5 * scale
    # even with g restored, reading theta as roll (as the text names it) is wrong
    assert np.abs(printed_s1(roll, pitch, with_g=True) - truth).max() > 0.1 * scale


def test_item2_printed_s3_is_heave_not_sway_and_sway_peaks_at_roll_90() -> None:
    def sway(roll: float, pitch: float) -> float:
        return float(
            forces.buoyancy_force(attitude.gravity_from_roll_pitch(roll, pitch), RHO, G, V)[1]
        )

    def printed_s3(roll: float, pitch: float) -> float:
        return RHO * G * L * np.pi * R**2 * np.cos(roll) * np.cos(pitch)

    roll, pitch = np.radians(30.0), np.radians(10.0)
    assert abs(printed_s3(roll, pitch) - abs(sway(roll, pitch))) > 100.0  # N: not the sway force
    heave = float(
        forces.buoyancy_force(attitude.gravity_from_roll_pitch(roll, pitch), RHO, G, V)[2]
    )
    assert printed_s3(roll, pitch) == pytest.approx(-heave, rel=1e-12)  # it is the heave component
    rolls = np.radians(np.linspace(-180, 180, 3601))
    s = np.array([abs(sway(r, 0.0)) for r in rolls])
    assert np.degrees(abs(rolls[s.argmax()])) == pytest.approx(90.0, abs=0.1)
    assert s.max() == pytest.approx(345.0, abs=1.0)
    assert abs(sway(np.pi, 0.0)) < 1e-9  # the printed "at roll +-pi" has zero sway force


def test_item3_drag_needs_area_and_sign() -> None:
    v = np.array([-0.3, 0.3])
    ours = flow.drag_force(v, RHO, 2 * R, L)
    assert ours[0] > 0 > ours[1]  # opposes the relative velocity
    re = np.abs(v) * 2 * R / flow.WATER_KINEMATIC_VISCOSITY_M2_S
    printed = RHO / 2 * v**2 * flow.drag_coefficient(re)
    assert printed[0] == printed[1]  # same sign either way: cannot oppose motion
    assert abs(printed[1] / ours[1]) == pytest.approx(1 / (2 * R * L))  # and lacks D L [m^2]


def _integrate_sway(pressure) -> float:
    g = np.linspace(0, 2 * np.pi, 4096, endpoint=False)
    return float(-L * R * np.sum(pressure(g) * np.sin(g)) * 2 * np.pi / g.size)


def test_item4_printed_s27_gives_the_wrong_added_mass_force_for_negative_flow() -> None:
    ratio, v_rel, dv_rel = 0.1, -0.2, 1.5
    cd = float(flow.drag_coefficient(abs(v_rel) * 2 * R / flow.WATER_KINEMATIC_VISCOSITY_M2_S))
    m_a = ratio * RHO * V
    modelled = -m_a * dv_rel + float(flow.drag_force(v_rel, RHO, 2 * R, L))
    ours = flow.pressure_coefficients([v_rel, 0.0], [dv_rel, 0.0], R, RHO, ratio)
    assert _integrate_sway(lambda g: fourier.field(ours, g)) == pytest.approx(modelled, rel=1e-9)

    def printed(theta: np.ndarray) -> np.ndarray:
        return ratio * RHO * R * dv_rel * np.cos(theta) + RHO * cd / np.pi * v_rel**2 * (
            np.cos(2 * theta) + np.cos(theta) - 0.5
        )

    psi = np.sign(v_rel) * np.pi / 2  # theta from the upstream stagnation point
    from_stagnation = _integrate_sway(lambda g: printed(g - psi))
    from_sway_axis = _integrate_sway(lambda g: printed(g - np.pi / 2))
    assert abs(from_stagnation - modelled) > 0.5 * abs(m_a * dv_rel)
    assert abs(from_sway_axis - modelled) > 0.5 * abs(float(flow.drag_force(v_rel, RHO, 2 * R, L)))


# ---- items 8-13 (docs/errata.md) ------------------------------------------------------------


def _held_cylinder_force_by_a_numerical_potential(du: np.ndarray) -> np.ndarray:
    """Force on a held 2-D cylinder in a uniformly accelerating flow, built without the model.

    The disturbance potential phi_d = sum_n (A_n cos n t + B_n sin n t) (R / r)^n is fitted by
    least squares to the no-flux condition d(U . x + phi_d)/dr = 0 at 64 points of r = R (a
    numerical solution of the exterior Neumann problem, not the closed form); the pressure of
    the accelerating flow on the surface is -rho d/dt (U . x + phi_d) (U = 0 at this instant, so
    no |grad phi|^2 term), integrated as F = -L int p n R d theta by the midpoint rule.
    Body (y, z) with n = (sin t, cos t) as in the model.
    """
    n_pts, n_modes = 64, 6
    t = (np.arange(n_pts) + 0.5) * 2 * np.pi / n_pts
    rows = []
    for k in range(1, n_modes + 1):  # d/dr of (R/r)^k at r = R is -k / R
        rows += [-k / R * np.cos(k * t), -k / R * np.sin(k * t)]
    a = np.stack(rows, axis=-1)
    out = []
    for d in du:
        # the ambient potential's rate d(U . x)/dt = dU . x, x = R (sin t, cos t)
        rhs = -(d[0] * np.sin(t) + d[1] * np.cos(t))  # -d/dr (dU . x)
        coef, *_ = np.linalg.lstsq(a, rhs, rcond=None)
        dphi_d = sum(
            coef[2 * (k - 1)] * np.cos(k * t) + coef[2 * k - 1] * np.sin(k * t)
            for k in range(1, n_modes + 1)
        )
        p = -RHO * (R * (d[0] * np.sin(t) + d[1] * np.cos(t)) + dphi_d)
        dt = 2 * np.pi / n_pts
        out.append([-L * R * np.sum(p * np.sin(t)) * dt, -L * R * np.sum(p * np.cos(t)) * dt])
    return np.asarray(out)


def test_item8_printed_s24_s26_s29_miss_the_froude_krylov_force() -> None:
    """Held hull in a uniformly accelerating flow: the project's field integrates to the force of
    an independent numerical potential-flow solution, (rho V + m_a) dU/dt; the printed
    S(26)/S(29) form (m_a dU/dt, "or equivalently acceleration of the body") does not."""
    from pipeline.physics.hydro import MEASURED, SOURCE, HullFlow

    du = np.array([[0.8, -0.2], [-0.3, 0.5]])
    independent = _held_cylinder_force_by_a_numerical_potential(du)
    # the numerical solution is twice the displaced mass (rho V + m_a, C_a = 1 in 2-D)
    np.testing.assert_allclose(independent, 2 * RHO * V * du, rtol=1e-9)
    n = 4096
    g = (np.arange(n) + 0.5) * 2 * np.pi / n

    def integrated(m: HullFlow) -> np.ndarray:
        p = fourier.field(m.coefficients(np.zeros_like(du), -du, du), g)
        return (
            -L
            * R
            * np.stack([(p * np.sin(g)).sum(-1), (p * np.cos(g)).sum(-1)], -1)
            * (2 * np.pi / n)
        )

    # the model in 2-D potential flow (C_a = 1; the 3-D factor is docs/synth.md's)
    ours = integrated(HullFlow.build(MEASURED, R, L, RHO, added_mass_coefficient=1.0))
    np.testing.assert_allclose(ours, independent, rtol=1e-9)
    printed = integrated(HullFlow.build(SOURCE, R, L, RHO, added_mass_coefficient=1.0))
    miss = independent - printed
    np.testing.assert_allclose(miss, RHO * V * du, rtol=1e-9)  # exactly the Froude-Krylov force


def test_item9_s1_and_s2_disagree_in_sign() -> None:
    theta, phi = np.radians(10.0), np.radians(25.0)  # S(1)'s theta and phi
    dp = printed_s1(theta, phi, with_g=True)
    c = fourier.fit(dp, GAMMA, ALPHA, 1).coefficients  # [a_1, b_1] of S(1)'s field
    s2 = np.array(
        [-RHO * G * R * np.cos(phi) * np.cos(theta), RHO * G * R * np.sin(phi) * np.cos(theta)]
    )
    np.testing.assert_allclose(c, -s2, rtol=1e-9)  # S(2) is minus S(1)'s coefficients
    assert np.abs(c - s2).max() > 100.0


def test_item10_printed_a_f_is_singular_on_the_printed_ring() -> None:
    a_f = fourier.design_matrix(GAMMA, ALPHA, 3)  # 6 modules, 3 modes: square
    assert a_f.shape == (6, 6)
    np.testing.assert_allclose(a_f[:, 5], 0.0, atol=1e-12)  # b_3: 2 cos 3 gamma_k = 0
    assert np.linalg.matrix_rank(a_f) == 5
    with pytest.raises(np.linalg.LinAlgError):
        np.linalg.inv(np.round(a_f, 12))


def test_item11_s13_is_zero_at_e2_zero_so_s14_cannot_hold() -> None:
    rng = np.random.default_rng(3)
    m, d, kp, kd = 35.0, 5.0, 90.0, 90.0  # 1-DOF: M*, D*, K_p, K_d
    for e1 in rng.normal(0.0, 0.1, 5):
        e2 = 0.0
        s13 = e1 * e2 - e2 * kp * e1 - e2 * d * e2 - e2 * kd * e2
        s14 = (0.5 - kp) * e1**2 + (0.5 - d - kd) * e2**2
        assert s13 == 0.0 and s14 < 0.0  # "dV/dt <= S(14) < 0" is false at e_2 = 0
    # the repair: V = K_p e_1^2 / 2 + M e_2^2 / 2 gives dV/dt = -(D + K_d) e_2^2 <= 0 along
    # the closed loop e_1' = e_2, M e_2' = -K_p e_1 - (D + K_d) e_2 (and LaSalle: e -> 0)
    dt, e1, e2 = 1e-4, 0.1, 0.0
    v_prev = np.inf
    for _ in range(100000):  # 10 s
        e2 += dt * (-kp * e1 - (d + kd) * e2) / m
        e1 += dt * e2
        v = 0.5 * kp * e1**2 + 0.5 * m * e2**2
        assert v <= v_prev + 1e-15
        v_prev = v
    assert abs(e1) < 1e-3


def test_item12_gain_conditions_depend_on_the_unit_of_length() -> None:
    """S(14)/S(7): lambda_min(K_p) > 1/2 compares N/m with a pure number. The project's PID
    (pipeline.sim.controllers) run on the same hull in metres and in millimetres gives the same
    physical motion, while the printed condition passes in one unit and fails in the other."""
    from pipeline.sim.controllers import PIDGains, pid_force

    mass, f_d, w_d = 70.0, 5.0, 2 * np.pi * 0.3  # kg, N, rad/s
    dt, n = 1e-3, 20000

    def run(per_m: float) -> np.ndarray:
        """Sway y [m] of the PID loop with lengths in units of 1/per_m m (gains [N/unit])."""
        gains = PIDGains(90.0 / per_m, 90.0 / per_m, 25.0 / per_m)
        y = v = integ = 0.0  # in the unit
        out = np.empty(n)
        for i in range(n):
            e, e_dot = -y, -v
            integ += e * dt
            f = float(pid_force(gains, e, e_dot, integ)) + f_d * np.sin(w_d * i * dt)
            v += f / mass * per_m * dt  # a [unit/s^2] = F / m [m/s^2] x per_m
            y += v * dt
            out[i] = y / per_m
        return out

    y_m, y_mm = run(1.0), run(1000.0)
    np.testing.assert_allclose(y_mm, y_m, rtol=1e-9, atol=1e-12)  # one physical motion
    assert np.abs(y_m).max() > 1e-3  # a real disturbance response
    printed_condition = [PIDGains(90.0 / k, 90.0 / k).kp_n_m > 0.5 for k in (1.0, 1000.0)]
    assert printed_condition == [True, False]


def test_item13_printed_s35a_regressor_is_not_the_gradient_of_s33a() -> None:
    from pipeline.sim.sliding import FORM_29A, model_force, regressor, sliding_state

    v, y, u, du = np.array([0.3]), np.array([0.05]), np.array([0.1]), np.array([0.4])
    st = sliding_state(y, v, 2.5)
    t1, t2 = np.array([[3.0, 20.0, 0.0]]), np.array([[4.0, 26.0, 0.0]])
    diff = model_force(FORM_29A, t1, 35.0, v, st, u, du) - model_force(
        FORM_29A, t2, 35.0, v, st, u, du
    )
    ours = regressor(FORM_29A, v, st, u, du)
    np.testing.assert_allclose(diff, ours @ (t1 - t2)[0], rtol=1e-12)
    printed = np.array([st.yr_ddot[0] - du[0], v[0] - u[0], 0.0])  # S(35a) as printed
    assert abs(float(diff[0] - printed @ (t1 - t2)[0])) > 0.1
