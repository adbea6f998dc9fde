"""Issue 23 acceptance: removing the unmodelled-field term (U6) from ``force_uncertainty``
makes the force band fail. One ring of nine uneven differential modules (its residuals see
the next modes), a field of modes 1-2 plus a mode-4 part the 3-mode fit cannot hold, noise of
2 Pa; the ring force's +-2 sigma band over the disturbed samples is measured with the term and
with ``model_variance`` returning zeros (measured: 100 % with it, the isotropic term
overstating this aliasing as in tests/physics/test_model_error.py; 11.7 % without)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

import pipeline.estimation.uncertainty as unc
from pipeline.config import Campaign, load_campaign
from pipeline.io.contracts import DynamicTable
from pipeline.physics.forces import ring_force
from pipeline.physics.fourier import batch_fit, design_matrix

ALPHA = math.pi / 3


def _campaign(tmp_path: Path) -> Campaign:
    rng = np.random.default_rng(2)
    gamma = np.sort((2 * np.arange(9) + 1) * math.pi / 9 + rng.uniform(-0.2, 0.2, 9))
    angles = ", ".join(f"{g:.6f}" for g in gamma)
    (tmp_path / "campaign.toml").write_text(
        'name = "model-term"\n\n[vehicle]\nradius_m = 0.1\nlength_m = 1.0\nadc_bits = 12\n\n'
        '[[vehicle.rings]]\nname = "ring1"\nsegment_length_m = 0.56\n'
        f"port_separation_rad = {ALPHA}\nmodule_angles_rad = [{angles}]\n"
    )
    return load_campaign(tmp_path / "campaign.toml", check_logs=False)


def _coverage(camp: Campaign) -> float:
    ring = camp.vehicle.rings[0]
    rng = np.random.default_rng(3)
    n = 8000
    t = np.arange(n) * 0.005
    quiet = t < 5.0
    env = np.where(quiet, 0.0, 1.0)
    coef = np.zeros((n, 8))  # a1..a4, b1..b4
    coef[:, 0] = env * 200 * np.sin(2 * np.pi * 0.3 * t)
    coef[:, 5] = env * 60 * np.cos(2 * np.pi * 0.6 * t)
    coef[:, 3] = env * 40 * np.sin(2 * np.pi * 0.05 * t)  # mode 4: beyond the fit
    coef[:, 7] = env * 40 * np.cos(2 * np.pi * 0.07 * t)
    a4 = design_matrix(ring.gamma, ALPHA, 4)
    dyn = coef @ a4.T + rng.normal(0.0, 2.0, (n, ring.n_modules))
    t_ns = (t * 1e9).astype(np.int64)
    frame = pd.DataFrame(
        {
            "t_ns": np.repeat(t_ns, ring.n_modules),
            "ring": "ring1",
            "module": np.tile(np.arange(1, ring.n_modules + 1), n),
            "dp_pa": dyn.reshape(-1),
            "static_dp_pa": 0.0,
            "dynamic_dp_pa": dyn.reshape(-1),
            "valid": True,
        }
    )
    table = DynamicTable.from_frame(frame)
    res = unc.force_uncertainty(
        camp,
        table,
        [t_ns],
        [(np.arange(n), np.ones(n, dtype=bool))],
        (int(t_ns[0]), int(t_ns[quiet][-1])),
        None,
    )
    fit = batch_fit(dyn, np.ones(dyn.shape, bool), ring.gamma, ALPHA, 3, 3)
    fy, _ = ring_force(fit.coefficients, ring.radius_m, ring.segment_length_m)
    truth_coef = np.zeros_like(coef)
    truth_coef[:, [0, 4]] = coef[:, [0, 4]]
    true_fy, _ = ring_force(
        batch_fit(
            truth_coef @ a4.T, np.ones(dyn.shape, bool), ring.gamma, ALPHA, 3, 3
        ).coefficients,
        ring.radius_m,
        ring.segment_length_m,
    )
    se = res.columns["ring1_fy_se_n"]
    err = fy - true_fy
    d = ~quiet
    assert res.model_error["ring1"]["source"] == "residuals"
    return float(np.mean(np.abs(err[d]) <= 2 * se[d]))


def test_the_band_needs_the_model_error_term(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    camp = _campaign(tmp_path)
    with_term = _coverage(camp)
    real = unc.model_variance

    def without(*args: Any, **kwargs: Any) -> tuple[np.ndarray, str]:
        mv, source = real(*args, **kwargs)
        return np.zeros_like(mv), source

    monkeypatch.setattr(unc, "model_variance", without)
    without_term = _coverage(camp)
    assert with_term >= 0.90, with_term
    assert without_term < 0.70, without_term
