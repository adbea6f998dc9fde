"""U8' of pipeline/physics/uncertainty.py: the quiet windows' own wander tells a walk from a
ramp, which the two windows' means cannot (docs/dynamic-forces.md 2.2). Checked against a
Monte Carlo that builds the zeros both ways, the readings through the two windows' means and
the line (as ``dynamic`` does), and the trial mean's stated SE with U8 as before (the drifts
read as a walk) and capped by the windows' diffusion.
"""

from __future__ import annotations

import numpy as np

from pipeline.physics.trial_summary import summary_se
from pipeline.physics.uncertainty import (
    ErrorModel,
    bridge_remainder,
    constant_sensitivities,
    drift_shape,
    force_variance,
    force_weights,
    walk_cap,
    walk_variance,
    window_diffusion,
)

GAMMA = np.array([np.pi / 6 * (2 * k + 1) for k in range(6)])
ALPHA = np.pi / 3
FS = 50.0
T = np.arange(0.0, 60.0, 1.0 / FS)
BEFORE, AFTER = (0.0, 6.0), (54.0, 60.0)
SIGMA = 2.0  # white noise of a reading [Pa]


def _walk(rng: np.random.Generator, n: int, k: int, diffusion: float) -> np.ndarray:
    steps = np.sqrt(diffusion / FS) * rng.normal(size=(n, T.size, k))
    out: np.ndarray = np.cumsum(steps, axis=1)
    return out


def _ramp(rng: np.random.Generator, n: int, k: int, rate_sd: float) -> np.ndarray:
    out: np.ndarray = rng.normal(0.0, rate_sd, (n, 1, k)) * T[None, :, None]
    return out


def _through_windows(zero: np.ndarray, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Readings zero + noise, offset line through the windows' means (estimation/dynamic.py):
    the offset's error, the drifts and the dynamic pressure (reading - line) in the windows."""
    reading = zero + rng.normal(0.0, SIGMA, zero.shape)
    inb = (BEFORE[0] <= T) & (BEFORE[1] >= T)
    ina = (AFTER[0] <= T) & (AFTER[1] >= T)
    o_b, o_a = reading[:, inb].mean(axis=1), reading[:, ina].mean(axis=1)
    lam = (T - np.mean(BEFORE)) / (np.mean(AFTER) - np.mean(BEFORE))
    line = o_b[:, None, :] + lam[None, :, None] * (o_a - o_b)[:, None, :]
    dyn = reading - line
    return {"err": line - zero, "drift": o_a - o_b, "lam": lam, "dyn": dyn, "inb": inb, "ina": ina}


def test_window_diffusion_recovers_a_walk_and_finds_none_in_a_ramp() -> None:
    """Var(m_{j+L} - m_j) = c + D tau (L - 1/3): the pooled slope is D for a walk (mean of 300
    rings within 6 %, its stated SE the spread's within 20 %), about 0 for a ramp whose drift
    the two windows' means read as a walk of the same size."""
    rng = np.random.default_rng(3)
    diffusion = 0.1  # Pa^2/s: a drift of sqrt(D T) = 2.3 Pa over the 54 s between the windows
    for kind in ("walk", "ramp"):
        zero = _walk(rng, 300, 6, diffusion) if kind == "walk" else _ramp(rng, 300, 6, 0.043)
        out = _through_windows(zero, rng)
        est = []
        for i in range(300):
            wins = [(out["dyn"][i, out["inb"]], np.ones((out["inb"].sum(), 6), bool))]
            wins.append((out["dyn"][i, out["ina"]], np.ones((out["ina"].sum(), 6), bool)))
            est.append(window_diffusion(wins, 1.0 / FS))
        d_hat, se = np.array(est).T
        if kind == "walk":
            assert abs(d_hat.mean() / diffusion - 1) < 0.06
            assert abs(np.median(se) / d_hat.std() - 1) < 0.2
        else:
            assert abs(d_hat.mean()) < 0.1 * diffusion
            assert np.mean(out["drift"] ** 2) > 0.5 * diffusion * 54.0  # the drifts alike


def _stated_mean_se(out: dict[str, np.ndarray], i: int, wy: np.ndarray, cap: bool) -> float:
    """The trial mean's SE of draw ``i`` as the forces stage states it: the windows' offsets
    (U2''), the walk (U8) from the drifts, capped by the windows' diffusion (U8') or not."""
    lam, inb, ina = out["lam"], out["inb"], out["ina"]
    n_b, n_a = float(inb.sum()), float(ina.sum())
    span = np.mean(AFTER) - np.mean(BEFORE)
    lengths = ((BEFORE[1] - BEFORE[0]) / span, (AFTER[1] - AFTER[0]) / span)
    dt = walk_variance(
        out["drift"][i], np.full(6, SIGMA**2 / n_b), np.full(6, SIGMA**2 / n_a), lengths
    )
    if cap:
        wins = [(out["dyn"][i, m], np.ones((int(m.sum()), 6), bool)) for m in (inb, ina)]
        d_hat, se = window_diffusion(wins, 1 / FS)
        dt = min(dt, walk_cap(d_hat, se, span))
    k = 6
    model = ErrorModel(
        sigma_q=SIGMA**2 * np.eye(k),
        n_quiet=np.full(k, n_b),
        slope_rel_se=np.zeros(k),
        dp_from_quiet=np.zeros((T.size, k)),
        static_rate=np.zeros((T.size, k)),
        latency_se_s=0.0,
        drift_frac=lam,
        n_after=np.full(k, n_a),
        walk_var=np.full(k, dt),
        drift_shape=drift_shape(lam, lengths),
    )
    var = force_variance(wy, model)
    assert var.drift is not None
    sel = (BEFORE[1] < T) & (AFTER[0] > T)
    rows = np.flatnonzero(sel)
    sens = constant_sensitivities(wy, model, rows)
    slow = var.drift[sel] * bridge_remainder(lam[sel])
    res = summary_se(np.ones(rows.size), np.zeros(rows.size), sens, slow, sel.sum() / FS / 2)
    return float(res["mean_se_n"])


def test_trial_mean_of_a_ramp_is_not_read_as_a_walk_and_a_walk_still_is() -> None:
    """A ring's trial mean F_y over zeros that ramp (the simulator's thermal drift, removed by
    the line) or wander (D = 0.1 Pa^2/s), 200 draws each: with U8 from the drifts alone a
    ramp's trial mean lies inside +-1 SE for every draw (z sd 0.14: the drift read as a walk);
    capped by the windows' diffusion (U8', one SE above it) the z spread is 3.5 times larger
    (0.50), and on a walk the band keeps what it had (+-2 SE 0.905 against 0.91: the drifts'
    six-module estimate of D T is itself a chance quantity)."""
    rng = np.random.default_rng(9)
    wy, _ = force_weights(np.ones((T.size, 6), bool), GAMMA, ALPHA, 3, 3, "observable", 0.1, 0.56)
    sel = (BEFORE[1] < T) & (AFTER[0] > T)
    for kind in ("ramp", "walk"):
        n = 200
        zero = _walk(rng, n, 6, 0.1) if kind == "walk" else _ramp(rng, n, 6, 0.043)
        out = _through_windows(zero, rng)
        f_err = np.einsum("tk,ntk->nt", wy, out["err"])[:, sel].mean(axis=1)
        z = {
            c: np.array([f_err[i] / _stated_mean_se(out, i, wy, c) for i in range(n)])
            for c in (False, True)
        }
        inside2 = {c: float(np.mean(np.abs(v) <= 2)) for c, v in z.items()}
        spread = {c: float(np.std(v)) for c, v in z.items()}
        if kind == "ramp":
            assert spread[False] < 0.2 and np.all(np.abs(z[False]) <= 1), spread
            assert spread[True] > 3 * spread[False] and spread[True] < 1.0, spread
            assert inside2[True] >= 0.97, inside2
        else:
            assert inside2[True] >= inside2[False] - 0.02 and inside2[True] >= 0.88, inside2
            assert 0.9 < spread[True] < 1.4, spread
