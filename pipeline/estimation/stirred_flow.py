"""The ring-mean pressure of a calibration's stirred flow, from the ring's own mode 2 (L6).

docs/calibration.md "Clock offset and hysteresis". An absolute (one-port) module reads the
ring mean a_0 of the dynamic field as well as its around-the-ring part. In a calibration the
dynamic field is the flow that the manual rotations stir (no plate runs), and it comes and
goes with the rotations: its a_0 reads as a lag of the ring-mean part of the static reading
(the depth and pitch head rho g (x_r g_x - p . up), (H1) of
:mod:`pipeline.physics.hydrostatics`), so both absolute calibrations of the example campaign
came out 3-5 ms early. Taking the ring mean out altogether, as a trial's check does ((L4) of
:mod:`pipeline.estimation.latency`), also removes that head, which is what fixes the lag best.

The hull-flow model (:mod:`pipeline.physics.hydro`, its steady setting: no oscillatory
disturbance to take a Keulegan-Carpenter number from) gives both parts of the flow's field from
one dynamic pressure q = (rho / 2) |W|^2 of the flow W relative to the hull: the ring mean
a_0 = q c_0 (:func:`pipeline.physics.hydro.mean_dynamic_pressure`) and the mode 2 of the
separated-flow Cp, |C_2| = |a_2 + i b_2| = q (1 - f) e c_2 (f the skin-friction share, e the
end-effect factor of C_d, c_n the Cp's cosine modes), whatever the flow's direction psi
(C_2 = |C_2| e^(2 i psi)). So

    a_0,flow(t) = r |C_2(t)|,    r = a_0(W) / |C_2(W)|  (any W; -2.03 for the example hull)  (L6)

with r taken from the model at unit W (:func:`mean_to_mode2_ratio`), not refitted: the flow
comes with the rotations, so a fitted coefficient would trade against the lag. The static
reading has modes 0 and 1 only (H1), and so has a lag's error in it, so the mode 2 of the
ring's residual is the flow's at any lag. C_2(t) is the per-sample least-squares fit of modes
0-2 to the residual (:func:`stirred_mean_pa`), which five modules determine, and on evenly spaced
modules the Cp's mode K - 2 folds into mode 2 (K modules): with eight, mode 6 (0.05 of mode
2); with six, mode 4 (0.17); with five the fit is exact and mode 3 (0.62 of mode 2) folds in,
so |C_2| is off by up to +-62 % with the flow's direction. On a simulated stirred field
(tests/estimation/test_stirred_flow.py) the estimate misses 0.13 of a_0's variation on eight
modules, 0.30 on six and 0.88 on five, about as much as leaving a_0 in: a ring needs
:data:`MIN_MODULES` (six), and a ring of fewer is searched as before. The residual's mean is
zero for every module (its linear fit takes the mean out), so C_2 is the flow's less its mean
over the log: small where the rotations turn the flow's direction in the ring (0.35-0.8 Pa
against 6-9 Pa rms in the example campaign's calibrations, seeds 0-1). Measured on the example
campaign's six-module rings from the truth's noise-free field: (L6) leaves 2.0-2.5 Pa rms of
the flow's 14-19 Pa rms a_0.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from pipeline.config import Ring, Vehicle
from pipeline.physics.fourier import design_matrix
from pipeline.physics.hydro import MEASURED, HullFlow, mean_dynamic_pressure
from pipeline.physics.hysteresis import smoothed

FloatArray = npt.NDArray[np.float64]

#: modules a ring needs for (L6): five fit modes 0-2 of an absolute ring exactly, and the Cp's
#: mode 3 folds into their mode 2 (module docstring); six leave one residual direction and
#: fold mode 4 in (0.17 of mode 2)
MIN_MODULES = 6
#: the smoothing window of a_2 and b_2 [s]: the stirred flow sloshes at 0.3-1 Hz
#: (pipeline/sim/wavegen.py ``residual_flow``; tank seiche modes, tank_imperfections.toml), so
#: C_2 ~ W^2 varies at up to 2 Hz, which a quadratic over 0.1 s keeps, and the noise of a
#: 200 Hz sample's C_2 (1.6 Pa per component on six modules of 2.8 Pa) drops about threefold
SMOOTH_S = 0.1


def mean_to_mode2_ratio(ring: Ring, vehicle: Vehicle) -> float:
    """r of (L6): the steady hull-flow model's ring mean over its mode-2 magnitude [-] for
    the ring's radius, the hull's length and the fluid's density (the ``measured`` setting:
    the only one with a separated-flow Cp whose mean the modules read)."""
    flow = HullFlow.build(
        MEASURED, ring.radius_m, vehicle.length_m, vehicle.fluid_density_kg_m3, kc=None
    )
    unit = np.array([0.0, 1.0])  # W along body z: psi = 0
    zero = np.zeros(2)
    coef = flow.coefficients(unit, zero, zero)
    n = flow.n_modes
    mode2 = math.hypot(float(coef[1]), float(coef[n + 1]))
    return float(mean_dynamic_pressure(unit, vehicle.fluid_density_kg_m3)) / mode2


def stirred_mean_pa(
    ring: Ring, vehicle: Vehicle, residual_pa: npt.ArrayLike, smooth: int = 0
) -> FloatArray | None:
    """a_0,flow (L6) of every sample [Pa], shape (T,), from the ring's residual after its
    static reading, (T, K) [Pa], each module's mean out (a module's offset left in would add
    a constant to C_2, which does not add a constant to |C_2|).

    A sample is fitted with the modules it has (NaN where fewer than :data:`MIN_MODULES`
    remain, or they leave mode 2 unresolved). ``smooth``: a_2 and b_2 are smoothed over this
    many samples (Savitzky-Golay, quadratic; < 5: not; :data:`SMOOTH_S`). The noise adds to
    |C_2|^2 its variance v = g (var a_2 + var b_2) (g the smoothing's noise gain, the
    variances of one sample's fit from the first differences of a_2 and b_2, half their mean
    square: the flow moves them by well under the noise from one 200 Hz sample to the next,
    and modes 0-1, whatever their size, do not enter them), so |C_2| is taken as the signed
    root of the excess power, sgn(z) sqrt(|z|) with z = |C_2 hat|^2 - v. Where the flow is
    still, |C_2 hat| alone would
    read the noise as a ring mean of r sqrt(pi v / 4) (0.89 r sqrt(v)) and the root of
    max(z, 0) as one of 0.33 r sqrt(v), a common zero shift that the holds' offsets take up
    (1.4 and 0.7 counts on the clean absolute campaign, seeds 0-1); the signed root leaves
    -0.14 r sqrt(v) (z = v (E - 1), E exponential). None: not an absolute ring, or fewer than
    :data:`MIN_MODULES` modules.
    """
    if not ring.absolute or ring.n_modules < MIN_MODULES:
        return None
    e = np.asarray(residual_pa, dtype=np.float64)
    design = design_matrix(ring.gamma, ring.port_separation_rad, 2, True)  # a1 a2 b1 b2 a0
    c2 = np.full((e.shape[0], 2), np.nan)
    finite = np.isfinite(e)
    patterns, which = np.unique(finite, axis=0, return_inverse=True)
    ratio = mean_to_mode2_ratio(ring, vehicle)
    for p, have in enumerate(patterns):
        if int(have.sum()) < MIN_MODULES:
            continue
        a = design[have]
        if np.linalg.matrix_rank(a) < a.shape[1]:
            continue
        rows = np.flatnonzero(which.reshape(-1) == p)
        pinv = np.linalg.pinv(a)
        c2[rows] = (pinv[[1, 3]] @ e[np.ix_(rows, np.flatnonzero(have))].T).T
    with np.errstate(invalid="ignore"):
        step = np.diff(c2, axis=0) ** 2
        noise_var = float(np.nansum(0.5 * np.nanmean(step, axis=0))) if step.size else 0.0
    c2 = smoothed(c2, smooth)
    power = c2[:, 0] ** 2 + c2[:, 1] ** 2 - smoothing_gain(smooth) * noise_var
    return np.asarray(ratio * np.sign(power) * np.sqrt(np.abs(power)), dtype=np.float64)


def smoothing_gain(n: int) -> float:
    """The noise gain sum_j h_j^2 of :func:`pipeline.physics.hysteresis.smoothed` over ``n``
    samples, away from the ends (1 where it does not smooth): white noise's variance times
    it is the smoothed noise's."""
    half = 2 * n + 1
    impulse = np.zeros((half, 1))
    impulse[n] = 1.0
    h = smoothed(impulse, n)[:, 0]
    width = (n if n % 2 else n + 1) // 2
    return float(np.sum(h[n - width : n + width + 1] ** 2))


def smooth_samples(t_ns: npt.ArrayLike) -> int:
    """The samples of :data:`SMOOTH_S` at the median step of the stamps ``t_ns`` [ns]."""
    dt = float(np.median(np.diff(np.asarray(t_ns, dtype=np.float64)))) if np.size(t_ns) > 1 else 0
    return int(round(SMOOTH_S * 1e9 / dt)) if dt > 0 else 0
