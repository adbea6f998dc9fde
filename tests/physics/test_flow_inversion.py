"""The flow inversion against an independent construction: brute-force potential flow."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.physics.flow_inversion import (
    InertiaInverse,
    complementary_velocity,
    dominant_frequency_hz,
    integrate,
    low_pass,
)
from pipeline.physics.fourier import fit
from pipeline.physics.hydro import MEASURED, SOURCE, HullFlow

R, L, RHO = 0.1, 1.12, 998.0
GAMMA6 = np.pi / 6 + np.arange(6) * np.pi / 3  # the example vehicle's modules
ALPHA = np.pi / 3
FS = 200.0


def potential_model() -> HullFlow:
    """Attached potential flow: C_a = 1, Froude-Krylov, no separation (cd = 0), no lift."""
    return HullFlow(MEASURED, R, L, RHO, 1e-6, 1.0, 1.0, 0.0, 0.0, 1.0, (1.0, 0.0, 0.0), 1.0)


def phi(u: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Velocity potential of uniform flow u = (u_y, u_z) past a held circle of radius R."""
    r2 = y * y + z * z
    return (u[..., 0:1] * y + u[..., 1:2] * z) * (1.0 + R * R / r2)


def surface_pressure(u_of_t, t: np.ndarray, gamma: np.ndarray) -> np.ndarray:  # type: ignore[no-untyped-def]
    """p(gamma) = -rho (d phi/dt + |grad phi|^2 / 2) on r = R, by finite differences of phi
    in space and time (unsteady Bernoulli; the constant dropped), shape (T, G) [Pa]."""
    h, dt = 1e-6, 1e-5
    y, z = R * np.sin(gamma)[None, :], R * np.cos(gamma)[None, :]
    u0 = u_of_t(t)
    dphi_dt = (phi(u_of_t(t + dt), y, z) - phi(u_of_t(t - dt), y, z)) / (2 * dt)
    gy = (phi(u0, y + h, z) - phi(u0, y - h, z)) / (2 * h)
    gz = (phi(u0, y, z + h) - phi(u0, y, z - h)) / (2 * h)
    return -RHO * (dphi_dt + 0.5 * (gy * gy + gz * gz))


def module_readings(u_of_t, t: np.ndarray) -> np.ndarray:  # type: ignore[no-untyped-def]
    """dP_k = p(gamma_k + alpha/2) - p(gamma_k - alpha/2) of the brute-force field."""
    hi = surface_pressure(u_of_t, t, GAMMA6 + ALPHA / 2)
    lo = surface_pressure(u_of_t, t, GAMMA6 - ALPHA / 2)
    return hi - lo


def oscillating(amp: float, freq: float, angle: float, mean: float = 0.0):  # type: ignore[no-untyped-def]
    """U(t) = (mean + amp sin w t) e(angle), e = (sin angle, cos angle) in (y, z)."""
    e = np.array([math.sin(angle), math.cos(angle)])
    w = 2 * math.pi * freq

    def u(t: np.ndarray) -> np.ndarray:
        return (mean + amp * np.sin(w * np.asarray(t)))[:, None] * e

    def du(t: np.ndarray) -> np.ndarray:
        return (amp * w * np.cos(w * np.asarray(t)))[:, None] * e

    return u, du


def invert(dp: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(w, |u|_2, axis psi) of a held hull from readings, by the project's fit."""
    c = fit(dp, GAMMA6, ALPHA, 3).coefficients
    inv = InertiaInverse.of(potential_model())
    m1 = np.stack([c[:, 3], c[:, 0]], -1)
    w = inv.ambient_acceleration(m1, np.zeros_like(m1))
    speed, psi = inv.speed_from_mode2(np.stack([c[:, 1], c[:, 4]], -1))
    return w, speed, psi


def test_brute_force_potential_flow_gives_back_du_dt_and_the_speed() -> None:
    t = np.arange(0.0, 20.0, 1.0 / FS)
    u, du = oscillating(0.08, 0.4, math.radians(25.0))
    w, speed, _ = invert(module_readings(u, t))
    assert np.max(np.abs(w - du(t))) < 1e-4 * np.max(np.abs(du(t)))
    s_true = np.linalg.norm(u(t), axis=1)
    assert np.max(np.abs(speed - s_true)) < 1e-3 * s_true.max()


def test_brute_force_velocity_from_the_integral_and_mode_2() -> None:
    """The filter (F3) on the brute-force field: a current plus an oscillation, both back."""
    t = np.arange(0.0, 120.0, 1.0 / FS)
    u, du = oscillating(0.06, 0.3, math.radians(-40.0), mean=0.1)
    w, speed, psi = invert(module_readings(u, t))
    axis = np.stack([np.sin(psi), np.cos(psi)], -1)
    est = complementary_velocity(integrate(w, t), speed, axis, FS, 0.05)
    inner = (t > 30.0) & (t < 90.0)
    # the current's sign is in neither branch (docs/flow.md): the estimate is u, or u with
    # the current reversed
    e = np.array([math.sin(math.radians(-40.0)), math.cos(math.radians(-40.0))])
    mirrored = u(t) - 2 * 0.1 * e
    err = np.minimum(
        np.linalg.norm(est[inner] - u(t)[inner], axis=1).max(),
        np.linalg.norm(est[inner] - mirrored[inner], axis=1).max(),
    )
    assert err < 0.02 * np.linalg.norm(u(t)[inner], axis=1).max()
    # the integral alone loses the current: the test can fail
    hp = integrate(w, t) - low_pass(integrate(w, t), FS, 0.05)
    assert np.linalg.norm(hp[inner] - u(t)[inner], axis=1).max() > 0.05


@settings(max_examples=40, deadline=None)
@given(angle=st.floats(-math.pi, math.pi), speed=st.floats(0.01, 0.5))
def test_direction_over_all_angles(angle: float, speed: float) -> None:
    """Mode 2 gives the flow's axis (psi mod pi), mode 1 the acceleration's direction."""
    t = np.arange(0.0, 1.0, 1.0 / FS)
    e = np.array([math.sin(angle), math.cos(angle)])

    def u_ramp(tt: np.ndarray) -> np.ndarray:  # speed growing along e: dU/dt = 0.2 speed e
        return (speed * (1.0 + 0.2 * np.asarray(tt)))[:, None] * e

    w, _, psi = invert(module_readings(u_ramp, t))
    d = (psi - angle + math.pi / 2) % math.pi - math.pi / 2  # the axis: modulo pi
    assert np.max(np.abs(d)) < 1e-4
    ang_w = math.atan2(w[50, 0], w[50, 1])
    assert abs((ang_w - angle + math.pi) % (2 * math.pi) - math.pi) < 1e-4


def _model_field(flow: HullFlow, w: np.ndarray, a: np.ndarray, v_rel: np.ndarray) -> np.ndarray:
    return flow.coefficients(v_rel, a - w, w)


def test_the_body_acceleration_is_removed() -> None:
    """A hull accelerating in an accelerating flow: w comes back only with a removed."""
    rng = np.random.default_rng(4)
    for kind, kc in ((MEASURED, 0.8), (MEASURED, 9.0), (SOURCE, 3.0)):
        flow = HullFlow.build(kind, R, L, RHO, kc=kc)
        inv = InertiaInverse.of(flow)
        w = rng.normal(0.0, 0.3, (200, 2))
        a = rng.normal(0.0, 0.3, (200, 2))
        v_rel = rng.normal(0.0, 0.1, (200, 2))
        c = _model_field(flow, w, a, v_rel)
        n = flow.n_modes
        m1 = np.stack([c[:, n], c[:, 0]], -1)
        got = inv.ambient_acceleration(m1, a, v_rel)
        assert np.max(np.abs(got - w)) < 1e-9
        g = got - a  # the relative-flow acceleration
        assert np.max(np.abs(g - (w - a))) < 1e-9
        # leaving the hull's acceleration in is a different, wrong answer
        wrong = inv.ambient_acceleration(m1, np.zeros_like(a), v_rel)
        assert np.sqrt(np.mean((wrong - w) ** 2)) > 0.05 * np.sqrt(np.mean(a**2))


def test_source_inverts_the_source_model_without_the_body_for_g() -> None:
    """``source`` has no Froude-Krylov term: m_1 depends on g = w - a alone."""
    flow = HullFlow.build(SOURCE, R, L, RHO)
    inv = InertiaInverse.of(flow)
    assert np.allclose(inv.l_u, 0.0)
    assert inv.observes_speed


def test_standard_errors_by_monte_carlo() -> None:
    flow = HullFlow.build(MEASURED, R, L, RHO, kc=1.0)
    inv = InertiaInverse.of(flow)
    rng = np.random.default_rng(7)
    se_m1, se_a = np.array([2.0, 1.0]), np.array([0.01, 0.02])
    m1 = rng.normal(0.0, 1.0, (1, 2)) + rng.normal(0.0, 1.0, (20000, 2)) * se_m1
    a = rng.normal(0.0, 1.0, (20000, 2)) * se_a
    w = inv.ambient_acceleration(m1, a)
    var_w, var_g = inv.acceleration_variance(se_m1**2, se_a**2)
    assert np.allclose(np.var(w, axis=0), var_w, rtol=0.05)
    assert np.allclose(np.var(w - a, axis=0), var_g, rtol=0.05)


def test_dominant_frequency_of_the_velocity_not_of_the_acceleration() -> None:
    t = np.arange(0.0, 60.0, 1.0 / FS)
    # a slow large flow and a fast small one whose acceleration is larger
    acc = np.stack([0.3 * np.cos(2 * np.pi * 0.3 * t) + 0.5 * np.cos(2 * np.pi * 3 * t)] * 2, -1)
    assert abs(dominant_frequency_hz(acc, FS, (0.05, 5.0)) - 3.0) < 0.05
    assert abs(dominant_frequency_hz(acc, FS, (0.05, 5.0), integrate_once=True) - 0.3) < 0.05


def test_integrated_white_gain_by_monte_carlo() -> None:
    """(V1): white noise integrated and high-passed has G times its variance."""
    from pipeline.physics.flow_inversion import integrated_white_gain

    fs, fc = 200.0, 0.1
    t = np.arange(0.0, 120.0, 1 / fs)
    e = np.random.default_rng(0).normal(0.0, 1.0, (t.size, 60))
    i = integrate(e, t)
    u = i - low_pass(i, fs, fc)
    mid = slice(int(30 * fs), int(90 * fs))  # away from the filter's start-up
    assert abs(np.var(u[mid]) / integrated_white_gain(fs, fc) - 1.0) < 0.05


def _velocity_errors(
    white_pa: float, scale: float, constant_pa: float, n: int = 60
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Realisations of u's error from m_1 errors of known statistics: white noise
    (``white_pa``), a coherent error scale * m_1 with one scale per realisation (a slope
    error), a constant offset; a held hull in a 0.4 Hz flow. Returns (error (T, n) of u_y,
    var(m_1) white, var(m_1) coherent per sample, f_d)."""
    fs, fc, f = FS, 0.1, 0.4
    t = np.arange(0.0, 120.0, 1 / fs)
    inv = InertiaInverse.of(potential_model())
    u_true = 0.08 * np.sin(2 * np.pi * f * t)
    g_true = 0.08 * 2 * np.pi * f * np.cos(2 * np.pi * f * t)
    m1_y = float(np.linalg.inv(inv.m)[0, 0]) * g_true  # held hull: m_1 = (L_u - L_v) g
    rng = np.random.default_rng(1)
    err = np.empty((t.size, n))
    for k in range(n):
        m1 = m1_y * (1 + rng.normal(0.0, scale)) + rng.normal(0.0, white_pa, t.size)
        m1 = m1 + rng.normal(0.0, constant_pa)
        m = np.stack([m1, np.zeros_like(m1)], -1)
        g = inv.ambient_acceleration(m, np.zeros_like(m))[:, 0]
        g = g - g.mean()  # (F4)
        i = integrate(g, t)
        err[:, k] = i - low_pass(i, fs, fc) - u_true
    return err, np.full(t.size, white_pa**2), (scale * m1_y) ** 2, f


def test_velocity_variance_on_errors_of_known_statistics() -> None:
    """(V1)-(V4) against the errors' own spread: white, coherent and constant errors of m_1
    through the integral and the high-pass. The stated variance is the realisations' mean
    square error within 15 %, where treating every error as coherent (the old se(g) /
    omega_d) states the white part 8 times too large, and the constant part adds nothing."""
    from pipeline.physics.flow_inversion import velocity_variance

    inv = InertiaInverse.of(potential_model())
    mid = slice(int(30 * FS), int(90 * FS))
    for white, scale in ((2.0, 0.0), (0.0, 0.03), (2.0, 0.03)):
        err, vw, vc, f = _velocity_errors(white, scale, constant_pa=3.0)
        t = np.arange(err.shape[0]) / FS
        u = np.stack([0.08 * np.sin(2 * np.pi * f * t), np.zeros_like(t)], -1)
        z = np.zeros_like(vw)
        var = velocity_variance(
            inv, np.stack([vw, z], -1), np.stack([vc, z], -1), np.zeros((t.size, 2)),
            FS, 0.1, f, u,
        )[:, 0]  # fmt: skip
        stated = float(np.mean(var[mid]))
        actual = float(np.mean(err[mid] ** 2))
        assert abs(stated / actual - 1.0) < 0.15, (white, scale, stated, actual)
        # and at each phase: where the coherent error of g passes zero, its integral peaks
        crest = np.zeros(t.size, bool)
        crest[mid] = np.abs(np.cos(2 * np.pi * f * t[mid])) < 0.3
        ratio = float(np.mean(var[crest])) / float(np.mean(err[crest] ** 2))
        assert 0.5 < ratio < 1.5, (white, scale, ratio)
    _, var_g = inv.acceleration_variance(np.array([[4.0, 0.0]]), np.zeros((1, 2)))
    old = float(var_g[0, 0]) / (2 * np.pi * 0.4) ** 2
    err, *_ = _velocity_errors(2.0, 0.0, constant_pa=0.0)
    assert old > 8 * float(np.mean(err[mid] ** 2))


def test_transition_variance_is_what_the_high_pass_misses() -> None:
    """(V5): a 0.15 Hz component loses (1 - HP) of itself; the term, from the estimate alone,
    is that loss's mean square within 5 %."""
    from pipeline.physics.flow_inversion import transition_variance

    fs, fc = FS, 0.1
    t = np.arange(0.0, 200.0, 1 / fs)
    u = 0.01 * np.sin(2 * np.pi * 0.15 * t) + 0.05 * np.sin(2 * np.pi * 0.5 * t)
    est = u - low_pass(u, fs, fc)
    mid = slice(int(50 * fs), int(150 * fs))
    actual = float(np.mean((est - u)[mid] ** 2))
    stated = float(transition_variance(np.stack([est, est], -1), fs, fc)[0])
    assert abs(stated / actual - 1.0) < 0.05, (stated, actual)


def test_high_pass_takes_a_line_out_of_a_short_record() -> None:
    """(F3) A constant error of g is a line in its integral: the velocity's high-pass takes it
    out at the record's ends too. On a 21.5 s record (the clean campaign's short trials) of a
    70 mm/s sine with a 4 mm/s^2 slope, over the part more than 4.8 s from either end, the
    filter started from the end samples (x - LP[x]) is 0.7-2.0 mm/s rms off; high_pass 0.1-0.6
    mm/s (what is left is the record's own mean and slope, V6), two thirds of that or less,
    and a line alone comes out as zero."""
    from pipeline.physics.flow_inversion import high_pass

    fs, fc = FS, 0.1
    t = np.arange(0.0, 21.5, 1 / fs)
    mid = (t > 4.8) & (t < t[-1] - 4.8)
    for f, phase in ((0.6, 0.4), (0.6, 1.9), (0.3, 2.5)):
        u = 0.07 * np.sin(2 * np.pi * f * t + phase)
        x = np.stack([u + 0.004 * t + 0.3, -0.003 * t], -1)
        old = x - low_pass(x, fs, fc)
        new = high_pass(x, fs, fc)
        rms_old = float(np.sqrt(np.mean((old[mid, 0] - u[mid]) ** 2)))
        rms_new = float(np.sqrt(np.mean((new[mid, 0] - u[mid]) ** 2)))
        assert rms_new < 0.7 * rms_old and rms_old > 6e-4, (f, phase, rms_new, rms_old)
        assert float(np.max(np.abs(new[:, 1]))) < 1e-12


def test_record_variance_against_monte_carlo() -> None:
    """(V6) The high-pass of a finite record takes out the record's own mean and slope: over
    random phases and frequencies of a 0.3 or 0.6 Hz flow with a 12 % second harmonic, the
    term (the same defect on the estimate itself) states 50-80 % of the realised mean-square
    defect (a lower bound: the estimate has already lost part of what makes it), and V5, the
    steady band's loss, a tenth of it (9 % at 0.3 Hz)."""
    from pipeline.physics.flow_inversion import high_pass, record_variance, transition_variance

    fs, fc = FS, 0.1
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 21.5, 1 / fs)
    mid = (t > 4.8) & (t < t[-1] - 4.8)
    for f0 in (0.3, 0.6):
        actual, stated, band = [], [], []
        for _ in range(100):
            f = f0 * rng.uniform(0.9, 1.1)
            u = 0.07 * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
            u = u + 0.0084 * np.sin(4 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
            x = np.stack([u, np.zeros_like(u)], -1)
            est = high_pass(x, fs, fc)
            actual.append(float(np.mean((est - x)[mid, 0] ** 2)))
            stated.append(float(record_variance(est, fs, fc, mid)[0]))
            band.append(float(transition_variance(np.where(mid[:, None], est, 0), fs, fc)[0]))
        ratio = float(np.mean(stated) / np.mean(actual))
        assert 0.5 < ratio < 0.8, (f0, ratio)
        assert float(np.mean(band)) < 0.15 * float(np.mean(actual)), f0


def _passes(flow: HullFlow, amp: float, freq: float, n_passes: int = 5) -> list[float]:
    """The stage's passes (F1, F3) on the model's own field of a held hull in U = amp sin wt
    (heave): the RMS change of w from pass to pass."""
    t = np.arange(0.0, 60.0, 1 / FS)
    w_ = 2 * np.pi * freq
    u = np.stack([0 * t, amp * np.sin(w_ * t)], -1)
    du = np.stack([0 * t, amp * w_ * np.cos(w_ * t)], -1)
    c = _model_field(flow, du, np.zeros_like(du), -u)
    n = flow.n_modes
    m1 = np.stack([c[:, n], c[:, 0]], -1)
    inv = InertiaInverse.of(flow)
    w = inv.ambient_acceleration(m1, np.zeros_like(m1))
    changes = []
    for _ in range(n_passes):
        i = integrate(w, t)
        est = i - low_pass(i, FS, 0.1)
        w_next = inv.ambient_acceleration(m1, np.zeros_like(m1), -est)
        changes.append(float(np.sqrt(np.mean((w_next - w) ** 2))))
        w = w_next
    return changes


def test_iteration_gain_says_when_the_passes_converge() -> None:
    """Item 4 of issue 28: the source model's passes do not converge because their loop gain
    is above 1 (each pass multiplies the velocity's error), and the measured model's do
    because it is far below; the gain predicts both on the models' own fields."""
    from pipeline.physics.flow_inversion import iteration_gain

    cases = ((MEASURED, 0.08, 0.3), (SOURCE, 0.02, 0.6), (SOURCE, 0.1, 0.6), (SOURCE, 0.3, 0.3))
    for name, amp, freq in cases:
        flow = HullFlow.build(name, R, L, RHO, kc=None)
        gain = iteration_gain(InertiaInverse.of(flow), amp, freq)
        with np.errstate(all="ignore"):
            changes = _passes(flow, amp, freq)
        if gain < 0.5:
            assert changes[-1] < 0.05 * changes[0], (name, amp, gain, changes)
        else:
            assert gain > 1 and not changes[-1] < changes[0], (name, amp, gain, changes)


def _roll_map(phi: np.ndarray) -> np.ndarray:
    """A (T, 2, 2) of a hull rolled by ``phi``: body (y, z) = R^T (world y, z)."""
    c, s = np.cos(phi), np.sin(phi)
    return np.stack([np.stack([c, s], -1), np.stack([-s, c], -1)], -2)


def test_plane_integral_of_a_constant_attitude_is_the_body_one() -> None:
    """(V7) With the attitude constant, carrying g's errors into the plane and back changes
    nothing: the body variances of V1 and V3 as the body-axis integral states them."""
    from pipeline.physics.flow_inversion import velocity_variance

    inv = InertiaInverse.of(potential_model())
    n = 4000
    white = np.stack([np.full(n, 4.0), np.full(n, 1.0)], -1)
    rest = np.stack([np.full(n, 9.0), np.full(n, 0.25)], -1)
    z = np.zeros((n, 2))
    body = velocity_variance(inv, white, rest, z, FS, 0.1, 0.5, z)
    plane = velocity_variance(inv, white, rest, z, FS, 0.1, 0.5, z, _roll_map(np.full(n, 0.4)))
    np.testing.assert_allclose(plane, body, rtol=1e-9)


def _rolling_heave(phase: float | None, rng: np.random.Generator) -> tuple[float, float, float]:
    """(stated with the plane, stated in body axes, realised) mean-square body-heave velocity
    error of a coherent sway error of g (3 Pa rms of b_1) integrated in the world plane of a
    hull rolling 0.3 rad rms at the flow's 0.6 Hz. ``phase``: the error's phase against the
    roll's rate (0: the clock offset's, d/dt of the static head's mode 1, proportional to the
    roll's rate); None: random phases."""
    from pipeline.physics.flow_inversion import velocity_variance

    inv = InertiaInverse.of(potential_model())
    f, fc = 0.6, 0.1
    t = np.arange(0.0, 60.0, 1 / FS)
    om = 2 * np.pi * f
    a = _roll_map(0.3 * np.sqrt(2) * np.sin(om * t))
    sigma_pa = 3.0
    gain = float(np.abs(inv.m[0, 0]))
    mid = slice(int(15 * FS), int(45 * FS))
    err2 = []
    for _ in range(1 if phase is not None else 40):
        theta = rng.uniform(0, 2 * np.pi) if phase is None else phase
        e_b = np.stack([np.sqrt(2) * sigma_pa * gain * np.cos(om * t + theta), 0 * t], -1)
        e_w = np.einsum("tji,tj->ti", a, e_b)  # A^-1 = A^T for a rotation
        big = integrate(e_w, t)
        big = big - low_pass(big, FS, fc)
        err2.append(np.einsum("tij,tj->ti", a, big)[mid, 1] ** 2)
    z = np.zeros((t.size, 2))
    rest = np.stack([np.full(t.size, sigma_pa**2), np.zeros(t.size)], -1)
    stated = float(np.mean(velocity_variance(inv, z, rest, z, FS, fc, f, z, a)[mid, 1]))
    body = float(np.mean(velocity_variance(inv, z, rest, z, FS, fc, f, z)[mid, 1]))
    return stated, body, float(np.mean(err2))


def test_a_rolling_hull_shows_the_sway_error_in_heave() -> None:
    """(V7) A sway error of g integrated in the world plane while the hull rolls comes back
    partly in body heave, which the body-axis integral states as nothing. The plane term is an
    upper bound: in phase with the roll's rate (the clock offset's error, passive-2's -1 mm/s
    heave bias) it states 1.7 times the realised mean square (1.3 in standard error), at
    random phases 2.7 times, in quadrature 17 times (the plane's heave integral of a product
    of two flow-frequency signals sits at 0 and 2 omega, not at omega as V3 takes it)."""
    rng = np.random.default_rng(11)
    stated, body, actual = _rolling_heave(0.0, rng)
    assert body == 0.0 and actual > 0.0
    assert 1.0 < stated / actual < 2.0, (stated, actual)
    stated, _, actual = _rolling_heave(None, rng)
    assert 1.0 < stated / actual < 3.5, (stated, actual)


def test_low_pass_impulse_response_is_the_inverse_transform_of_its_gain() -> None:
    """(V8) h of the zero-phase low-pass, run on an impulse, against an independent
    construction: the inverse Fourier transform of |H|^2 = 1 / (1 + (f / f_c)^8), summed on a
    fine frequency grid, h(tau) = 2 int_0^inf cos(2 pi f tau) |H(f)|^2 df."""
    from pipeline.physics.flow_inversion import low_pass_impulse_response

    fs, fc = 50.0, 0.1
    h = low_pass_impulse_response(fs, fc)
    k = h.size // 2
    f = np.linspace(0.0, 2.0, 400_001)
    gain = 1.0 / (1.0 + (f / fc) ** 8)
    for tau in (0.0, 1.0, 3.0, 4.8, 7.0, 12.0):
        want = 2.0 * np.trapezoid(np.cos(2 * np.pi * f * tau) * gain, f)
        got = h[k + int(round(tau * fs))]
        assert abs(got - want) < 2e-3 * h[k], (tau, got, want)
    assert abs(np.sum(h) / fs - 1.0) < 5e-3  # unit area, up to the tail beyond the support


def test_start_variance_against_monte_carlo_of_switched_on_sines() -> None:
    """(V8) A sine switched on abruptly at a random phase and instant, through the velocity's
    high-pass: 1-5 s after the start the term, from the estimate alone, states the realised
    mean-square transient within 0.9-1.4 (the root mean square within 0.95-1.2) at 0.3 and
    0.6 Hz; for a start spread over 1.5 s it states more (an upper bound: the smaller
    displacement step of a gradual start is not resolved within a period)."""
    from pipeline.physics.flow_inversion import high_pass, start_variance

    fs, fc = 50.0, 0.1
    rng = np.random.default_rng(11)
    t = np.arange(0.0, 21.5, 1 / fs)
    for f0, ramp_s in ((0.3, 0.0), (0.6, 0.0), (0.3, 1.5), (0.6, 1.5)):
        actual, stated = [], []
        for _ in range(120):
            f = f0 * rng.uniform(0.9, 1.1)
            t0 = rng.uniform(5.0, 8.0)
            env = np.clip((t - t0) / ramp_s, 0, 1) if ramp_s else (t >= t0) * 1.0
            u = 0.07 * env * np.sin(2 * np.pi * f * (t - t0) + rng.uniform(0, 2 * np.pi))
            x = np.stack([u, np.zeros_like(u)], -1)
            est = high_pass(x, fs, fc)
            after = (t - t0 >= 1.0) & (t - t0 <= 5.0)
            actual.append(float(np.mean((est - x)[after, 0] ** 2)))
            stated.append(float(np.mean(start_variance(est, fs, fc, f, t > 3.0)[after, 0])))
        ratio = float(np.mean(stated) / np.mean(actual))
        if ramp_s == 0.0:
            assert 0.9 < ratio < 1.4, (f0, ratio)
        else:
            assert ratio > 1.2, (f0, ratio)


def test_start_variance_of_a_record_that_starts_quiet_and_ends_at_rest_is_small() -> None:
    """(V8) A flow that is the same everywhere but near a record's ends: the start's term
    where the record starts in the flow is at its first sample (the high-pass's zero padding),
    and a record that ends at rest leaves no end term."""
    from pipeline.physics.flow_inversion import start_variance

    fs, fc = 50.0, 0.1
    t = np.arange(0.0, 40.0, 1 / fs)
    u = 0.07 * np.sin(2 * np.pi * 0.3 * t) * (t < 30.0)
    x = np.stack([u, 0.5 * u], -1)
    v = start_variance(x, fs, fc, 0.3, t >= 0)
    amp2 = 0.07**2 / (2 * (2 * np.pi * 0.3) ** 2)
    assert abs(v[0, 0] / (amp2 * 0.2052**2) - 1.0) < 0.05
    assert abs(v[0, 1] / v[0, 0] - 0.25) < 1e-9
    assert float(np.max(v[t > 37.0])) < 1e-12
    assert np.isnan(start_variance(x, fs, fc, math.nan, t >= 0)).all()
