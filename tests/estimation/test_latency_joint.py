"""The clock offset's jackknife with the loop widths refitted in every refit (L3',
pipeline.estimation.latency.joint_jackknife_se) against a brute-force construction: each rotation
left out, the widths refitted on the others, the lag searched again."""

from __future__ import annotations

import math

import numpy as np
from test_latency import _ring, _vehicle

from pipeline.estimation import latency
from pipeline.estimation.hysteresis_fit import compensated_counts, sample_widths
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
