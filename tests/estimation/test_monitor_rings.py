"""The model-violation monitor on each kind of ring (issue 29): same design as the forces fit
(a_0 for absolute rings), the redundancy counted right, no flag on a clean field."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from pipeline.config import Processing, Ring
from pipeline.estimation.uncertainty import _monitor, ring_residuals
from pipeline.physics.fourier import design_matrix

ALPHA = math.pi / 3
PROC = Processing(fourier_modes=3, min_modules=3, mode_rule="observable")


def _ring(n: int, absolute: bool, seed: int) -> Ring:
    rng = np.random.default_rng(seed)
    gamma = np.sort((2 * np.arange(n) + 1) * math.pi / n + rng.uniform(-0.2, 0.2, n))
    ring = Ring("ring1", 0.56, ALPHA, tuple(float(g) for g in gamma), "/ll/ring1", radius_m=0.1)
    return replace(ring, ports=1) if absolute else ring


def _field(ring: Ring, n_modes: int, seed: int, quiet: np.ndarray, extra_mode: float = 0.0):
    rng = np.random.default_rng(seed)
    t = np.arange(quiet.size) * 0.005
    env = np.where(quiet, 0.0, 1.0)
    m = n_modes + 1
    coef = np.zeros((t.size, 2 * m))
    coef[:, 0] = env * 150 * np.sin(2 * np.pi * 0.3 * t)
    coef[:, m] = env * 80 * np.cos(2 * np.pi * 0.6 * t)
    coef[:, m - 1] = env * extra_mode * np.sin(2 * np.pi * 0.2 * t)  # the mode beyond the fit
    a = design_matrix(ring.gamma, ring.port_separation_rad, m, ring.absolute)
    if ring.absolute:  # the incident wave's own pressure a_0: 250 Pa
        coef = np.hstack([coef, (env * 250 * np.sin(2 * np.pi * 0.3 * t + 0.4))[:, None]])
    return coef @ a.T + rng.normal(0.0, 2.0, (t.size, ring.n_modules))


@pytest.mark.parametrize(
    ("n", "absolute"), [(6, False), (8, False), (9, False), (5, True), (6, True), (8, True)]
)
def test_a_clean_field_raises_no_flag(n: int, absolute: bool) -> None:
    ring = _ring(n, absolute, n)
    quiet = np.arange(6000) < 1200
    dyn = _field(ring, 3, n, quiet)
    valid = np.ones(dyn.shape, dtype=bool)
    resid, dof, fit = ring_residuals(ring, PROC, dyn, valid)
    recs = _monitor(ring, resid, quiet, "residuals")
    assert not any(r["flagged"] for r in recs), recs
    # the redundancy: valid modules minus the fit's rank (a_0 counted for absolute rings)
    assert (dof == fit.n_valid - fit.rank).all()
    if absolute and n == 5:  # 2 modes + a_0 = rank 5: no redundant sample
        assert (dof == 0).all() and all(r["redundant_samples"] == 0 for r in recs)
    if absolute and n == 6:  # rank 5: one redundant reading per sample
        assert (dof == 1).all() and all(r["redundant_samples"] == 4800 for r in recs)


def test_an_unmodelled_mode_is_flagged_where_the_residuals_see_it() -> None:
    ring = _ring(9, False, 2)
    quiet = np.arange(6000) < 1200
    dyn = _field(ring, 3, 2, quiet, extra_mode=60.0)
    valid = np.ones(dyn.shape, dtype=bool)
    resid, _, _ = ring_residuals(ring, PROC, dyn, valid)
    recs = _monitor(ring, resid, quiet, "residuals")
    assert any(r["flagged"] for r in recs)
    assert all(r["se_effect"] == "inflated" for r in recs if r["flagged"])
