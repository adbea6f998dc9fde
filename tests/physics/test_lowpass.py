"""Zero-phase low-pass: against the Butterworth response written out, stretches, NaN."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.physics import lowpass as lp

FS = 200.0
T_NS = np.round(np.arange(4000) * 1e9 / FS).astype(np.int64)  # 20 s at 200 Hz
T_S = T_NS * 1e-9
INNER = slice(600, 3400)  # away from the ends' transients


def _response(f_hz: float, fc_hz: float) -> float:
    """Forward-backward Butterworth: |H|^2 = 1 / (1 + (f/fc)^(2n)), written out."""
    return 1.0 / (1.0 + (f_hz / fc_hz) ** (2 * lp.ORDER))


@pytest.mark.parametrize("f_hz", [0.6, 3.0, 10.0, 20.0, 40.0])
def test_sinusoid_gain_and_zero_phase(f_hz: float) -> None:
    fc = 10.0
    x = np.sin(2 * np.pi * f_hz * T_S + 0.4)
    y = lp.lowpass(x, np.ones(x.size, bool), T_NS, fc)
    # the output is the input scaled, in phase: least squares on sin and cos of the input
    basis = np.column_stack([x, np.cos(2 * np.pi * f_hz * T_S + 0.4)])[INNER]
    (in_phase, quadrature), *_ = np.linalg.lstsq(basis, y[INNER], rcond=None)
    assert in_phase == pytest.approx(_response(f_hz, fc), abs=2e-3)
    assert abs(quadrature) < 2e-3


def test_below_cutoff_passes_the_force_band_sample_by_sample() -> None:
    x = np.sin(2 * np.pi * 0.6 * T_S) + 0.3 * np.sin(2 * np.pi * 3.0 * T_S + 1.0)
    y = lp.lowpass(x, np.ones(x.size, bool), T_NS, 10.0)
    np.testing.assert_allclose(y[INNER], x[INNER], atol=1e-3)


def test_white_noise_variance_gain() -> None:
    rng = np.random.default_rng(3)
    x = rng.normal(0.0, 1.0, (T_NS.size, 6))
    y = lp.lowpass(x, np.ones(x.shape, bool), T_NS, 10.0)
    ratio = float(np.var(y[INNER]) / np.var(x[INNER]))
    assert ratio == pytest.approx(lp.noise_gain(10.0, FS), rel=0.08)
    assert lp.noise_gain(10.0, FS) == pytest.approx(0.0898, abs=1e-3)


def test_stretches_are_filtered_apart_and_nan_stays_nan() -> None:
    x = np.sin(2 * np.pi * 0.6 * T_S) + 5.0 * (T_S > 8.0)  # a step inside the invalid part
    ok = np.ones(x.size, bool)
    ok[1500:1700] = False
    x[1600:1650] = np.nan
    short = slice(2000, 2010)  # 10 samples, shorter than the pad length
    ok[1990:2000] = ok[2010:2020] = False
    y = lp.lowpass(x, ok, T_NS, 10.0)
    assert np.isnan(y[1600:1650]).all()
    np.testing.assert_array_equal(y[1500:1600], x[1500:1600])  # not ok: unchanged
    np.testing.assert_array_equal(y[short], x[short])  # too short: unfiltered
    assert lp.pad_length(lp.sos(10.0, FS)) >= 10
    # each long stretch equals filtering it on its own: the step does not leak across
    np.testing.assert_allclose(y[:1500], lp.lowpass(x[:1500], ok[:1500], T_NS[:1500], 10.0))
    np.testing.assert_allclose(
        y[2020:], lp.lowpass(x[2020:], ok[2020:], T_NS[2020:], 10.0), atol=1e-12
    )
    np.testing.assert_allclose(y[1000:1400], x[1000:1400], atol=1e-3)


def test_a_time_gap_splits_a_stretch() -> None:
    t = np.concatenate([T_NS[:1000], T_NS[1000:2000] + 2_000_000_000])
    x = np.concatenate([np.zeros(1000), np.ones(1000)])
    y = lp.lowpass(x, np.ones(x.size, bool), t, 10.0)
    np.testing.assert_allclose(y, x, atol=1e-9)  # constants on each side stay constant


@pytest.mark.parametrize("fc", [0.0, -1.0, 100.0, 150.0])
def test_bad_cutoff(fc: float) -> None:
    with pytest.raises(ValueError, match="positive|Nyquist"):
        lp.lowpass(np.zeros(100), np.ones(100, bool), T_NS[:100], fc)
