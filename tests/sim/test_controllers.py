"""PID removes a steady current's error; LLFF with a perfect force measurement removes all."""

import numpy as np
from scipy.integrate import solve_ivp

from pipeline.sim.controllers import PIDGains, llff_force, pid_force, pid_gains_from_bandwidth
from pipeline.sim.sway import OscillatingFlow, SwayHull

HULL = SwayHull(
    mass_kg=998.0 * np.pi * 0.01 * 1.12,
    added_mass_ratio=0.1,
    radius_m=0.1,
    length_m=1.12,
    density_kg_m3=998.0,
)
M = HULL.mass_kg + HULL.added_mass_kg
GAINS = pid_gains_from_bandwidth(M, 2.5, 1.0, 0.2)


def test_gains_place_the_poles_and_meet_s7_s19() -> None:
    poles = np.roots([M, GAINS.kd_n_s_m, GAINS.kp_n_m])
    np.testing.assert_allclose(poles, [-2.5, -2.5], rtol=1e-6)
    assert GAINS.kp_n_m > 0.5 and GAINS.kd_n_s_m > 0.5  # S(7), S(19)
    poles3 = np.roots([M, GAINS.kd_n_s_m, GAINS.kp_n_m, GAINS.ki_n_m_s])
    assert np.all(poles3.real < 0)


def _pid_final_error(gains: PIDGains, current_m_s: float, t_end: float) -> float:
    def rhs(t: float, x: np.ndarray) -> list[float]:
        y, v, z = x
        f = pid_force(gains, -y, -v, z)
        return [v, float(HULL.acceleration(v, current_m_s, 0.0, f)), -y]

    sol = solve_ivp(rhs, (0, t_end), [0.0, 0.0, 0.0], rtol=1e-9, atol=1e-12)
    return float(abs(sol.y[0, -1]))


def test_pid_removes_the_steady_error_of_a_constant_current() -> None:
    pd_error = _pid_final_error(PIDGains(GAINS.kp_n_m, GAINS.kd_n_s_m), 0.2, 60.0)
    pid_error = _pid_final_error(GAINS, 0.2, 60.0)
    assert pd_error > 1e-2  # PD: drag / K_p, about 2 cm
    assert pid_error < 1e-4 * HULL.diameter_m


def _llff_run(feedforward: bool) -> np.ndarray:
    flow = OscillatingFlow(0.2, 0.5)
    pd = PIDGains(GAINS.kp_n_m, GAINS.kd_n_s_m)

    def rhs(t: float, x: np.ndarray) -> list[float]:
        y, v = x
        u, du = float(flow.velocity(t)), float(flow.acceleration(t))
        if feedforward:
            # perfect, instantaneous F_H: with F_c = -F_H + PD, m dv/dt = PD
            a = float(llff_force(pd, -y, -v, 0.0)) / HULL.mass_kg
            f_m = HULL.hydrodynamic_force(v, u, a, du)
            f = llff_force(pd, -y, -v, f_m)
        else:
            f = llff_force(pd, -y, -v, 0.0)
        return [v, float(HULL.acceleration(v, u, du, f))]

    t = np.linspace(0, 20, 401)
    return solve_ivp(rhs, (0, 20), [0.05, 0.0], t_eval=t, rtol=1e-10, atol=1e-12).y[0]


def test_llff_with_a_perfect_measurement_drives_the_error_to_zero() -> None:
    y_ff = _llff_run(True)
    y_pd = _llff_run(False)
    assert abs(y_ff[0]) == 0.05
    assert np.max(np.abs(y_ff[-100:])) < 1e-6  # pure rigid-body PD: exponential decay
    assert np.max(np.abs(y_pd[-100:])) > 1e-3  # without feedforward the flow moves the hull
