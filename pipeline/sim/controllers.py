"""Station-keeping controllers in sway, vectorised over simulated cells.

Tracking error e = y_d - y (S(5)) and its rate e_dot = dy_d/dt - v. Control force F_c [N] acts
on the hull as m dv/dt = F_H + F_c.

- PID, S(15): F_c = K_p e + K_d e_dot + K_i int e dt.
- LLFF, S(17): F_c = -F_m + K_p e + K_d e_dot, feeding forward the measured hydrodynamic force
  F_m (the lateral-line estimate of F_H) so that only the rigid body is left to the PD loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class PIDGains:
    """Gains of the PD/PID laws.

    Attributes:
        kp_n_m: proportional gain K_p [N/m].
        kd_n_s_m: derivative gain K_d [N s/m].
        ki_n_m_s: integral gain K_i [N/(m s)] (0 for PD).
        f_max_n: thruster saturation |F_c| <= f_max [N] (inf for none).
    """

    kp_n_m: float
    kd_n_s_m: float
    ki_n_m_s: float = 0.0
    f_max_n: float = float("inf")


def saturate(f: npt.ArrayLike, f_max: float) -> FloatArray:
    """Clip a force command to the thruster capacity [N]."""
    return np.clip(np.asarray(f, dtype=np.float64), -f_max, f_max)


def pid_force(
    gains: PIDGains, e: npt.ArrayLike, e_dot: npt.ArrayLike, e_integral: npt.ArrayLike
) -> FloatArray:
    """PID control force S(15) [N] from e [m], e_dot [m/s] and int e dt [m s]."""
    f = (
        gains.kp_n_m * np.asarray(e)
        + gains.kd_n_s_m * np.asarray(e_dot)
        + gains.ki_n_m_s * np.asarray(e_integral)
    )
    return saturate(f, gains.f_max_n)


def llff_force(
    gains: PIDGains, e: npt.ArrayLike, e_dot: npt.ArrayLike, f_measured: npt.ArrayLike
) -> FloatArray:
    """Lateral-line force feedforward S(17) [N]: -F_m + K_p e + K_d e_dot (no integral)."""
    f = -np.asarray(f_measured) + gains.kp_n_m * np.asarray(e) + gains.kd_n_s_m * np.asarray(e_dot)
    return saturate(f, gains.f_max_n)


def pid_gains_from_bandwidth(
    inertia_kg: float,
    bandwidth_rad_s: float,
    damping_ratio: float,
    integral_corner_ratio: float = 0.0,
    f_max_n: float = float("inf"),
) -> PIDGains:
    """PD/PID gains placing the closed-loop poles of the rigid body (m + m_a) s^2 [-].

    K_p = M w_n^2, K_d = 2 zeta M w_n (poles of M s^2 + K_d s + K_p at natural frequency w_n
    and damping zeta), K_i = K_p * (integral_corner_ratio * w_n): the integral corner sits a
    factor below w_n so it removes steady errors without eating the phase margin.
    S(7) (and S(19) for the feedforward loop) then hold: K_p, K_d > 1/2 in SI units.

    Args:
        inertia_kg: M = m + m_a [kg].
        bandwidth_rad_s: w_n [rad/s].
        damping_ratio: zeta [-].
        integral_corner_ratio: integral corner / w_n [-] (0 for PD).
        f_max_n: thruster saturation [N].
    """
    kp = inertia_kg * bandwidth_rad_s**2
    kd = 2.0 * damping_ratio * inertia_kg * bandwidth_rad_s
    ki = kp * integral_corner_ratio * bandwidth_rad_s
    return PIDGains(kp_n_m=kp, kd_n_s_m=kd, ki_n_m_s=ki, f_max_n=f_max_n)
