"""Passive attitude oscillators and the closed sway loop."""

from __future__ import annotations

import numpy as np

from pipeline.sim.motion import oscillator


def test_oscillator_matches_the_forced_response_amplitude() -> None:
    dt, fn, zeta, gain = 0.005, 0.55, 0.12, 1.3
    t = np.arange(0.0, 200.0, dt)
    for f in (0.3, 0.55, 0.6, 1.2):
        w = 2 * np.pi * f
        x = oscillator(np.sin(w * t), dt, fn, zeta, gain)
        wn = 2 * np.pi * fn
        expected = gain / abs(complex(wn**2 - w**2, 2 * zeta * wn * w))
        steady = t > 150
        np.testing.assert_allclose(np.abs(x[steady]).max(), expected, rtol=0.01)


def test_oscillator_starts_at_rest() -> None:
    x = oscillator(np.zeros(100), 0.01, 0.5, 0.1, 1.0)
    assert np.all(x == 0)
