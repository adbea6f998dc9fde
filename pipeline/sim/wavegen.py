"""Heaving-plate wave generator and the travelling disturbance flow it makes at each ring.

The plate root heaves as ``z_p(t) = A E_p(t) sin(2 pi f (t - t_on))`` [m], with a smooth
start/stop envelope E_p. The plate radiates a surface wave that reaches the hull obliquely, at
the angle beta between its direction of travel and the sway axis (world y). Linear (Airy) wave
theory (:mod:`pipeline.physics.waves`) puts the horizontal orbital velocity along the direction
of travel d = (-sin beta, cos beta) in world (x, y) (the wave reaches body +x = world -x later),
so at the hull's depth d_h below the surface, with eta = h - d_h and r = tanh(k eta):

    U_y(x, t) = U_0 E(t - tau_g(x)) sin(omega (t - tau_p(x)))                  (sway)  [m/s]
    U_x(x, t) = -tan(beta) U_y                                               (axial, world x)
    U_z(x, t) = (r / cos beta) U_0 E(t - tau_g(x)) cos(omega (t - tau_p(x)))   (up)

with U_0 = G A omega (1 + spread x) the sway amplitude (:func:`flow_amplitude_m_s`): the
horizontal amplitude along d is U_0 / cos beta, of which the vertical one is the fraction r
(0.41 at 0.3 Hz and 0.89 at 0.6 Hz for the tank's h = 1.2 m, d_h = 0.6 m, beta = 35 degrees),
and tanh(2 k eta) / cos beta for the bound second harmonic (a Stokes harmonic travels with the
fundamental at wave number 2k). The ambient wave pressure p = -rho dphi/dt has the world
Hessian of a plane wave (:func:`pressure_hessian_world`): H_zz = k^2 p and, horizontally,
H_ij = -d_i d_j H_zz (so H_yy = -cos^2 beta H_zz, not -H_zz), H_iz = (d_i / d_y) H_yz.

so the flow speed scales with A f (Supp. Fig. 7 caption). A ring at body position x along the
hull sees the wave later by x sin(beta) / c: phase delay tau_p = (d + x sin beta) / c with phase
speed c, envelope delay tau_g = (d + x sin beta) / c_g with group speed c_g, from the
finite-depth dispersion relation omega^2 = g k tanh(k h). Rings therefore see different flow.
A weak second harmonic (wave steepness) and incoherent tank turbulence (a f^(-5/3) velocity
spectrum at 0.8-3 Hz, its intensity a stated fraction of the wave's and bounded so that its
inertial force does not exceed the wave's; ``pipeline/data/hydrodynamics.toml`` [turbulence])
make the flow realistic rather than a pure sinusoid. After the plate stops, the flow at the
hull decays exponentially (the tank settles, as in Supp. Fig. 6c).

Flows are sums of :class:`FlowComponent` (a sinusoid under an envelope), evaluated exactly at
any sample times; :func:`flow_and_rate` gives the flow and its time derivative.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import numpy as np
import numpy.typing as npt

from pipeline.physics import waves
from pipeline.physics.hydro import data_section, keulegan_carpenter

FloatArray = npt.NDArray[np.float64]

#: Time step of the central difference used for flow rates [s] (flows vary on ~0.1 s scales).
_RATE_STEP_S = 1e-4


@dataclass(frozen=True)
class Envelope:
    """Smooth on/off envelope E(t) in [0, 1].

    Zero before ``t_on_s``, a raised-cosine ramp to one over ``ramp_s``, one until ``t_off_s``,
    then an exponential decay with time constant ``decay_s`` [s].
    """

    t_on_s: float
    ramp_s: float
    t_off_s: float
    decay_s: float

    def __call__(self, t_s: npt.ArrayLike) -> FloatArray:
        t = np.asarray(t_s, dtype=np.float64)
        rise = np.clip((t - self.t_on_s) / max(self.ramp_s, 1e-9), 0.0, 1.0)
        e = 0.5 - 0.5 * np.cos(np.pi * rise)
        late = t > self.t_off_s
        if np.any(late):
            # the decay starts from whatever the ramp reached at t_off
            e_off = float(
                0.5
                - 0.5
                * math.cos(
                    math.pi * min(max((self.t_off_s - self.t_on_s) / max(self.ramp_s, 1e-9), 0), 1)
                )
            )
            e = np.where(late, e_off * np.exp(-(t - self.t_off_s) / self.decay_s), e)
        return np.asarray(e, dtype=np.float64)


@dataclass(frozen=True)
class FlowComponent:
    """One term ``E(t - delay) [amp_y sin(w (t - delay) + phase), amp_z cos(...)]`` [m/s].

    Attributes:
        amp_y_m_s: amplitude of the horizontal (world sway) velocity [m/s].
        amp_z_m_s: amplitude of the vertical (world up) velocity [m/s].
        omega_rad_s: angular frequency [rad/s].
        phase_rad: phase [rad].
        envelope: on/off envelope (in the ring's arrival time).
        delay_s: envelope delay [s] (group delay to this ring).
        phase_delay_s: phase delay [s] (phase delay to this ring).
        shear_y_per_s: amplitude of the vertical gradient dU_y/dz (world up) [1/s], in phase
            with U_y (linear wave: k tanh(k (h - d)) amp_y).
        shear_z_per_s: amplitude of dU_z/dz [1/s], in phase with U_z (k coth(k (h - d)) amp_z).
        axial_ratio: U_x / U_y, the world-x (axial) velocity in phase with U_y: d_x / d_y of
            the direction of travel (-tan beta for the plate's wave; 0: in the (y, up) plane).
    """

    amp_y_m_s: float
    amp_z_m_s: float
    omega_rad_s: float
    phase_rad: float
    envelope: Envelope
    delay_s: float = 0.0
    phase_delay_s: float = 0.0
    shear_y_per_s: float = 0.0
    shear_z_per_s: float = 0.0
    axial_ratio: float = 0.0

    def shear(self, t_s: npt.ArrayLike) -> FloatArray:
        """Vertical gradients (dU_y/dz, dU_z/dz) of this component, shape (T, 2) [1/s]."""
        t = np.asarray(t_s, dtype=np.float64)
        e = self.envelope(t - self.delay_s)
        arg = self.omega_rad_s * (t - self.phase_delay_s) + self.phase_rad
        return np.stack(
            [self.shear_y_per_s * e * np.sin(arg), self.shear_z_per_s * e * np.cos(arg)], -1
        )

    def velocity(self, t_s: npt.ArrayLike) -> FloatArray:
        """World (U_y, U_z) of this component, shape (T, 2) [m/s]."""
        t = np.asarray(t_s, dtype=np.float64)
        e = self.envelope(t - self.delay_s)
        arg = self.omega_rad_s * (t - self.phase_delay_s) + self.phase_rad
        return np.stack([self.amp_y_m_s * e * np.sin(arg), self.amp_z_m_s * e * np.cos(arg)], -1)

    def velocity3(self, t_s: npt.ArrayLike) -> FloatArray:
        """World (U_x, U_y, U_z) of this component, shape (T, 3) [m/s]."""
        yz = self.velocity(t_s)
        return np.concatenate([self.axial_ratio * yz[..., :1], yz], axis=-1)

    def hessian_shape(self) -> FloatArray:
        """World (x, y, up) Hessian of the plane wave's pressure per unit (H_yz, H_zz), (2, 3, 3).

        For travel along the horizontal unit vector d (d_x / d_y = ``axial_ratio``) the
        pressure varies as cos(k d . x - omega t) f(z), so H_ij = -d_i d_j H_zz between the
        horizontal axes (Laplace: H_xx + H_yy = -H_zz), and H_iz = (d_i / d_y) H_yz.
        """
        dy = 1.0 / np.sqrt(1.0 + self.axial_ratio**2)
        dx = self.axial_ratio * dy
        per_yz = np.zeros((3, 3))
        per_yz[0, 2] = per_yz[2, 0] = dx / dy
        per_yz[1, 2] = per_yz[2, 1] = 1.0
        per_zz = np.zeros((3, 3))
        per_zz[2, 2] = 1.0
        per_zz[:2, :2] = -np.outer([dx, dy], [dx, dy])
        return np.stack([per_yz, per_zz])


@dataclass(frozen=True)
class RingFlow:
    """The flow seen by one ring: a sum of components (zero flow if empty)."""

    components: tuple[FlowComponent, ...]

    def velocity(self, t_s: npt.ArrayLike) -> FloatArray:
        """World flow velocity (U_y, U_z) at the ring, shape (T, 2) [m/s]."""
        t = np.asarray(t_s, dtype=np.float64)
        out = np.zeros((*t.shape, 2))
        for c in self.components:
            out += c.velocity(t)
        return out

    def velocity3(self, t_s: npt.ArrayLike) -> FloatArray:
        """World flow velocity (U_x, U_y, U_z) at the ring, shape (T, 3) [m/s]."""
        t = np.asarray(t_s, dtype=np.float64)
        out = np.zeros((*t.shape, 3))
        for c in self.components:
            out += c.velocity3(t)
        return out

    def shear(self, t_s: npt.ArrayLike) -> FloatArray:
        """Vertical gradients (dU_y/dz, dU_z/dz) at the ring, shape (T, 2) [1/s]."""
        t = np.asarray(t_s, dtype=np.float64)
        out = np.zeros((*t.shape, 2))
        for c in self.components:
            if c.shear_y_per_s or c.shear_z_per_s:
                out += c.shear(t)
        return out


def flow_and_rate(flow: RingFlow, t_s: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Flow velocity (T, 2) [m/s] and its time derivative (T, 2) [m/s^2] (central difference)."""
    t = np.asarray(t_s, dtype=np.float64)
    u = flow.velocity(t)
    du = (flow.velocity(t + _RATE_STEP_S) - flow.velocity(t - _RATE_STEP_S)) / (2 * _RATE_STEP_S)
    return u, du


def flow_and_rate3(flow: RingFlow, t_s: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """World (x, y, up) flow velocity (T, 3) [m/s] and its rate (T, 3) [m/s^2]."""
    t = np.asarray(t_s, dtype=np.float64)
    u = flow.velocity3(t)
    du = (flow.velocity3(t + _RATE_STEP_S) - flow.velocity3(t - _RATE_STEP_S)) / (2 * _RATE_STEP_S)
    return u, du


def pressure_hessian_world(flow: RingFlow, t_s: npt.ArrayLike, density_kg_m3: float) -> FloatArray:
    """World (x, y, up) Hessian [Pa/m^2] of the waves' ambient pressure, shape (T, 3, 3).

    Per component, (H_yz, H_zz) from the linearised momentum equation (:func:`pressure_hessian`)
    spread over the plane wave's full Hessian (:meth:`FlowComponent.hessian_shape`).
    """
    t = np.asarray(t_s, dtype=np.float64)
    out = np.zeros((*t.shape, 3, 3))
    for c in flow.components:
        if not (c.shear_y_per_s or c.shear_z_per_s):
            continue
        rate = (c.shear(t + _RATE_STEP_S) - c.shear(t - _RATE_STEP_S)) / (2 * _RATE_STEP_S)
        h2 = -density_kg_m3 * rate  # (T, 2): H_yz, H_zz
        shape = c.hessian_shape()
        out += h2[..., 0, None, None] * shape[0] + h2[..., 1, None, None] * shape[1]
    return out


def pressure_hessian(flow: RingFlow, t_s: npt.ArrayLike, density_kg_m3: float) -> FloatArray:
    """Second derivatives (d2p/dy dz, d2p/dz2) [Pa/m^2] of the wave's ambient pressure, (T, 2).

    From the linearised momentum equation grad p = -rho dU/dt in the (y, up) plane of the wave:
    d2p/dy dz = -rho d/dt dU_y/dz and d2p/dz2 = -rho d/dt dU_z/dz (d2p/dy2 = -cos^2 beta
    d2p/dz2 for oblique incidence: :func:`pressure_hessian_world`). Time derivative by
    central difference.
    """
    t = np.asarray(t_s, dtype=np.float64)
    rate = (flow.shear(t + _RATE_STEP_S) - flow.shear(t - _RATE_STEP_S)) / (2 * _RATE_STEP_S)
    return np.asarray(-density_kg_m3 * rate, dtype=np.float64)


def wave_number(frequency_hz: float, depth_m: float, gravity_m_s2: float = 9.81) -> float:
    """Wave number k [rad/m] from omega^2 = g k tanh(k h) (:func:`waves.wave_number`)."""
    return waves.wave_number(2 * math.pi * frequency_hz, depth_m, gravity_m_s2)


def wave_speeds(
    frequency_hz: float, depth_m: float, gravity_m_s2: float = 9.81
) -> tuple[float, float]:
    """Phase speed c and group speed c_g [m/s] of a surface wave of frequency f in depth h."""
    k = wave_number(frequency_hz, depth_m, gravity_m_s2)
    c = 2 * math.pi * frequency_hz / k
    kh = k * depth_m
    cg = 0.5 * c * (1 + (2 * kh / math.sinh(2 * kh) if kh < 300 else 0.0))
    return c, cg


@dataclass(frozen=True)
class PlateRun:
    """One run of the heaving plate.

    Attributes:
        frequency_hz: heave frequency f [Hz].
        amplitude_m: root heave amplitude A [m].
        t_on_s: time the plate starts [s from the log start].
        t_off_s: time the plate stops [s].
        ramp_s: start-up ramp of the plate drive [s].
    """

    frequency_hz: float
    amplitude_m: float
    t_on_s: float
    t_off_s: float
    ramp_s: float = 2.0

    @property
    def omega_rad_s(self) -> float:
        """2 pi f [rad/s]."""
        return 2 * math.pi * self.frequency_hz

    def position(self, t_s: npt.ArrayLike) -> FloatArray:
        """Plate root heave position A E_p(t) sin(2 pi f (t - t_on)) [m]."""
        t = np.asarray(t_s, dtype=np.float64)
        env = Envelope(self.t_on_s, self.ramp_s, self.t_off_s, 0.3)(t)
        return np.asarray(
            self.amplitude_m * env * np.sin(self.omega_rad_s * (t - self.t_on_s)), np.float64
        )


@dataclass(frozen=True)
class TankGeometry:
    """Where the plate and the hull sit in the tank, and how the wave reaches the hull.

    Attributes:
        depth_m: still-water depth h [m].
        distance_m: distance from the plate to the hull's midpoint [m].
        incidence_rad: angle beta between the wave direction and the sway axis [rad]; the
            component along the hull makes the phase lag between rings.
        hull_depth_m: depth d of the hull's axis below the still surface [m].
        transfer: velocity transfer G (flow amplitude at the hull per plate root velocity A omega).
            Not a physical constant: inferred from the source's measured force level through
            the hull-flow model and the whole flow by the stated rule of
            :mod:`pipeline.sim.hydro_setup` (the 90th percentile of the held hull's |F_y| is
            18 N): 0.991 with the ``measured`` model, 4.3 with the ``source`` one.
        vertical_ratio: r_v, vertical over horizontal orbital velocity at the hull depth;
            ``None`` (default): linear wave theory, tanh(k (h - d)).
        harmonic2: relative amplitude of the second harmonic (wave steepness).
        settle_s: decay time constant of the flow after the plate stops [s].
        spread: relative amplitude change per metre along the hull (spreading, shadowing).
    """

    depth_m: float = 1.2
    distance_m: float = 4.0
    incidence_rad: float = math.radians(35.0)
    hull_depth_m: float = 0.6
    transfer: float = 0.991
    vertical_ratio: float | None = None

    def vertical_ratios(self, frequency_hz: float) -> tuple[float, float]:
        """U_z / U_y of the fundamental and of its bound second harmonic at the hull [-].

        Linear wave theory: tanh(k (h - d)) / cos(beta) (the orbital velocity lies along the
        direction of travel, of which U_y is the cos(beta) part), 2k for the harmonic.
        """
        if self.vertical_ratio is not None:
            return self.vertical_ratio, self.vertical_ratio
        k = wave_number(frequency_hz, self.depth_m)
        height = self.depth_m - self.hull_depth_m  # z + h at the hull
        c = math.cos(self.incidence_rad)
        return math.tanh(k * height) / c, math.tanh(2 * k * height) / c

    @property
    def axial_ratio(self) -> float:
        """U_x / U_y of the wave, -tan(beta) (world x; 0 with a fixed ``vertical_ratio``) [-]."""
        return 0.0 if self.vertical_ratio is not None else -math.tan(self.incidence_rad)

    harmonic2: float = 0.12
    settle_s: float = 6.0
    spread: float = 0.15


@dataclass(frozen=True)
class Turbulence:
    """The tank's incoherent flow (``pipeline/data/hydrodynamics.toml`` [turbulence]).

    Attributes:
        spectrum_exponent: velocity spectrum S(f) ~ f^exponent [-] (-5/3).
        f_low_hz: lowest component frequency [Hz].
        f_high_hz: highest component frequency [Hz].
        n_components: components per ring.
        intensity: rms turbulent sway velocity over the wave's sway amplitude U_0 [-].
        max_force_share: bound on the rms held-hull inertial force over the wave's [-].
    """

    spectrum_exponent: float
    f_low_hz: float
    f_high_hz: float
    n_components: int
    intensity: float
    max_force_share: float


@cache
def load_turbulence() -> Turbulence:
    """The packaged [turbulence] parameters."""
    d = data_section("turbulence")
    return Turbulence(
        float(d["spectrum_exponent"]),
        float(d["f_low_hz"]),
        float(d["f_high_hz"]),
        int(d["n_components"]),
        float(d["intensity"]),
        float(d["max_force_share"]),
    )


def turbulence_amplitudes(
    frequencies_hz: npt.ArrayLike,
    rms_m_s: float,
    exponent: float,
    wave_accel_rms_m_s2: float,
    max_force_share: float,
) -> FloatArray:
    """Sway amplitudes [m/s] of turbulence components at ``frequencies_hz``.

    Each component's variance follows the spectrum, a_j^2 / 2 ~ f_j^exponent (components drawn
    uniformly over the band), the sum of the variances is ``rms_m_s`` squared, and if the
    components' rms acceleration (the held hull's inertial force is proportional to it)
    exceeds ``max_force_share`` times the wave's, all are scaled down to that bound.
    """
    f = np.asarray(frequencies_hz, dtype=np.float64)
    if f.size == 0:
        return np.zeros(0)
    var = f**exponent
    amp = np.sqrt(2.0 * var / var.sum()) * rms_m_s
    accel = float(np.sqrt(np.sum((amp * 2 * np.pi * f) ** 2) / 2.0))
    bound = max_force_share * wave_accel_rms_m_s2
    if accel > bound > 0:
        amp = amp * (bound / accel)
    return np.asarray(amp, dtype=np.float64)


def plate_flow(
    plate: PlateRun,
    tank: TankGeometry,
    x_ring_m: float,
    rng: np.random.Generator,
    n_turbulence: int | None = None,
    turbulence_m_s: float | None = None,
) -> RingFlow:
    """The disturbance flow at a ring at body position ``x_ring_m`` along the hull [m].

    The random draws (second-harmonic phase, turbulence components) come from ``rng``; call it
    with a generator seeded for the trial so that all rings share the harmonic phase (one wave)
    but get their own turbulence. ``n_turbulence`` and ``turbulence_m_s`` (rms sway velocity
    [m/s]) default to the packaged [turbulence] parameters (intensity times U_0); the
    turbulence is isotropic in the ring plane, at most as forceful as the wave
    (:func:`turbulence_amplitudes`).
    """
    c, cg = wave_speeds(plate.frequency_hz, tank.depth_m)
    path = tank.distance_m + x_ring_m * math.sin(tank.incidence_rad)
    tau_p, tau_g = path / c, path / cg
    u0 = flow_amplitude_m_s(plate, tank, x_ring_m)
    env = Envelope(plate.t_on_s, plate.ramp_s, plate.t_off_s, tank.settle_s)
    w = plate.omega_rad_s
    phase0 = -w * plate.t_on_s
    r1, r2 = tank.vertical_ratios(plate.frequency_hz)
    s1 = s2 = (0.0, 0.0)
    if tank.vertical_ratio is None:  # linear wave kinematics: the shear across the hull
        k1 = wave_number(plate.frequency_hz, tank.depth_m)
        # dU_y/dz = k tanh(k eta) U_y and dU_z/dz = k coth(k eta) U_z (U_z = r U_y)
        t1 = math.tanh(k1 * (tank.depth_m - tank.hull_depth_m))
        t2 = math.tanh(2 * k1 * (tank.depth_m - tank.hull_depth_m))
        s1 = (u0 * k1 * t1, r1 * u0 * k1 / t1)
        h2 = tank.harmonic2 * u0
        s2 = (h2 * 2 * k1 * t2, r2 * h2 * 2 * k1 / t2)
    ax = tank.axial_ratio
    comps = [
        FlowComponent(u0, r1 * u0, w, phase0, env, tau_g, tau_p, *s1, axial_ratio=ax),
        FlowComponent(
            tank.harmonic2 * u0,
            tank.harmonic2 * r2 * u0,
            2 * w,
            2 * phase0 + 0.7,
            env,
            tau_g,
            tau_p,
            *s2,
            axial_ratio=ax,
        ),
    ]
    turb = load_turbulence()
    n_t = turb.n_components if n_turbulence is None else n_turbulence
    draws = rng.uniform(size=(n_t, 2))
    f_j = turb.f_low_hz + (turb.f_high_hz - turb.f_low_hz) * draws[:, 0]
    rms = turb.intensity * u0 if turbulence_m_s is None else turbulence_m_s
    wave_accel = u0 * w * math.sqrt((1.0 + (2.0 * tank.harmonic2) ** 2) / 2.0)
    amps = turbulence_amplitudes(f_j, rms, turb.spectrum_exponent, wave_accel, turb.max_force_share)
    for j in range(n_t):
        a = float(amps[j])
        phase = float(2 * math.pi * draws[j, 1])
        comps.append(FlowComponent(a, a, 2 * math.pi * float(f_j[j]), phase, env, tau_g, 0.0))
    return RingFlow(tuple(comps))


def flow_amplitude_m_s(plate: PlateRun, tank: TankGeometry, x_ring_m: float) -> float:
    """Horizontal flow amplitude G A omega (1 + spread x) at a ring [m/s]."""
    return tank.transfer * plate.amplitude_m * plate.omega_rad_s * (1 + tank.spread * x_ring_m)


def plate_kc(plate: PlateRun, tank: TankGeometry, x_ring_m: float, diameter_m: float) -> float:
    """Keulegan-Carpenter number U_m / (f D) of the plate's flow at a ring [-]."""
    return keulegan_carpenter(
        flow_amplitude_m_s(plate, tank, x_ring_m), plate.frequency_hz, diameter_m
    )


def arrival_time_s(plate: PlateRun, tank: TankGeometry, x_ring_m: float) -> float:
    """Time the disturbance front reaches a ring at ``x_ring_m`` [s from log start]."""
    _, cg = wave_speeds(plate.frequency_hz, tank.depth_m)
    return plate.t_on_s + (tank.distance_m + x_ring_m * math.sin(tank.incidence_rad)) / cg


def residual_flow(
    t_start_s: float,
    t_end_s: float,
    amplitude_m_s: float,
    decay_s: float,
    rng: np.random.Generator,
) -> RingFlow:
    """Flow stirred by a manual rotation from ``t_start_s`` to ``t_end_s``, decaying after it.

    Sloshing at random low frequencies (0.3-1 Hz) with amplitude ``amplitude_m_s`` [m/s], built
    up during the rotation and decaying with time constant ``decay_s`` [s] after it.
    """
    env = Envelope(t_start_s, max(0.5 * (t_end_s - t_start_s), 0.1), t_end_s, decay_s)
    draws = rng.uniform(size=(2, 3))
    comps = tuple(
        FlowComponent(
            amplitude_m_s * (0.6 + 0.4 * d[0]),
            0.5 * amplitude_m_s * (0.6 + 0.4 * d[0]),
            2 * math.pi * (0.3 + 0.7 * d[1]),
            2 * math.pi * d[2],
            env,
        )
        for d in draws
    )
    return RingFlow(comps)
