"""Benchmark: one :meth:`pipeline.online.OnlineEstimator.update` of a two-ring vehicle (two
rings of six differential modules, the example campaign's layout, with hysteresis widths and
a clock offset to compensate) against the per-sample budget of a 100 Hz control loop, 10 ms
(docs/online.md), with both rings on one stamp and with ring2 on its own (interpolated onto
ring1's stamps). The median and the 99th percentile of :data:`N_UPDATES` updates after the
quiet window, each timed on its own (wall clock, on a machine shared with other work).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt

from pipeline.bench import Result
from pipeline.config import load_campaign
from pipeline.estimation.dynamic import Corrections, SensorCalibration
from pipeline.online import OnlineEstimator

FloatArray = npt.NDArray[np.float64]

N_UPDATES = 20_000
BUDGET_US = 10_000.0

MANIFEST = """
name = "bench-online"

[vehicle]
radius_m = 0.05
length_m = 1.0
adc_bits = 12
{rings}
"""

RING = """
[[vehicle.rings]]
name = "{name}"
segment_length_m = 0.4
port_separation_rad = 1.0471975511965976
module_angles_rad = [0.5236, 1.5708, 2.618, 3.6652, 4.7124, 5.7596]
x_m = {x}
"""


def _estimator(workdir: Path) -> OnlineEstimator:
    rings = RING.format(name="ring1", x=0.2) + RING.format(name="ring2", x=-0.2)
    (workdir / "campaign.toml").write_text(MANIFEST.format(rings=rings), encoding="utf-8")
    camp = load_campaign(workdir / "campaign.toml", check_logs=False)
    cal = {
        (r, k): SensorCalibration(0.6, 2000.0, False)
        for r in ("ring1", "ring2")
        for k in range(1, 7)
    }
    widths = {(r, k): 20.0 for r in ("ring1", "ring2") for k in range(1, 7)}
    return OnlineEstimator(camp, cal, Corrections(0.037, "manifest", widths), None, 200.0)


def _time(est: OnlineEstimator, own_stamps: bool) -> FloatArray:
    """Wall time [us] of each of :data:`N_UPDATES` updates after the quiet window; with
    ``own_stamps`` ring2 is stamped half a period after ring1 (its own electronics) and is
    interpolated onto ring1's stamps (docs/online.md "Rings on their own electronics")."""
    import time

    rng = np.random.default_rng(0)
    n_warm = 1000  # past the 3 s quiet window at 200 Hz
    counts = 2000 + rng.normal(0, 2, (n_warm + N_UPDATES, 2, 6)).round()
    roll = 0.2 * np.sin(np.arange(n_warm + N_UPDATES) * 0.01)
    g = np.column_stack([np.zeros(roll.size), np.sin(roll), np.cos(roll)])
    spent = np.zeros(N_UPDATES)
    for i in range(n_warm + N_UPDATES):
        t = 1_000_000_000 + i * 5_000_000
        stamps = [t, t - 2_500_000] if own_stamps else None
        a = time.perf_counter_ns()
        est.update(t, counts[i], g[i], ring_t_ns=stamps)
        if i >= n_warm:
            spent[i - n_warm] = (time.perf_counter_ns() - a) / 1e3
    assert est.estimate.valid
    return spent


def run(workdir: Path) -> list[Result]:
    """Time :data:`N_UPDATES` updates with shared and with own ring stamps; one Result each,
    the median [us], the p99 in the note."""
    out = []
    for own, label in ((False, "shared stamps"), (True, "own stamps, ring2 interpolated")):
        spent = _time(_estimator(workdir), own)
        med, p99 = float(np.median(spent)), float(np.percentile(spent, 99))
        verdict = "meets" if p99 < BUDGET_US else "misses"
        out.append(
            Result(
                name=f"online update, two rings x 6 modules, {label}",
                contender="OnlineEstimator.update (median)",
                contender_value=med,
                unit="us",
                note=(
                    f"p99 {p99:.0f} us, max {spent.max():.0f} us over {N_UPDATES} updates; "
                    f"{verdict} the {BUDGET_US:.0f} us budget of a 100 Hz loop at p99"
                ),
            )
        )
    return out


if __name__ == "__main__":
    for r in run(Path(".")):
        print(f"{r.name}: {r.contender_value:.0f} {r.unit}; {r.note}")
