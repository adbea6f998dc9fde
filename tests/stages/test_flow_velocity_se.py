"""The flow stage's velocity standard error of white noise (docs/flow.md V1) with the low-pass
of mode 1 (F1): the filter lowers the noise's per-sample variance by its noise gain, but not
its spectrum below f_c, which is what the integral's random walk is made of."""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

import pipeline.stages.flow as flow_stage
from pipeline.physics.flow_inversion import InertiaInverse, integrated_white_gain
from pipeline.physics.hydro import MEASURED, HullFlow

FS = 200.0
RADIUS, LENGTH, RHO = 0.1, 1.12, 1000.0
SIGMA_PA = 3.0  # white noise of each of b_1, a_1 [Pa]


def _inputs(noise: np.ndarray) -> flow_stage.RingInputs:
    """A held hull (no motion, level) in a 0.5 Hz flow of 0.08 m/s along body y and z, its mode
    1 that of the model's inertia (KC-steady coefficients) plus ``noise`` (T, 2) [Pa]."""
    t = np.arange(0.0, 120.0, 1 / FS)
    om = 2 * math.pi * 0.5
    w = np.stack([0.08 * om * np.cos(om * t), 0.05 * om * np.sin(om * t)], -1)
    inv = InertiaInverse.of(HullFlow.build(MEASURED, RADIUS, LENGTH, RHO, kc=None))
    m1 = w @ np.linalg.inv(inv.m).T + noise  # m_1 = (L_u - L_v) w for a held hull
    c = np.zeros((t.size, 6))
    c[:, 3], c[:, 0] = m1[:, 0], m1[:, 1]  # b_1, a_1
    n = t.size
    return flow_stage.RingInputs(
        t_s=t,
        coefficients=c,
        se_m1=np.full((n, 2), SIGMA_PA),
        white_share=np.ones(2),
        constant_share=np.zeros(2),
        rotation=np.broadcast_to(np.eye(3), (n, 3, 3)).copy(),
        body_velocity=np.zeros((n, 2)),
        body_acceleration=np.zeros((n, 2)),
        body_acceleration_se=np.zeros(2),
        body_velocity_se=np.zeros(2),
        disturbed=np.ones(n, dtype=bool),
        pattern=np.zeros(n, dtype=np.int64),
    )


def _run(noise: np.ndarray, monkeypatch: pytest.MonkeyPatch) -> tuple[dict[str, Any], Any]:
    seen: dict[str, Any] = {}
    real = flow_stage.velocity_variance

    def spy(inv: InertiaInverse, white: np.ndarray, *args: Any) -> Any:
        # the first call is the stated SE's; the budget's (``se_budget``) follow it, one input
        # at a time
        seen.setdefault("white", np.asarray(white))
        seen.setdefault("inv", inv)
        return real(inv, white, *args)

    monkeypatch.setattr(flow_stage, "velocity_variance", spy)
    ring: Any = SimpleNamespace(radius_m=RADIUS)
    cols, _ = flow_stage.invert_ring(_inputs(noise), MEASURED, ring, LENGTH, RHO)
    return seen, cols


def test_the_velocity_random_walk_takes_the_unfiltered_white_noise(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    rng = np.random.default_rng(3)
    n = int(120.0 * FS)
    noise = SIGMA_PA * rng.standard_normal((n, 2))
    seen, noisy = _run(noise, monkeypatch)
    # the white part handed to V1 is var(m_1) itself, not its low-passed share (0.072 of it)
    np.testing.assert_allclose(seen["white"], SIGMA_PA**2)
    _, clean = _run(0 * noise, monkeypatch)
    # and the velocity error the noise makes has that size: its RMS against sqrt(V1)
    for axis in ("y", "z"):
        col = f"rel_flow_{axis}_m_s"
        ok = np.isfinite(noisy[col]) & np.isfinite(clean[col])
        err = float(np.sqrt(np.mean((noisy[col][ok] - clean[col][ok]) ** 2)))
        j = "yz".index(axis)
        _, var_g = seen["inv"].acceleration_variance(np.full(2, SIGMA_PA**2), np.zeros(2))
        v1 = math.sqrt(var_g[j] * integrated_white_gain(FS, flow_stage.CROSSOVER_HZ))
        assert 0.75 < err / v1 < 1.33, (axis, err, v1)
