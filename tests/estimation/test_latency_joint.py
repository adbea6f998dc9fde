"""The clock offset's jackknife with the loop widths refitted in every refit (L3',
pipeline.estimation.latency.joint_jackknife_se) and an absolute ring's stirred ring mean made
again (L3'') against brute-force constructions: each rotation left out, the widths (or the ring
mean) refitted on the others, the lag searched again."""

from __future__ import annotations

import math

import numpy as np
from test_latency import _ring, _rotating_log, _vehicle

from pipeline.estimation import latency
from pipeline.estimation.hysteresis_fit import compensated_counts, sample_widths
from pipeline.estimation.stirred_flow import mean_to_mode2_ratio, smooth_samples, stirred_mean_pa
from pipeline.physics import attitude
from pipeline.physics import hysteresis as hy
from pipeline.physics.fourier import design_matrix
from pipeline.physics.hold_fit import small_sample_factor

TAU_S = 0.037
WIDTHS = np.array([30.0, 24.0, 0.0, 28.0, 36.0, 22.0])


def _log(seed: int):  # type: ignore[no-untyped-def]
    """A ring rolled between six holds (5 s rotations), its play modules read TAU_S late."""
    rng = np.random.default_rng(seed)
    ring = _ring(6, np.pi / 3, 0.1, 2, 0.0, np.pi / 6)
    v = _vehicle(ring)
    ring = v.rings[0]  # the ADC bits resolved
    t_pose = np.arange(0.0, 80.0, 0.01)
    targets = np.radians([0.0, 30.0, -58.0, -84.0, 52.0, 84.0])
    roll = np.full(t_pose.size, targets[0])
    for i in range(1, targets.size):
        t0 = 8.0 + 13.0 * (i - 1)
        s = np.clip((t_pose - t0) / 5.0, 0.0, 1.0)
        s = s * s * (3 - 2 * s)
        roll = np.where(t_pose >= t0, targets[i - 1] + s * (targets[i] - targets[i - 1]), roll)
    g_pose = attitude.gravity_from_roll_pitch(roll, 0.02 * np.sin(0.3 * t_pose))
    t_p = (t_pose * 1e9).astype(np.int64)
    t_ring = np.arange(0.2, 79.8, 0.01)
    g, _ = latency.gravity_at(t_p, g_pose, (t_ring - TAU_S) * 1e9, 1e9)
    x = g @ latency.static_weights(ring, v)[:, :3].T
    slope = np.full(6, 2.0)
    counts = 3000.0 + slope * hy.reading(x, WIDTHS, hy.PLAY_WEIGHT)
    counts += rng.normal(0.0, 2.0, counts.shape)
    mids = np.array([14.5 + 13.0 * i for i in range(4)]) * 1e9  # mid-holds: one rotation each
    rc = latency.RingCounts(ring, (t_ring * 1e9).astype(np.int64), counts)
    return v, t_p, g_pose, rc, slope, mids


def test_the_offset_se_refits_the_widths_as_a_brute_force_jackknife_does() -> None:
    v, t_p, g_pose, rc, slope, mids = _log(seed=4)
    lags = np.arange(0.0, 0.08 + 1e-9, 0.002)

    def search(rings: list[latency.RingCounts]) -> latency.LatencyEstimate:
        return latency.estimate_offset(rings, t_p, g_pose, v, 1.0, lags, edges_ns=mids)

    rot = np.searchsorted(mids, rc.t_ns, side="right").astype(np.int64)
    g, _ = latency.gravity_at(t_p, g_pose, rc.t_ns - TAU_S * 1e9, 1e9)
    x = g @ latency.static_weights(rc.ring, v)[:, :3].T
    a = design_matrix(rc.ring.gamma, rc.ring.port_separation_rad, 1)
    # the widths 15 % short (a width fit's bias), and refitted without each rotation
    w = 0.85 * WIDTHS
    deleted = np.stack(
        [
            sample_widths(rc.t_ns, rc.counts, x, a, w, slope, 12, 9, rot != b).raw_width_pa
            for b in range(5)
        ]
    )
    joint = latency.joint_jackknife_se([(rc, None, rot, w, deleted, slope)], search, math.nan)
    held = latency.joint_jackknife_se([(rc, None, rot, w, None, slope)], search, math.nan)
    # brute force: each rotation left out, the widths and the lag fitted on the others
    taus = []
    for b in range(5):
        wb = np.where(w > 0, deleted[b], 0.0)
        cw = compensated_counts(rc.counts, wb, slope, hy.PLAY_WEIGHT, 9)
        cw[rot == b] = np.nan
        taus.append(search([latency.RingCounts(rc.ring, rc.t_ns, cw)]).offset_s)
    jk = np.asarray(taus)
    want = math.sqrt(4 / 5 * float(np.sum((jk - jk.mean()) ** 2)))
    assert math.isclose(joint, want * small_sample_factor(5, 1), rel_tol=1e-9), (joint, want)
    # the widths-held jackknife (L3) is not that: 2.00 against 2.24 ms here
    assert joint > 1.05 * held, (joint, held)


def test_the_offset_se_makes_the_stirred_ring_mean_again_without_each_rotation() -> None:
    """(L3''): an absolute ring's (L6) ring mean is fitted on every rotation (each module's
    line on its static reading, then the residual's mode 2), so the jackknife makes it again
    without the rotation it leaves out. Against a brute-force construction: for each block,
    the modules' lines fitted on the other blocks (np.polyfit), the ring mean of their
    residuals taken out, the block left out and the lag searched again; the jackknife that
    holds the ring mean (the form before) is not that."""
    tau = 0.037
    lags = np.arange(0.0, 0.08 + 1e-9, 0.002)
    ring, v, t_p, g_pose, h_pose, rc = _rotating_log(tau, 1, seed=4)
    t_true = rc.t_ns.astype(np.float64) - tau * 1e9
    g, _ = latency.gravity_at(t_p, g_pose, t_true, 1e9)
    h = np.interp(t_true, t_p, h_pose)
    weights = latency.static_weights(ring, v)
    rate = np.gradient((weights @ np.c_[g, h].T).mean(axis=0), rc.t_ns * 1e-9)
    a0 = 0.05 * (rate - rate.max()) - 20.0  # the stirred flow comes with the motion
    psi = 2 * np.pi * 0.05 * rc.t_ns * 1e-9
    mode2 = (a0 / mean_to_mode2_ratio(ring, v))[:, None] * np.cos(
        2 * (ring.gamma[None, :] - psi[:, None])
    )
    counts = rc.counts + 4.0 * (a0[:, None] + mode2)
    t_f = rc.t_ns.astype(np.float64)
    edges = np.arange(10.0, 51.0, 10.0) * 1e9  # six blocks
    rot = np.searchsorted(edges, rc.t_ns, side="right").astype(np.int64)

    def search(rings: list[latency.RingCounts]) -> latency.LatencyEstimate:
        return latency.estimate_offset(
            rings, t_p, g_pose, v, 1.0, lags, h_pose=h_pose, edges_ns=edges
        )

    def l6(fit: np.ndarray) -> np.ndarray:
        return latency.without_stirred_mean(ring, v, t_f, counts, t_p, g_pose, h_pose, 1.0, fit)

    full = latency.RingCounts(ring, rc.t_ns, l6(np.ones(t_f.size, dtype=bool)))
    zero, slope = np.zeros(ring.n_modules), np.full(ring.n_modules, 4.0)
    member = [(full, None, rot, zero, None, slope)]
    redone = latency.joint_jackknife_se(member, search, math.nan, [lambda b: l6(rot != b)])
    held = latency.joint_jackknife_se(member, search, math.nan)
    # brute force
    g0, _ = latency.gravity_at(t_p, g_pose, t_f, 1e9)
    x = (weights @ np.c_[g0, np.interp(t_f, t_p, h_pose)].T).T  # the static reading, no lag
    taus = []
    for b in range(6):
        resid, s = np.full(counts.shape, np.nan), np.zeros(ring.n_modules)
        for k in range(ring.n_modules):
            u = np.isfinite(counts[:, k]) & (rot != b)
            s[k], o_k = np.polyfit(x[u, k], counts[u, k], 1)
            resid[:, k] = (counts[:, k] - o_k - s[k] * x[:, k]) / s[k]
        mean = stirred_mean_pa(ring, v, resid, smooth_samples(t_f))
        assert mean is not None
        cb = counts - s[None, :] * mean[:, None]
        cb[rot == b] = np.nan
        taus.append(search([latency.RingCounts(ring, rc.t_ns, cb)]).offset_s)
    jk = np.asarray(taus)
    want = math.sqrt(5 / 6 * float(np.sum((jk - jk.mean()) ** 2))) * small_sample_factor(6, 1)
    assert math.isclose(redone, want, rel_tol=1e-9), (redone, want)
    assert not math.isclose(held, want, rel_tol=0.02), (held, want)
