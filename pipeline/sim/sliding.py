"""Sliding-mode, adaptive sliding-mode and adaptive lateral-line laws in sway, over cells.

Conventions (fixed here; the source prints none, docs/errata.md item 7). The tracking error is
``Y~ = Y - Y_d`` (position minus set point; the opposite sign of S(5)'s e_1), so that

    s = dY~/dt + lambda Y~                      (S(28))
    dY_r/dt = dY/dt - s = dY_d/dt - lambda Y~,  d2Y_r/dt2 = d2Y_d/dt2 - lambda dY~/dt

and with V = (1/2) M s^2 + (1/2) Theta~^T Gamma Theta~ (S(32), M = m + m_a, Theta~ = Theta^ -
Theta) the model forms S(29a-c) give, for the control forces S(33a-c),

    M ds/dt = Phi . Theta~ - k_d s  [- C s for 29a],     Phi = regressor (S(35a-c))

so dV/dt = -k_d s^2 + Theta~^T (s Phi + Gamma dTheta^/dt), and the adaptation

    dTheta^/dt = -Gamma^-1 Phi s                               (S(36a-c))

makes dV/dt = -k_d s^2 <= 0. With this sign convention for Y~ the printed signs of S(36a-c)
and S(37b) are the right ones; with S(5)'s e_1 = Y_d - Y in S(28) every one of them would be
reversed (and the parameter errors would grow): ``docs/control-sim.md`` has the derivation and
tests/sim/test_sliding.py checks both numerically.

Two corrections to the printed forms, as for the drag in S(24) (docs/errata.md item 3): the squared
velocities of S(29b, c), S(31b, c), S(33b, c) and S(35b, c) are ``|x| x`` (drag opposes the
motion), and the regressor of S(35a) that matches the control force S(33a) as printed,
C^ (dY_r/dt - U), is ``dY_r/dt - U`` (S(35a) prints v - U, which differs by s and would leave a
sign-indefinite term C~ s^2 in dV/dt).

Model forms are integer codes per cell: 0 = S(29a) linear drag in the relative velocity,
1 = S(29b) quadratic drag in the relative velocity, 2 = S(29c) quadratic drag in the hull
velocity plus an unknown disturbance force F_d. Parameter vectors are ``[m_a^, C^, F_d^]``
(F_d^ unused, kept 0, for 29a and 29b).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: Model-form codes and their names in tables.
FORM_29A, FORM_29B, FORM_29C = 0, 1, 2
FORM_NAMES = ("29a", "29b", "29c")


@dataclass(frozen=True)
class SlidingGains:
    """Gains of the sliding-mode laws S(31), S(33), S(37).

    Attributes:
        lambda_rad_s: sliding-line bandwidth lambda [1/s] (S(28)).
        kd_n_s_m: linear gain k_d on s [N s/m].
        ks_n: robust switching gain k_s [N] (S(31) only).
        epsilon_m_s: boundary-layer thickness epsilon of tanh(s / epsilon) [m/s].
        f_max_n: thruster saturation [N].
    """

    lambda_rad_s: float
    kd_n_s_m: float
    ks_n: float
    epsilon_m_s: float
    f_max_n: float = float("inf")


@dataclass(frozen=True)
class SlidingState:
    """Sliding variable and reference motion of S(28) for station keeping or tracking.

    Attributes:
        s: sliding variable s [m/s].
        yr_dot: reference velocity dY_r/dt = dY/dt - s [m/s].
        yr_ddot: reference acceleration d2Y_r/dt2 [m/s^2].
    """

    s: FloatArray
    yr_dot: FloatArray
    yr_ddot: FloatArray


def signed_square(x: npt.ArrayLike) -> FloatArray:
    """|x| x: the squared velocity of S(29b, c) with the sign of the motion."""
    a = np.asarray(x, dtype=np.float64)
    return np.asarray(np.abs(a) * a, dtype=np.float64)


def sliding_state(
    y: npt.ArrayLike,
    v: npt.ArrayLike,
    lambda_rad_s: float,
    y_d: npt.ArrayLike = 0.0,
    v_d: npt.ArrayLike = 0.0,
    a_d: npt.ArrayLike = 0.0,
) -> SlidingState:
    """s, dY_r/dt and d2Y_r/dt2 (S(28)) from position y [m], velocity v [m/s] and the set point.

    Y~ = y - y_d; s = dY~/dt + lambda Y~; dY_r/dt = v_d - lambda Y~; d2Y_r/dt2 = a_d -
    lambda dY~/dt.
    """
    e = np.asarray(y, dtype=np.float64) - np.asarray(y_d, dtype=np.float64)
    e_dot = np.asarray(v, dtype=np.float64) - np.asarray(v_d, dtype=np.float64)
    s = e_dot + lambda_rad_s * e
    yr_dot = np.asarray(v_d, dtype=np.float64) - lambda_rad_s * e
    yr_ddot = np.asarray(a_d, dtype=np.float64) - lambda_rad_s * e_dot
    s, yr_dot, yr_ddot = (
        np.array(x, dtype=np.float64) for x in np.broadcast_arrays(s, yr_dot, yr_ddot)
    )
    return SlidingState(s=s, yr_dot=yr_dot, yr_ddot=yr_ddot)


def model_force(
    form: npt.ArrayLike,
    theta_hat: npt.ArrayLike,
    mass_kg: float,
    v: npt.ArrayLike,
    state: SlidingState,
    u_hat: npt.ArrayLike,
    du_hat: npt.ArrayLike,
    fk_mass_kg: float = 0.0,
) -> FloatArray:
    """Model-based part of S(31a-c) / S(33a-c) [N] (everything but -k_d s - k_s tanh(s/eps)).

    29a: C^ (dY_r/dt - U^) - (m_f + m_a^) dU^/dt + (m + m_a^) d2Y_r/dt2
    29b: C^ |v - U^| (v - U^) - (m_f + m_a^) dU^/dt + (m + m_a^) d2Y_r/dt2   (s + dY_r/dt = v)
    29c: C^ |v| v - F_d^ + (m + m_a^) d2Y_r/dt2

    with m_f = ``fk_mass_kg`` the known displaced mass rho V of the Froude-Krylov force that
    S(29a,b) omit (docs/errata.md item 8; 0 reproduces the printed forms). m_f is known (the
    hull is neutrally buoyant, m_f = m), so the regressor S(35a,b) and the laws S(36a,b) keep
    their form.

    Args:
        form: model-form code per cell (0, 1, 2 = 29a, 29b, 29c).
        theta_hat: estimates ``[m_a^ [kg], C^ [N s/m or N s^2/m^2], F_d^ [N]]``, shape (n, 3).
        mass_kg: rigid-body mass m [kg] (known).
        v: hull velocity [m/s].
        state: the sliding state.
        u_hat: flow-velocity estimate U^ [m/s] (not used by 29c).
        du_hat: its rate dU^/dt [m/s^2] (not used by 29c).
        fk_mass_kg: m_f, the Froude-Krylov mass rho V (0: the printed S(29a,b)) [kg].
    """
    f = np.asarray(form)
    th = np.asarray(theta_hat, dtype=np.float64)
    ma, c, fd = th[..., 0], th[..., 1], th[..., 2]
    v = np.asarray(v, dtype=np.float64)
    u = np.asarray(u_hat, dtype=np.float64)
    du = np.asarray(du_hat, dtype=np.float64)
    inertia = (mass_kg + ma) * state.yr_ddot
    drag = np.select(
        [f == FORM_29A, f == FORM_29B],
        [c * (state.yr_dot - u), c * signed_square(v - u)],
        c * signed_square(v),
    )
    flow = np.where(f == FORM_29C, -fd, -(fk_mass_kg + ma) * du)
    return np.asarray(drag + flow + inertia, dtype=np.float64)


def regressor(
    form: npt.ArrayLike,
    v: npt.ArrayLike,
    state: SlidingState,
    u_hat: npt.ArrayLike,
    du_hat: npt.ArrayLike,
) -> FloatArray:
    """Regressor Phi (S(35a-c), corrected) of shape (n, 3), matching :func:`model_force`.

    29a: [d2Y_r - dU, dY_r - U, 0]; 29b: [d2Y_r - dU, |v - U| (v - U), 0];
    29c: [d2Y_r, |v| v, -1].
    """
    f = np.asarray(form)
    v = np.asarray(v, dtype=np.float64)
    u = np.asarray(u_hat, dtype=np.float64)
    du = np.asarray(du_hat, dtype=np.float64)
    is_c = f == FORM_29C
    phi1 = np.where(is_c, state.yr_ddot, state.yr_ddot - du)
    phi2 = np.select(
        [f == FORM_29A, f == FORM_29B],
        [state.yr_dot - u, signed_square(v - u)],
        signed_square(v),
    )
    phi3 = np.where(is_c, -1.0, 0.0)
    return np.stack(np.broadcast_arrays(phi1, phi2, phi3), axis=-1).astype(np.float64)


def sliding_force(
    form: npt.ArrayLike,
    theta_hat: npt.ArrayLike,
    mass_kg: float,
    v: npt.ArrayLike,
    state: SlidingState,
    u_hat: npt.ArrayLike,
    du_hat: npt.ArrayLike,
    gains: SlidingGains,
    fk_mass_kg: float = 0.0,
    switching: bool = True,
) -> FloatArray:
    """Sliding-mode control force S(31a-c) [N], saturated at the thruster capacity.

    With ``switching=False`` the adaptive sliding-mode force S(33a-c): the same law without
    the switching term k_s tanh(s / epsilon).
    """
    f = model_force(form, theta_hat, mass_kg, v, state, u_hat, du_hat, fk_mass_kg)
    f = f - gains.kd_n_s_m * state.s
    if switching:
        f = f - gains.ks_n * np.tanh(state.s / gains.epsilon_m_s)
    return np.clip(f, -gains.f_max_n, gains.f_max_n)


def adaptation_rate(phi: npt.ArrayLike, s: npt.ArrayLike, gamma: npt.ArrayLike) -> FloatArray:
    """dTheta^/dt = -Gamma^-1 Phi s (S(36a-c), signs derived from S(32)), shape (n, 3).

    Args:
        phi: regressor, shape (n, 3).
        s: sliding variable [m/s], shape (n,).
        gamma: diagonal of Gamma, ``[gamma_1, gamma_2, gamma_3]`` per cell, shape (n, 3) or (3,).
    """
    p = np.asarray(phi, dtype=np.float64)
    return np.asarray(-p * np.asarray(s)[..., None] / np.asarray(gamma), dtype=np.float64)


def lyapunov(
    s: npt.ArrayLike,
    inertia_kg: float,
    theta_error: npt.ArrayLike | None = None,
    gamma: npt.ArrayLike | None = None,
) -> FloatArray:
    """V = (1/2) M s^2 + (1/2) Theta~^T Gamma Theta~ [J] (S(32); S(28) text without Theta~).

    The source writes V = M s^2 and differentiates it as s M ds/dt; the factor 1/2 makes the two
    consistent and does not change any sign.
    """
    v = 0.5 * inertia_kg * np.asarray(s, dtype=np.float64) ** 2
    if theta_error is not None and gamma is not None:
        te = np.asarray(theta_error, dtype=np.float64)
        v = v + 0.5 * np.sum(np.asarray(gamma) * te * te, axis=-1)
    return np.asarray(v, dtype=np.float64)


def adaptive_ll_force(
    cf_hat: npt.ArrayLike,
    f_measured: npt.ArrayLike,
    mass_kg: float,
    state: SlidingState,
    gains: SlidingGains,
) -> FloatArray:
    """Adaptive lateral-line control force S(37a) [N]: -C_F^ F_m + m d2Y_r/dt2 - k_d s.

    For the dynamics m dv/dt = F_H + F_c with F_H = C_F F_m (the rigid-body mass m is known).
    """
    f = (
        -np.asarray(cf_hat) * np.asarray(f_measured)
        + mass_kg * state.yr_ddot
        - gains.kd_n_s_m * state.s
    )
    return np.clip(np.asarray(f, dtype=np.float64), -gains.f_max_n, gains.f_max_n)


def adaptive_ll_rate(s: npt.ArrayLike, f_measured: npt.ArrayLike, gamma: float) -> FloatArray:
    """dC_F^/dt = s F_m / gamma (S(37b); sign derived from V = m s^2/2 + gamma C_F~^2/2) [1/s]."""
    return np.asarray(np.asarray(s) * np.asarray(f_measured) / gamma, dtype=np.float64)
