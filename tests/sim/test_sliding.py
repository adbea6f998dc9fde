"""Sliding and adaptive laws: V does not grow, parameter errors shrink, printed-sign checks.

The plants here are the model forms S(29a-c) and m dv/dt = C_F F_m + F_c themselves (so the
laws' guarantees apply exactly), integrated in continuous time with scipy.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pipeline.sim.sliding import (
    FORM_29A,
    FORM_29B,
    FORM_29C,
    SlidingGains,
    adaptation_rate,
    adaptive_ll_force,
    adaptive_ll_rate,
    lyapunov,
    model_force,
    regressor,
    signed_square,
    sliding_force,
    sliding_state,
)

MASS = 35.1
MA = 3.51
M = MASS + MA
C_TRUE = {FORM_29A: 19.0, FORM_29B: 112.0, FORM_29C: 112.0}
FD_TRUE = 2.0  # constant disturbance force of the 29c plant [N]
GAINS = SlidingGains(lambda_rad_s=2.5, kd_n_s_m=M * 2.5, ks_n=7.0, epsilon_m_s=0.025)
A, W = 0.2, np.pi  # flow amplitude [m/s] and angular frequency [rad/s]


def flow(t: float) -> tuple[float, float]:
    return A * np.sin(W * t), A * W * np.cos(W * t)


def reference(t: float) -> tuple[float, float, float]:
    """A two-tone set-point path: persistent excitation for the parameter estimates."""
    w1, w2 = 1.3, 3.1
    y = 0.1 * np.sin(w1 * t) + 0.05 * np.sin(w2 * t)
    v = 0.1 * w1 * np.cos(w1 * t) + 0.05 * w2 * np.cos(w2 * t)
    a = -0.1 * w1**2 * np.sin(w1 * t) - 0.05 * w2**2 * np.sin(w2 * t)
    return y, v, a


def plant_acceleration(form: int, v: float, u: float, du: float, fc: float) -> float:
    c = C_TRUE[form]
    if form == FORM_29A:
        drag = -c * (v - u) + MA * du
    elif form == FORM_29B:
        drag = -c * float(signed_square(v - u)) + MA * du
    else:
        drag = -c * float(signed_square(v)) + FD_TRUE
    return (drag + fc) / M


def theta_true(form: int) -> np.ndarray:
    return np.array([MA, C_TRUE[form], FD_TRUE if form == FORM_29C else 0.0])


@pytest.mark.parametrize("form", [FORM_29A, FORM_29B, FORM_29C])
def test_sliding_lyapunov_does_not_grow_in_the_nominal_case(form: int) -> None:
    theta = theta_true(form)[None, :]

    def rhs(t: float, x: np.ndarray) -> list[float]:
        y, v = x
        u, du = flow(t)
        st = sliding_state(np.array([y]), np.array([v]), GAINS.lambda_rad_s)
        f = sliding_force([form], theta, MASS, [v], st, [u], [du], GAINS)[0]
        return [v, plant_acceleration(form, v, u, du, float(f))]

    t = np.linspace(0, 8, 801)
    sol = solve_ivp(rhs, (0, 8), [0.15, 0.0], t_eval=t, rtol=1e-10, atol=1e-12)
    s = sliding_state(sol.y[0], sol.y[1], GAINS.lambda_rad_s).s
    v_lyap = lyapunov(s, M)
    assert np.all(np.diff(v_lyap) <= 1e-9 * v_lyap[0])
    assert v_lyap[-1] < 1e-6 * v_lyap[0]


def _adaptive_run(form: int, sign: float, t_end: float = 30.0) -> tuple[np.ndarray, np.ndarray]:
    """Tracking run of S(33) + S(36); ``sign = -1`` feeds the laws s of S(5)'s e_1 = Y_d - Y."""
    gamma = np.array([0.02, 1e-3 if form == FORM_29A else 1e-5, 5e-3])
    th_true = theta_true(form)

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        y, v, th = x[0], x[1], x[2:]
        u, du = flow(t)
        yd, vd, ad = reference(t)
        st = sliding_state(np.array([y]), np.array([v]), GAINS.lambda_rad_s, yd, vd, ad)
        f = sliding_force([form], th[None, :], MASS, [v], st, [u], [du], GAINS, switching=False)[0]
        phi = regressor([form], [v], st, [u], [du])
        dth = adaptation_rate(phi, sign * st.s, gamma)[0]
        if form != FORM_29C:
            dth[2] = 0.0
        return np.concatenate([[v, plant_acceleration(form, v, u, du, float(f))], dth])

    th0 = th_true * np.array([1.3, 0.7, 1.0]) + np.array([0, 0, -1.5 if form == FORM_29C else 0])
    t = np.linspace(0, t_end, 601)
    sol = solve_ivp(rhs, (0, t_end), [0.0, 0.0, *th0], t_eval=t, rtol=1e-9, atol=1e-11)
    yd, vd, ad = reference(sol.t)
    s = sliding_state(sol.y[0], sol.y[1], GAINS.lambda_rad_s, yd, vd, ad).s
    err = sol.y[2:].T - th_true
    return lyapunov(s, M, err, gamma), np.linalg.norm(err / th_true.clip(1.0), axis=1)


@pytest.mark.parametrize("form", [FORM_29A, FORM_29B, FORM_29C])
def test_adaptive_laws_reduce_the_parameter_error(form: int) -> None:
    v_lyap, err = _adaptive_run(form, +1.0)
    assert np.all(np.diff(v_lyap) <= 1e-7 * v_lyap[0])  # S(34) with S(36): dV/dt = -k_d s^2
    assert err[-1] < 0.5 * err[0]


@pytest.mark.parametrize("form", [FORM_29A, FORM_29C])
def test_printed_signs_with_the_s5_error_would_make_it_grow(form: int) -> None:
    v_lyap, err = _adaptive_run(form, -1.0, t_end=15.0)
    assert v_lyap[-1] > v_lyap[0]
    assert err[-1] > err[0]


def test_force_is_linear_in_the_parameters_with_the_regressor() -> None:
    # what makes dV/dt = s Phi . Theta~: F(theta1) - F(theta2) = Phi . (theta1 - theta2)
    rng = np.random.default_rng(3)
    n = 30
    form = np.repeat([FORM_29A, FORM_29B, FORM_29C], 10)
    y, v, u, du = (rng.normal(0, 0.2, n) for _ in range(4))
    st = sliding_state(y, v, 2.5)
    t1, t2 = rng.normal(5, 2, (n, 3)), rng.normal(5, 2, (n, 3))
    diff = model_force(form, t1, MASS, v, st, u, du) - model_force(form, t2, MASS, v, st, u, du)
    phi = regressor(form, v, st, u, du)
    np.testing.assert_allclose(diff, np.sum(phi * (t1 - t2), axis=1), rtol=1e-10, atol=1e-10)


def _adaptive_ll_run(sign: float) -> tuple[np.ndarray, np.ndarray]:
    cf_true, gamma = 1.0, 0.05

    def f_m(t: float) -> float:
        return 3.0 * np.sin(W * t) + 1.5 * np.sin(2.3 * W * t + 0.4)

    def rhs(t: float, x: np.ndarray) -> list[float]:
        y, v, cf = x
        st = sliding_state(np.array([y]), np.array([v]), GAINS.lambda_rad_s)
        f = adaptive_ll_force(cf, f_m(t), MASS, st, GAINS)[0]
        dcf = float(adaptive_ll_rate(sign * st.s, f_m(t), gamma)[0])
        return [v, (cf_true * f_m(t) + float(f)) / MASS, dcf]

    t = np.linspace(0, 20, 401)
    sol = solve_ivp(rhs, (0, 20), [0.0, 0.0, 1.3], t_eval=t, rtol=1e-10, atol=1e-12)
    s = sliding_state(sol.y[0], sol.y[1], GAINS.lambda_rad_s).s
    err = sol.y[2] - cf_true
    return lyapunov(s, MASS, err[:, None], np.array([gamma])), np.abs(err)


def test_adaptive_lateral_line_gain_converges() -> None:
    v_lyap, err = _adaptive_ll_run(+1.0)
    assert np.all(np.diff(v_lyap) <= 1e-9 * v_lyap[0])
    assert err[-1] < 0.2 * err[0]


def test_adaptive_lateral_line_with_reversed_sign_diverges() -> None:
    v_lyap, err = _adaptive_ll_run(-1.0)
    assert v_lyap[-1] > v_lyap[0] and err[-1] > err[0]
