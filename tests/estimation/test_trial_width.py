"""The trial-data width source (pipeline.estimation.trial_width, docs/dynamic-forces.md W7), and
the widths ``dynamic`` applies with it (pipeline.estimation.dynamic.ring_widths)."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.config import Ring
from pipeline.estimation.dynamic import Corrections, RingData, ring_widths
from pipeline.estimation.hysteresis_fit import SampleWidthFit
from pipeline.estimation.trial_width import (
    TrialWidths,
    combine,
    projection_design,
    trial_widths,
)
from pipeline.physics import hysteresis as hy
from pipeline.physics.fourier import design_matrix

FloatArray = npt.NDArray[np.float64]

K = 8
ALPHA = np.pi / 6
FS_HZ = 200.0
SLOPE = 2.0  # counts/Pa
NOISE_PA = 1.0
SMOOTH = 20  # 0.1 s at 200 Hz, as the dynamic stage smooths the compensation


def _trial(seed: int) -> dict[str, FloatArray]:
    """A 40 s trial of one 8-module ring at uneven azimuths: a roll (static dP, mode 1) and a
    disturbance of modes 1-3 whose amplitudes wax and wane (every module reverses many
    times), read through play of 5-12 Pa, 1 Pa of noise and 1-count quantisation."""
    rng = np.random.default_rng(seed)
    gamma = np.sort(rng.uniform(0.0, 2 * np.pi, K))
    t = np.arange(int(40 * FS_HZ)) / FS_HZ
    a = design_matrix(gamma, ALPHA, 3)  # columns a_1..a_3, b_1..b_3
    amp_f = [(150, 0.7), (120, 0.9), (5, 1.3), (30, 1.1), (10, 1.7), (3, 2.1)]
    coef = np.stack(
        [
            amp
            * np.sin(2 * np.pi * f * t + rng.uniform(0, 6))
            * (1 + 0.3 * np.sin(0.1 * np.pi * t))
            for amp, f in amp_f
        ],
        axis=1,
    )
    dyn = coef @ a.T
    static = 300.0 * np.outer(np.sin(0.2 * np.sin(2 * np.pi * 0.3 * t)), a[:, 3])
    x = static + dyn
    width = rng.uniform(5.0, 12.0, K)
    offset = rng.uniform(1000.0, 3000.0, K)
    reading = hy.reading(x, width, hy.PLAY_WEIGHT) + rng.normal(0.0, NOISE_PA, x.shape)
    counts = np.round(offset + SLOPE * reading)
    return {
        "t_ns": (t * 1e9),
        "gamma": gamma,
        "x": x,
        "static": static,
        "width": width,
        "offset": offset,
        "counts": counts,
    }


def _fit(tr: dict[str, FloatArray], use_trial: bool) -> TrialWidths:
    """The widths the dynamic stage applies when the calibration left every width not
    identified with a 15 Pa bound; ``use_trial`` False: the calibration's alone."""
    prior, se, bound = np.zeros(K), np.full(K, np.nan), np.full(K, 15.0)
    if not use_trial:
        return TrialWidths(prior, se, bound, np.full(K, np.nan), se, ("none",) * K)
    return trial_widths(
        tr["t_ns"].astype(np.int64),
        tr["counts"],
        tr["static"],
        tr["gamma"],
        ALPHA,
        False,
        np.full(K, SLOPE),
        prior,
        se,
        bound,
        SMOOTH,
    )


def _dynamic_error_pa(tr: dict[str, FloatArray], width: FloatArray) -> float:
    """RMS error [Pa] of the compensated pressure against the applied one (each module's
    constant offset removed, as the quiet window removes it)."""
    m = (tr["counts"] - tr["offset"]) / SLOPE
    comp = hy.compensate(m, width, hy.PLAY_WEIGHT, SMOOTH)
    e = comp - tr["x"]
    e -= e.mean(axis=0)
    return float(np.sqrt(np.mean(e * e)))


WITHOUT = pytest.mark.xfail(
    strict=True, reason="without the trial-data source every width stays 0 (not identified)"
)


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("use_trial", [True, pytest.param(False, marks=WITHOUT)])
def test_the_trials_reversals_identify_a_width_the_calibration_left_open(
    use_trial: bool, seed: int
) -> None:
    """Removing the trial-data width source makes this fail (issue 23's acceptance): with it,
    every width is within 2 SE of the truth and the dynamic-pressure error at least halves
    (measured: |z| <= 1.4; 3.7-4.5 Pa rms -> 1.05-1.10 Pa, the true widths' 1.04 Pa)."""
    tr = _trial(seed)
    fit = _fit(tr, use_trial)
    z = np.abs(fit.width_pa - tr["width"]) / fit.width_se_pa
    assert np.all(z <= 2.0), z
    assert fit.source == ("trial",) * K
    before = _dynamic_error_pa(tr, np.zeros(K))
    after = _dynamic_error_pa(tr, fit.width_pa)
    assert after < 0.5 * before, (before, after)


def test_the_trial_fit_is_cheap_and_leaves_its_inputs() -> None:
    tr = _trial(2)
    counts = tr["counts"].copy()
    fit = _fit(tr, True)
    np.testing.assert_array_equal(tr["counts"], counts)
    assert fit.width_pa.shape == (K,)


def _sample_fit(w: float, se: float, kept: float | None = None) -> SampleWidthFit:
    return SampleWidthFit(np.array([w if kept is None else kept]), np.array([se]), np.array([w]))


@settings(max_examples=50, deadline=None)
@given(st.floats(1.0, 50.0), st.floats(0.1, 5.0), st.floats(-1.4, 1.4), st.floats(0.1, 5.0))
def test_the_combination_is_the_product_of_the_two_likelihoods(
    w_c: float, se_c: float, dz: float, se_t: float
) -> None:
    """(W7) against brute force: mean and SD of the product of the two normal likelihoods,
    integrated numerically on a fine grid (where the two agree: scale factor 1)."""
    w_t = w_c + dz * min(se_c, se_t) / 2.0
    out = combine(np.array([w_c]), np.array([se_c]), np.array([np.nan]), _sample_fit(w_t, se_t))
    lo, hi = min(w_c, w_t) - 10 * max(se_c, se_t), max(w_c, w_t) + 10 * max(se_c, se_t)
    g = np.linspace(lo, hi, 200001)
    dens = np.exp(-0.5 * ((g - w_c) / se_c) ** 2 - 0.5 * ((g - w_t) / se_t) ** 2)
    mean = float(np.trapezoid(g * dens, g) / np.trapezoid(dens, g))
    sd = float(np.sqrt(np.trapezoid((g - mean) ** 2 * dens, g) / np.trapezoid(dens, g)))
    assert out.source == ("combined",)
    assert out.width_pa[0] == pytest.approx(max(mean, 0.0), abs=1e-6 * hi)
    assert out.width_se_pa[0] == pytest.approx(sd, rel=1e-5)


def test_two_widths_that_disagree_keep_their_mean_with_the_scale_factor() -> None:
    """Calibration 10 +- 1 Pa, trial 16 +- 1 Pa: mean 13 Pa, SE (1/2)^1/2 x chi (chi = 6 /
    2^1/2), i.e. 3 Pa: the spread of the two about their mean."""
    out = combine(np.array([10.0]), np.array([1.0]), np.array([np.nan]), _sample_fit(16.0, 1.0))
    assert out.source == ("combined",)
    assert out.width_pa[0] == pytest.approx(13.0)
    assert out.width_se_pa[0] == pytest.approx(3.0)


def test_a_trial_never_overturns_a_bound() -> None:
    # not identified at calibration, bound 15 Pa: a trial width 3 SE above it is not used
    out = combine(np.array([0.0]), np.array([np.nan]), np.array([15.0]), _sample_fit(21.0, 2.0))
    assert out.source == ("none",) and out.width_pa[0] == 0.0 and out.bound_pa[0] <= 15.0
    # ... one within it is
    out = combine(np.array([0.0]), np.array([np.nan]), np.array([15.0]), _sample_fit(16.0, 2.0))
    assert out.source == ("trial",) and out.width_pa[0] == 16.0


def test_a_width_neither_source_resolves_stays_not_identified_with_the_tighter_bound() -> None:
    out = combine(
        np.array([0.0]), np.array([np.nan]), np.array([15.0]), _sample_fit(1.0, 1.0, kept=0.0)
    )
    assert out.source == ("none",) and out.width_pa[0] == 0.0
    assert out.bound_pa[0] == pytest.approx(5.0 + 2.0 * 1.0)  # one grid step + 2 SE < 15


def test_the_projection_leaves_two_directions() -> None:
    g = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    assert projection_design(g, ALPHA, False).shape == (8, 6)  # modes 1-3
    assert projection_design(g[:5], ALPHA, False).shape == (5, 2)  # mode 1 only
    assert projection_design(g[:6], ALPHA, False).shape == (6, 4)  # modes 1-2


# the widths dynamic applies per trial (pipeline.estimation.dynamic.ring_widths)


def _ring_data(tr: dict[str, Any]) -> RingData:
    ring = Ring("r", 0.1, ALPHA, tuple(float(g) for g in tr["gamma"]), "/r")
    n = tr["t_ns"].size
    g = np.tile([0.0, 0.0, 1.0], (n, 1))
    z = np.zeros(n)
    return RingData(
        ring, tr["t_ns"].astype(np.int64), tr["counts"], g, np.ones(n, bool), z, z, None
    )


def _widths(tr: dict[str, Any], on: bool, failed: int | None = None) -> tuple[Any, list[Any]]:
    rd = _ring_data(tr)
    bounds = {("r", k + 1): 15.0 for k in range(K)}
    corr = Corrections(width_bound_pa=bounds, trial_widths=on)
    slope = np.full(K, SLOPE)
    counts = tr["counts"].copy()
    if failed is not None:
        slope[failed] = np.nan
        counts[:, failed] = np.nan
    records: list[Any] = []
    return ring_widths(rd, tr["static"], slope, counts, corr, SMOOTH, records), records


def test_the_switch_chooses_the_source_and_the_records_say_which() -> None:
    tr = _trial(2)
    off, rec_off = _widths(tr, False)
    assert np.all(off == 0) and {r["source"] for r in rec_off} == {"none"}
    assert all(r["bound_pa"] == 15.0 and r["trial_width_pa"] is None for r in rec_off)
    on, rec_on = _widths(tr, True)
    se = np.array([r["width_se_pa"] for r in rec_on])
    assert np.all(np.abs(on - tr["width"]) <= 2 * se)
    assert {r["source"] for r in rec_on} == {"trial"} and len(rec_on) == K


def test_a_module_without_a_slope_is_left_out_of_the_refit() -> None:
    tr = _trial(2)
    w, rec = _widths(tr, True, failed=3)
    assert w[3] == 0 and rec[3]["source"] == "none" and rec[3]["trial_width_pa"] is None
    assert sum(r["source"] == "trial" for r in rec) >= K - 2
