"""Flow sensing: the hull-flow model inverted for the flow at a ring (docs/flow.md).

Ring-plane body axes (y starboard, z down), vectors ordered (y, z). Notation: w = dU/dt the
ambient flow's acceleration at the ring, a the hull's acceleration (motion capture), g = w - a
the *relative-flow acceleration* (of the water relative to the hull) and u = U - v the
*relative-flow velocity*; :mod:`pipeline.physics.hydro` writes the hull's velocity relative to
the fluid, v_rel = v - U = -u, and its rate dv_rel = a - w = -g.

**Mode 1 (inertia), Eq. (F1).** The model's mode-1 coefficients m_1 = (b_1, a_1) are linear
in the accelerations plus terms of the velocity alone (hydro.py's module docstring):

    m_1 = L_u w + L_v (a - w) + d_1(v_rel)
    => w = (L_u - L_v)^-1 (m_1 - d_1(v_rel) - L_v a),   g = w - a            (F1)

(``measured``: L_u = -rho R f_k I, L_v = rho R C_a I, so w = -(m_1 - d_1 - rho R C_a a) /
(rho R (1 + C_a)); ``source``: f_k = 0 and m_1 depends on g alone). L_u, L_v and d_1 are read
off :meth:`pipeline.physics.hydro.HullFlow.coefficients` itself (its field at unit
accelerations and at the velocity), never written out again here: every setting of the
model is inverted exactly as the simulator evaluates it.

**Mode 2 (velocity squared), Eq. (F2).** The velocity terms' mode 2 is
M_2(|u|) (cos 2 psi, sin 2 psi), psi = atan2(v_rel,y, v_rel,z): the speed is the inverse of
the model's M_2 (tabulated from the model over speeds, monotonic), the flow's axis psi mod pi.
The sign along the axis is not in mode 2.

**Velocity, the stated filter, Eq. (F3).** In the world frame, with I = int R g dt the integral
of the relative-flow acceleration (exact up to a constant and a drift) and u_2 the mode-2
velocity with the sign of HP[I] along its axis,

    u = LP_fc[u_2] + HP_fc[I]   (HP = 1 - LP, the zero-phase low-pass of
                                  :mod:`pipeline.physics.lowpass` at f_c)              (F3)

above f_c the integral, below it mode 2 (which alone sees a steady current; at the flow's own
frequency mode 2 also holds the wave's pressure curvature, which the model's Hessian term adds
and the low-pass removes). The sign along the axis is taken from the estimate of the pass
before (the first: HP[I]). Where a steady current exceeds the oscillation its sign is in
neither branch (mode 2 is even in u, the integral has no mean): both signs are fixed points,
and the one the passes reach is the one the oscillation's first excursions favour.

**Standard errors.** Linear propagation: var(w) = M var(m_1) M^T + (M L_v) var(a) (M L_v)^T
with M = (L_u - L_v)^-1, the mode-1 variances from the force standard errors
(var(b_1) = se(F_y)^2 / (pi R l)^2) and var(a) from the motion capture's noise. The velocity's:
the acceleration's standard error over the flow's angular frequency, se(u) = se(g) / omega_d,
i.e. the errors of g taken as correlated over a flow period (the calibration's slope, the
latency and the aliased modes scale with the signal), not white (which integrates down).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pipeline.physics.hydro import HullFlow
from pipeline.physics.lowpass import sos

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: Default crossover f_c of the velocity filter (F3) [Hz]: below the plate's 0.3-0.6 Hz.
CROSSOVER_HZ = 0.1
#: A velocity counts as observable where |u| exceeds this many standard errors [-].
VELOCITY_SNR = 2.0
#: Passes of the sign choice in (F3).
_SIGN_PASSES = 4
#: Speeds of the mode-2 table (F2) [m/s].
_SPEEDS = np.geomspace(1e-4, 10.0, 600)


def _mode1(c: FloatArray, n: int) -> FloatArray:
    """(b_1, a_1) of coefficients ``[a_1..a_N, b_1..b_N]``: the (y, z) order."""
    return np.stack([c[..., n], c[..., 0]], axis=-1)


def _mode2(c: FloatArray, n: int) -> FloatArray:
    """(a_2, b_2): the cos 2 psi and sin 2 psi parts."""
    return np.stack([c[..., 1], c[..., n + 1]], axis=-1)


@dataclass(frozen=True)
class InertiaInverse:
    """The mode-1 inversion (F1) of one hull-flow model, with the matrices read off it.

    Attributes:
        flow: the model.
        l_u: d m_1 / d w at v_rel = 0, dv_rel = 0, (2, 2) [Pa s^2/m].
        l_v: d m_1 / d dv_rel, (2, 2) [Pa s^2/m].
        m: (l_u - l_v)^-1 [m/(Pa s^2)].
        speeds: speeds of the mode-2 table [m/s].
        mode2: M_2 at those speeds, signed (the mode's value for v_rel along +z) [Pa].
    """

    flow: HullFlow
    l_u: FloatArray
    l_v: FloatArray
    m: FloatArray
    speeds: FloatArray
    mode2: FloatArray

    @classmethod
    def of(cls, flow: HullFlow) -> InertiaInverse:
        """Read L_u, L_v and M_2 off ``flow.coefficients`` (the field is linear in them)."""
        n = flow.n_modes
        eye, zero = np.eye(2), np.zeros((2, 2))
        l_u = _mode1(flow.coefficients(zero, zero, eye), n).T  # column j: unit w_j
        l_v = _mode1(flow.coefficients(zero, eye, zero), n).T
        m = np.linalg.inv(l_u - l_v)
        v = np.stack([np.zeros_like(_SPEEDS), _SPEEDS], axis=-1)
        mode2 = flow.coefficients(v, np.zeros_like(v), np.zeros_like(v))[:, 1]
        return cls(
            flow, l_u, l_v, np.asarray(m, np.float64), _SPEEDS, np.asarray(mode2, np.float64)
        )

    @property
    def observes_speed(self) -> bool:
        """Whether mode 2 grows strictly with the speed (else the speed is not in it)."""
        d = np.diff(np.abs(self.mode2))
        return bool(np.all(d > 0))

    def velocity_mode1(self, v_rel: npt.ArrayLike) -> FloatArray:
        """d_1(v_rel): the mode-1 (b_1, a_1) of the velocity terms (drag, lift) [Pa]."""
        v = np.asarray(v_rel, dtype=np.float64)
        c = self.flow.coefficients(v, np.zeros_like(v), np.zeros_like(v))
        return _mode1(c, self.flow.n_modes)

    def ambient_acceleration(
        self, m1: npt.ArrayLike, body_accel: npt.ArrayLike, v_rel: npt.ArrayLike | None = None
    ) -> FloatArray:
        """w [m/s^2] from m_1 = (b_1, a_1) [Pa] and the hull's acceleration a, (F1); (..., 2)."""
        m1a = np.asarray(m1, dtype=np.float64)
        a = np.asarray(body_accel, dtype=np.float64)
        rhs = m1a - a @ self.l_v.T
        if v_rel is not None:
            rhs = rhs - self.velocity_mode1(v_rel)
        return np.asarray(rhs @ self.m.T, dtype=np.float64)

    def acceleration_variance(
        self, var_m1: npt.ArrayLike, var_a: npt.ArrayLike
    ) -> tuple[FloatArray, FloatArray]:
        """Variances of (w_y, w_z) and of (g_y, g_z) [m^2/s^4] from independent errors of
        m_1 (var_m1, (..., 2) [Pa^2]) and a (var_a, (..., 2) [m^2/s^4])."""
        vm = np.asarray(var_m1, dtype=np.float64)
        va = np.asarray(var_a, dtype=np.float64)
        ka = -self.m @ self.l_v  # d w / d a
        var_w = vm @ (self.m**2).T + va @ (ka**2).T
        kg = ka - np.eye(2)  # d g / d a (g = w - a)
        var_g = vm @ (self.m**2).T + va @ (kg**2).T
        return np.asarray(var_w), np.asarray(var_g)

    def speed_from_mode2(self, m2: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(|u| [m/s], psi mod pi [rad]) from (a_2, b_2) [Pa], (F2).

        The axis psi is that of v_rel in (y, z): unit vector (sin psi, cos psi), sign open.
        """
        c = np.asarray(m2, dtype=np.float64)
        sign = 1.0 if self.mode2[-1] >= 0 else -1.0
        mag = np.hypot(c[..., 0], c[..., 1])
        speed = np.interp(mag, np.abs(self.mode2), self.speeds, left=0.0)
        psi = 0.5 * np.arctan2(sign * c[..., 1], sign * c[..., 0])
        return np.asarray(speed, dtype=np.float64), np.asarray(psi, dtype=np.float64)


def integrate(x: npt.ArrayLike, t_s: npt.ArrayLike) -> FloatArray:
    """Cumulative trapezoid int x dt along axis 0 from 0 [x s]; NaN samples count as 0."""
    xa = np.nan_to_num(np.asarray(x, dtype=np.float64))
    t = np.asarray(t_s, dtype=np.float64)
    dt = np.diff(t)[(...,) + (None,) * (xa.ndim - 1)]
    out = np.zeros_like(xa)
    out[1:] = np.cumsum(0.5 * (xa[1:] + xa[:-1]) * dt, axis=0)
    return out


def low_pass(x: npt.ArrayLike, fs_hz: float, cutoff_hz: float) -> FloatArray:
    """Zero-phase low-pass of :mod:`pipeline.physics.lowpass` along axis 0 (mean kept)."""
    from scipy import signal

    xa = np.asarray(x, dtype=np.float64)
    mean = xa.mean(axis=0)
    out: FloatArray = signal.sosfiltfilt(sos(cutoff_hz, fs_hz), xa - mean, axis=0) + mean
    return out


def complementary_velocity(
    integral: npt.ArrayLike,
    speed2: npt.ArrayLike,
    axis2: npt.ArrayLike,
    fs_hz: float,
    cutoff_hz: float = CROSSOVER_HZ,
) -> FloatArray:
    """u = LP[u_2] + HP[I], (F3), shape (T, 2) [m/s].

    Args:
        integral: I, the integral of the relative-flow acceleration, (T, 2) [m/s].
        speed2: the mode-2 speed |u|_2, (T,) [m/s].
        axis2: the unit axis of the flow from mode 2, (T, 2) [-] (sign open).
        fs_hz: sample rate [Hz].
        cutoff_hz: f_c [Hz].
    """
    i = np.asarray(integral, dtype=np.float64)
    hp_i = i - low_pass(i, fs_hz, cutoff_hz)
    e = np.asarray(axis2, dtype=np.float64)
    u = hp_i
    for _ in range(_SIGN_PASSES):  # the sign along the axis from the estimate so far
        s = np.where(np.sum(e * u, axis=-1) >= 0, 1.0, -1.0)
        u2 = (s * np.asarray(speed2, dtype=np.float64))[:, None] * e
        u = low_pass(u2, fs_hz, cutoff_hz) + hp_i
    return np.asarray(u, dtype=np.float64)


def dominant_frequency_hz(
    x: npt.ArrayLike, fs_hz: float, band: tuple[float, float], integrate_once: bool = False
) -> float:
    """Frequency of the largest periodogram peak of the (T, 2) signal within ``band`` [Hz].

    With ``integrate_once`` the periodogram is divided by (2 pi f)^2: the peak of the
    velocity whose acceleration ``x`` is (an acceleration's spectrum is tilted towards the
    high frequencies, e.g. the tank's turbulence). NaN samples count as 0; NaN when the band
    holds no frequency bin.
    """
    xa = np.nan_to_num(np.asarray(x, dtype=np.float64))
    xa = xa - xa.mean(axis=0)
    spec = np.sum(np.abs(np.fft.rfft(xa, axis=0)) ** 2, axis=-1)
    f = np.fft.rfftfreq(xa.shape[0], 1.0 / fs_hz)
    if integrate_once:
        spec = spec / np.maximum(2 * np.pi * f, 1e-12) ** 2
    sel = (f >= band[0]) & (f <= band[1])
    if not sel.any():
        return math.nan
    return float(f[sel][np.argmax(spec[sel])])
