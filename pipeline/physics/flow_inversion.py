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
(var(b_1) = se(F_y)^2 / (pi R l)^2) and var(a) from the motion capture's noise; the parts of
var(m_1) constant in time are left out where the stage removes g's mean (docs/flow.md F4).
The velocity's (:func:`velocity_variance`, V1-V4, and :func:`transition_variance`, V5): each
part of g's error as the integral and the high-pass treat it: white noise as a high-passed
random walk, errors that follow the flow as coherent at omega_d (their RMS over a period over
omega_d), the mocap's as its velocity error, the high-pass's own loss as a known-size bias.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pipeline.physics.hydro import HullFlow
from pipeline.physics.lowpass import ORDER, noise_gain, sos
from pipeline.physics.model_error import moving_mean

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: Default crossover f_c of the velocity filter (F3) [Hz]: below the plate's 0.3-0.6 Hz.
CROSSOVER_HZ = 0.1
#: Default cutoff of the zero-phase low-pass of m_1 before the inversion (F1) [Hz]: the
#: flow's content ends at the tank turbulence's 3 Hz (pipeline/data/hydrodynamics.toml
#: [turbulence]), which the order-4 filter keeps within 1e-3 (flat below 0.42 f_c); above it
#: m_1 holds only the ports' white noise, 96 % of whose variance the filter removes at 200 Hz.
ACCEL_LOWPASS_HZ = 8.0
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


def iteration_gain(inv: InertiaInverse, speed_m_s: float, f_d_hz: float) -> float:
    """Loop gain of the passes through the velocity terms of mode 1 (F1, F3) [-].

    A pass computes w from m_1 - d_1(v_rel) with v_rel = -u from the previous pass's w, and u
    is the integral of w: an error dw of w becomes du = dw / (i omega_d) at the flow's
    frequency, and the next pass's w errs by M (d d_1 / d v_rel) du. The passes contract, and
    converge, only where rho = ||M J|| / omega_d < 1, J the Jacobian of d_1 at the flow's
    amplitude (both directions averaged; spectral norm); the drag's J grows with the speed,
    so an error that raises the speed raises rho: on the models' own fields the passes
    converge for rho below about 0.5 and diverge from about 0.6
    (``tests/physics/test_flow_inversion.py``). For ``measured`` at the campaign's flows rho is
    0.04-0.07; for ``source`` (inertia 20 times smaller, drag larger) 4-8 at 0.3 m/s: each pass
    multiplies the velocity's error, so the iteration cannot converge, whatever the number of
    passes (a joint solve of m_1 = L g + d_1(-u), du/dt = g, would be needed).
    """
    if not (math.isfinite(speed_m_s) and math.isfinite(f_d_hz) and f_d_hz > 0):
        return math.nan
    eps = max(1e-6, 1e-3 * speed_m_s)
    jac = np.zeros((2, 2))
    for axis in range(2):
        v = np.zeros((1, 2))
        v[0, axis] = speed_m_s
        for k in range(2):
            dv = np.zeros((1, 2))
            dv[0, k] = eps
            d = inv.velocity_mode1(v + dv) - inv.velocity_mode1(v - dv)
            jac[:, k] += 0.5 * d[0] / (2 * eps)
    return float(np.linalg.norm(inv.m @ jac, 2) / (2 * math.pi * f_d_hz))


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


def high_pass(x: npt.ArrayLike, fs_hz: float, cutoff_hz: float) -> FloatArray:
    """HP_fc[x] along axis 0, the velocity's high-pass (F3, docs/flow.md): x's departure d from
    its least-squares line, minus the zero-phase low-pass of d zero-padded by
    :data:`RECORD_PAD_S` / f_c at both ends.

    The line is what a constant error of the integrand makes of an integral; a line has no
    content above f_c, but the zero-phase filter's start-up at a record's ends does not take
    it out: begun in the steady state of the end sample (the filter's default), a slope s lags
    by the group delay (about 4 s at 0.1 Hz) and leaves a transient of order s x 4 s lasting
    longer than a short trial's record. The zero padding starts the filter from rest on a
    signal of zero mean and slope, so only the record's own content below f_c (its finite
    length: :func:`record_variance`, V6) is left, not the value at its ends (on a 21.5 s record
    of a 70 mm/s sine at 0.3 or 0.6 Hz with a 4 mm/s^2 slope: 0.1-0.6 mm/s rms over its middle
    against 0.7-2.0 mm/s for x - LP[x], tests/physics/test_flow_inversion.py)."""
    from scipy import signal

    xa = np.asarray(x, dtype=np.float64)
    n = xa.shape[0]
    if n < 3:
        return np.asarray(xa - xa.mean(axis=0), dtype=np.float64)
    s = np.arange(n, dtype=np.float64)
    s -= s.mean()
    slope = np.tensordot(s, xa, axes=(0, 0)) / float(s @ s)
    d = xa - xa.mean(axis=0) - np.multiply.outer(s, slope)
    pad = int(math.ceil(RECORD_PAD_S * fs_hz / cutoff_hz))
    zeros = np.zeros((pad, *xa.shape[1:]))
    padded = np.concatenate([zeros, d, zeros], axis=0)
    lp = signal.sosfiltfilt(sos(cutoff_hz, fs_hz), padded, axis=0, padtype=None)
    return np.asarray(d - lp[pad : pad + n], dtype=np.float64)


#: Zero padding of :func:`high_pass` at each end, in periods 1 / f_c of the crossover [-]:
#: longer than the low-pass's impulse response (order 4 there and back).
RECORD_PAD_S = 2.0


def record_variance(
    u: npt.ArrayLike, fs_hz: float, cutoff_hz: float, where: npt.ArrayLike
) -> FloatArray:
    """Mean-square error [m^2/s^2] per axis that the high-pass of a finite record leaves on
    the velocity (V6, docs/flow.md): a record of T seconds has a mean and a slope of its own
    (a sine over a non-integer number of periods), which :func:`high_pass` cannot tell from a
    drift and takes out, and the content that makes them spreads over the band below 1 / T
    into the middle of the record. Its size is that of the same defect on the estimate itself,

        V6 = < (HP_fc[u] - u)^2 >_where,

    ``u`` (T, 2) [m/s] the estimate (NaN as 0), the mean over the samples ``where`` (T,) (the
    disturbed part): the estimate holds HP[u_true], whose own mean and slope over the record
    are those of the flow up to the part of them already removed. One value per trial and
    axis (the defect's shape is not known from the data, only its size). Checked against
    the realised defect over random phases and frequencies, tests/physics/test_flow_inversion.py."""
    x = np.nan_to_num(np.asarray(u, dtype=np.float64))
    m = np.asarray(where, dtype=bool)
    if m.sum() < 3:
        return np.zeros(x.shape[1:])
    d = high_pass(x, fs_hz, cutoff_hz) - x
    return np.asarray(np.mean(d[m] ** 2, axis=0), dtype=np.float64)


def high_pass_gain(f_hz: npt.ArrayLike, cutoff_hz: float) -> FloatArray:
    """Amplitude gain of HP = 1 - LP at ``f_hz``: (f/f_c)^(2n) / (1 + (f/f_c)^(2n)) [-] (the
    zero-phase low-pass's |H|^2 = 1 / (1 + (f/f_c)^(2n)), :mod:`pipeline.physics.lowpass`)."""
    x = (np.asarray(f_hz, dtype=np.float64) / cutoff_hz) ** (2 * ORDER)
    return np.asarray(x / (1.0 + x), dtype=np.float64)


def integrated_white_gain(fs_hz: float, cutoff_hz: float) -> float:
    """Variance [s^2] of HP_fc[int e dt] per unit variance of white noise e sampled at fs (V1).

    Two-sided PSD 1 / f_s, the integral's gain 1 / (2 pi f), the high-pass's
    x^(2n) / (1 + x^(2n)) with x = f / f_c:

        G = (2 / f_s) int_0^inf HP(f)^2 / (2 pi f)^2 df
          = 2 / (f_s (2 pi)^2 f_c) int_0^inf x^(4n-2) / (1 + x^(2n))^2 dx

    and the last integral equals int_0^inf (1 + x^(2n))^-2 dx (x -> 1/x), so
    G = :func:`pipeline.physics.lowpass.noise_gain` (f_c, f_s) / (2 pi f_c)^2: the random walk
    of white noise, high-passed, has the variance of the low-passed noise over (2 pi f_c)^2.
    """
    return noise_gain(cutoff_hz, fs_hz) / (2 * math.pi * cutoff_hz) ** 2


def split_m1_variance(
    var_m1: npt.ArrayLike, white_share: npt.ArrayLike, constant_share: npt.ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(white, constant, rest) parts of var(m_1) (..., 2) [Pa^2] from the shares (2,) [-] of
    the white and the constant terms (their sum at most 1): the rest follows the flow."""
    v = np.asarray(var_m1, dtype=np.float64)
    w = np.clip(np.asarray(white_share, dtype=np.float64), 0.0, 1.0)
    c = np.clip(np.asarray(constant_share, dtype=np.float64), 0.0, 1.0 - w)
    return np.asarray(v * w), np.asarray(v * c), np.asarray(v * (1.0 - w - c))


def velocity_variance(
    inv: InertiaInverse,
    var_m1_white: npt.ArrayLike,
    var_m1_rest: npt.ArrayLike,
    var_body_velocity: npt.ArrayLike,
    fs_hz: float,
    cutoff_hz: float,
    f_d_hz: float,
    u: npt.ArrayLike,
    plane: npt.ArrayLike | None = None,
) -> FloatArray:
    """Variance of u = HP_fc[int g dt] per sample and axis [m^2/s^2], (V1)-(V4).

    Args:
        inv: the inversion (its M and L_v map m_1's and the hull's errors onto g).
        var_m1_white: the white part of var(m_1) (module noise), (T, 2) [Pa^2]: a random
            walk through the integral, whose high-pass has :func:`integrated_white_gain`
            times its variance (V1).
        var_m1_rest: the part that follows the flow (slope, latency, the widths' scaling,
            unmodelled field), (T, 2) [Pa^2]: coherent at the flow's angular frequency
            omega_d, so se / omega_d (V3), with var(g) its mean over a period (the integral
            lags the error by a quarter period). The part constant in time is not an argument: its
            ramp is removed with g's mean (F4) and by the high-pass.
        var_body_velocity: the mocap velocity's variance in body axes, (T, 2) [m^2/s^2]: the
            integral of the hull's acceleration error is its velocity error, through
            d g / d a (V2).
        fs_hz, cutoff_hz: sample rate and f_c [Hz].
        f_d_hz: the flow's dominant frequency [Hz] (NaN: the variance is NaN).
        u: the estimated velocity (T, 2) [m/s]: the high-pass's loss at f_d,
            (1 - HP(f_d)) |u|, a known-size bias of either sign (V4).
        plane: where the integral is taken in another frame than the ring's (the stage's
            world y-z plane, docs/flow.md F3): the map A(t) (T, 2, 2) of that plane's vectors
            onto the ring-plane body (y, z) (:func:`pipeline.estimation.flow.to_body`, the
            axial part included), None: the integral in body axes. The errors of g, taken
            independent between body y and z, are then carried into the plane as a covariance
            C_p = A^-1 diag(var g) A^-T, integrated there (V1, V3, each over a period of
            omega_d) and turned back, A(t) C_E A(t)^T: a hull rolling while the integral
            remembers a sway error shows part of it in heave (V7; on passive-2 of the default
            campaign the clock offset's 3 mm/s of sway error, times a roll of 0.31 rad rms,
            made a -1.0 mm/s heave bias no body-axis term held). An upper bound: the plane's
            share of a product of two flow-frequency signals is at 0 and 2 omega_d, not at
            omega_d (1.7 times the realised mean square for an error in phase with the
            roll's rate, the clock offset's; 2.7 at random phases; tests/physics/
            test_flow_inversion.py).
    """
    zero = np.zeros_like(np.asarray(var_m1_white, dtype=np.float64))
    _, var_g_white = inv.acceleration_variance(var_m1_white, zero)
    _, var_g_rest = inv.acceleration_variance(var_m1_rest, zero)
    ok = math.isfinite(f_d_hz) and f_d_hz > 0
    n = max(1, int(round(fs_hz / f_d_hz))) if ok else 1
    omega = 2 * math.pi * f_d_hz if ok else math.nan
    gain_white = integrated_white_gain(fs_hz, cutoff_hz)
    if plane is None:
        # the integral of a coherent error lags it by a quarter period: its size is the
        # error's RMS over a period, not its value at the sample
        var_g_rest = np.stack([moving_mean(var_g_rest[:, j], n) for j in range(2)], axis=-1)
        var_int = var_g_white * gain_white + var_g_rest / omega**2
    else:
        var_int = _plane_integral_variance(
            np.asarray(plane, dtype=np.float64), var_g_white * gain_white, var_g_rest / omega**2, n
        )
    _, var_v = inv.acceleration_variance(zero, var_body_velocity)
    loss = 1.0 - float(high_pass_gain(f_d_hz, cutoff_hz)) if ok else math.nan
    out: FloatArray = var_int + var_v + (loss * np.asarray(u, dtype=np.float64)) ** 2
    return out


def _plane_integral_variance(
    a: FloatArray, var_white: FloatArray, var_rest: FloatArray, n: int
) -> FloatArray:
    """Body-axis variance (T, 2) of an integral taken in another plane (``velocity_variance``'s
    ``plane``): the body variances (T, 2) of the white and the coherent part (their gains
    applied), as covariances C = A^-1 diag(v) A^-T in the plane, the coherent one averaged
    over its period (``n`` samples: the integral's memory), the white one over the same (its
    random walk remembers longer still), and back, diag(A C A^T). For a constant A it returns
    the body variances themselves (tests/physics/test_flow_inversion.py)."""
    ok = np.isfinite(a).all(axis=(1, 2)) & (np.abs(np.linalg.det(np.nan_to_num(a))) > 0)
    a_inv = np.full_like(a, np.nan)
    a_inv[ok] = np.linalg.inv(a[ok])
    cov = np.einsum("tij,tj,tkj->tik", a_inv, var_white + var_rest, a_inv)  # NaN rows stay NaN
    flat = cov.reshape(len(cov), 4)
    smooth = np.stack([moving_mean(flat[:, j], n) for j in range(4)], axis=-1).reshape(cov.shape)
    out = np.einsum("tij,tjk,tik->ti", a, smooth, a)
    out[~np.isfinite(cov).all(axis=(1, 2))] = np.nan
    return np.asarray(out, dtype=np.float64)


def transition_variance(u: npt.ArrayLike, fs_hz: float, cutoff_hz: float) -> FloatArray:
    """Mean-square error [m^2/s^2] per axis that the high-pass leaves on a velocity's content
    just above f_c (V5): a component at f >= f_c passes with gain HP(f) < 1, so the estimate
    holds HP(f) U(f) and misses (1 - HP(f)) U(f) = ((1 - HP) / HP) of what it holds; summed
    (Parseval) over the bins with HP(f) >= 1/2 of the estimate ``u`` (T, 2) [m/s] itself (NaN
    as 0). Content below f_c is not in the estimate and not in this term: what the ring
    cannot see (docs/flow.md "Observability")."""
    x = np.nan_to_num(np.asarray(u, dtype=np.float64))
    x = x - x.mean(axis=0)
    n = x.shape[0]
    if n < 2:
        return np.zeros(x.shape[1:])
    spec = np.fft.rfft(x, axis=0)
    gain = high_pass_gain(np.fft.rfftfreq(n, 1.0 / fs_hz), cutoff_hz)
    keep = gain >= 0.5
    ratio = np.where(keep, (1.0 - gain) / np.where(keep, gain, 1.0), 0.0)
    out: FloatArray = 2.0 * np.sum(np.abs(ratio[:, None] * spec) ** 2, axis=0) / n**2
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
    hp_i = high_pass(i, fs_hz, cutoff_hz)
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


def low_pass_impulse_response(fs_hz: float, cutoff_hz: float) -> FloatArray:
    """h(tau) [1/s] of the zero-phase low-pass LP_fc of :func:`high_pass`, tau = k / f_s for
    k = -K..K, K = :data:`RECORD_PAD_S` f_s / f_c (the padding: the support the high-pass
    keeps): the filter run forward and backward on a unit-area impulse, so sum h / f_s = 1.
    Its Fourier transform is |H|^2 = 1 / (1 + (f / f_c)^(2n)) (checked against that inverse
    transform, tests/physics/test_flow_inversion.py); at 0.1 Hz h(0) = 0.205 / s, zero near
    5 s, a negative lobe of -0.022 / s at 6-8 s."""
    from scipy import signal

    k = int(math.ceil(RECORD_PAD_S * fs_hz / cutoff_hz))
    x = np.zeros(2 * k + 1)
    x[k] = fs_hz
    h = signal.sosfiltfilt(sos(cutoff_hz, fs_hz), x, padtype=None)
    return np.asarray(h, dtype=np.float64)


#: The flow counts as started where its mean square over a period first reaches this share
#: of its median over the disturbed part (:func:`flow_onset`): a half, so that an abrupt
#: start is found at its instant (the centred window then half in the flow); a gradual one
#: later, which :func:`start_variance` then states the larger.
ONSET_SHARE = 0.5


def flow_onset(u: npt.ArrayLike, fs_hz: float, f_d_hz: float, where: npt.ArrayLike) -> int:
    """Index of the flow's start in ``u`` (T, 2) (NaN as 0): the first sample where the
    centred mean of |u|^2 over one period 1 / f_d reaches :data:`ONSET_SHARE` of its median
    over the samples ``where`` (the disturbed part); 0 where it never does (a record that
    starts in the flow: its first sample is the switch-on, the high-pass's zero padding)."""
    x = np.nan_to_num(np.asarray(u, dtype=np.float64))
    m = np.asarray(where, dtype=bool)
    n_p = max(1, int(round(fs_hz / f_d_hz)))
    power = moving_mean(np.sum(x**2, axis=1), n_p)
    level = float(np.median(power[m])) if m.any() else math.nan
    if not (math.isfinite(level) and level > 0):
        return 0
    hit = np.flatnonzero(power >= ONSET_SHARE * level)
    return int(hit[0]) if hit.size else 0


def start_variance(
    u: npt.ArrayLike, fs_hz: float, cutoff_hz: float, f_d_hz: float, where: npt.ArrayLike
) -> FloatArray:
    """Variance [m^2/s^2] per sample and axis of the high-pass's response to the flow's own
    start and to the record's end (V8, docs/flow.md). Where a flow switches on, HP_fc[u] - u =
    -LP_fc[u] is not small: the displacement int u dt steps by D there (a sine of amplitude A
    switched on at phase phi leaves a mean displacement D = (A / omega) cos phi after it), and
    the low-pass of a step of the displacement is D h(t - t_s), h the low-pass's impulse
    response (:func:`low_pass_impulse_response`: 0.205 / s at 0, zero near 5 s, -0.022 / s at
    6-8 s at 0.1 Hz). The phase is not known: over a uniform one E[D^2] = A^2 / (2 omega^2), so

        V8(t) = (A_s^2 h(t - t_s)^2 + A_e^2 h(t - t_e)^2) / (2 omega_d^2)

    per axis, t_s the flow's start (:func:`flow_onset`, from ``u`` (T, 2) [m/s] itself, the
    estimate, NaN as 0: on the example campaign the wave reaches the hull 1.4-2.7 s after the
    quiet window ends), A_s^2 twice the mean square of the two periods after it, t_e one
    sample past the record's end (the high-pass's zero padding switches the flow off there)
    and A_e^2 twice the mean square of the last two periods; ``where`` the disturbed part (the
    onset's level). Exact for an abrupt start (a Monte Carlo of switched-on sines at random
    phases through :func:`high_pass`: 1.0-1.15 of the realised root-mean-square transient 1-5
    s after the start at 0.3 and 0.6 Hz, tests/physics/test_flow_inversion.py); an upper bound
    for a start spread over a fraction of a period or more, whose D is smaller (a 1.5 s ramp:
    1.3 times at 0.3 Hz, five times at 0.6 Hz). The amplitude's changes within the flow are not
    in it. NaN where f_d is not finite."""
    x = np.nan_to_num(np.asarray(u, dtype=np.float64))
    n_t = x.shape[0]
    if n_t < 3:
        return np.zeros(x.shape)
    if not (math.isfinite(f_d_hz) and f_d_hz > 0):
        return np.full(x.shape, math.nan)
    h = low_pass_impulse_response(fs_hz, cutoff_hz)
    k = h.size // 2
    n2 = max(1, int(round(2.0 * fs_hz / f_d_hz)))
    start = flow_onset(x, fs_hz, f_d_hz, where)
    idx = np.arange(n_t)
    out = np.zeros_like(x)
    for at, amp2 in (
        (start, 2.0 * np.mean(x[start : start + n2] ** 2, axis=0)),
        (n_t, 2.0 * np.mean(x[-n2:] ** 2, axis=0)),
    ):
        lag = idx - at
        resp = np.where(np.abs(lag) <= k, h[np.clip(lag + k, 0, 2 * k)], 0.0)
        out += np.multiply.outer(resp**2, amp2)
    return np.asarray(out / (2.0 * (2 * math.pi * f_d_hz) ** 2), dtype=np.float64)
