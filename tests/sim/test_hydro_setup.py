"""The flow transfer each hydrodynamics setting implies, and the campaign under each setting."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.physics.hydro import MEASURED, SOURCE
from pipeline.sim.hydro_setup import (
    NOMINAL_RUNS,
    SOURCE_TRANSFER,
    held_rms_force_n,
    source_rms_force_n,
    transfer_for_rms_force,
    with_hydrodynamics,
)
from pipeline.sim.motion import AttitudeModel
from pipeline.sim.spec import default_campaign
from pipeline.sim.wavegen import TankGeometry


def test_the_old_rms_anchor_is_not_the_default_any_more() -> None:
    """The 11.5 N RMS anchor was the source model's own output (issue 24): the measured
    model's G from it differs from the 18 N rule's by more than 20 %."""
    g_old = transfer_for_rms_force(MEASURED, source_rms_force_n())
    assert abs(TankGeometry().transfer / g_old - 1) > 0.2
    forces = [held_rms_force_n(MEASURED, g_old, a, f) for a, f in NOMINAL_RUNS]
    assert max(forces) == pytest.approx(source_rms_force_n(), rel=1e-6)


def test_source_setting_restores_the_campaign_before_the_correction() -> None:
    spec = default_campaign(0.1, repeats=1)
    src = with_hydrodynamics(spec, SOURCE)
    assert src.hydrodynamics == SOURCE
    assert src.tank.transfer == 4.3 and src.tank.vertical_ratio == 0.55
    assert (src.attitude.roll_gain, src.attitude.pitch_gain) == (1.35, 4.0)
    assert with_hydrodynamics(spec, MEASURED) == spec
    with pytest.raises(ValueError):
        with_hydrodynamics(spec, "other")


def test_the_default_transfer_meets_the_18_n_rule() -> None:
    """G is the root of the stated rule: the 90th percentile of the held hull's |F_y| = 18 N."""
    from pipeline.sim.hydro_setup import force_rule, held_force_samples, transfer_for_force_rule

    force, q = force_rule()
    assert (force, q) == (18.0, 0.90)
    g = transfer_for_force_rule()
    assert TankGeometry().transfer == pytest.approx(g, abs=5e-4)
    spec = default_campaign(1.0)
    assert float(np.quantile(held_force_samples(spec, g), q)) == pytest.approx(force, rel=2e-3)
    # held and free hulls are told apart: the rule counts the LLFF trials only
    assert all(t.controller == "llff" for t in spec.trials if "llff" in t.name)
    # the attitude gains scale with 1 / G
    am = AttitudeModel()
    assert am.roll_gain == pytest.approx(1.35 * SOURCE_TRANSFER / g, rel=2e-3)
    assert am.pitch_gain == pytest.approx(4.0 * SOURCE_TRANSFER / g, rel=2e-3)


@pytest.mark.slow
def test_the_campaigns_held_hull_force_meets_the_rule_in_the_truth(campaign_dir: Path) -> None:
    """The generated campaign's truth (the vehicle's pressure force, from the flow's arrival
    plus the ramp to the plate stop) carries the held-hull force the rule sets: the 90th
    percentile over its LLFF trials within 10 % of what the rule's own construction
    (:func:`held_force_samples`, independent of the simulator's vehicle and truth code) gives on
    the same campaign; that construction gives 18 N on the full-length default
    (test_the_default_transfer_meets_the_18_n_rule). The free hulls (PID) feel about
    rho V / (rho V + m_a) of it. The simulator tests' shared short campaign
    (tests/sim_campaigns.py, clean, built once per run: no synthesis of its own; seed 7:
    15.05 N against the construction's 15.62 N, the full-length one's 18.0 N; a wrong transfer
    G scales the truth and fails)."""
    import json

    import pyarrow.parquet as pq
    from sim_campaigns import short_campaign

    from pipeline.sim.hydro_setup import force_rule, held_force_samples
    from pipeline.sim.spec import RING_X_M
    from pipeline.sim.wavegen import arrival_time_s

    spec = short_campaign()
    held: list[np.ndarray] = []
    free: list[np.ndarray] = []
    for tr in spec.trials:
        if tr.controller not in ("llff", "pid"):
            continue
        name = tr.log[: -len(".mcap")]
        tdir = campaign_dir / "truth" / name
        summary = json.loads((tdir / "summary.json").read_text())
        start_ns = summary["plate"]["t_on_ns"] - round(tr.plate.t_on_s * 1e9)
        rings = [pq.read_table(tdir / f"{r.name}.parquet").to_pandas() for r in spec.vehicle.rings]
        t = (rings[0]["t_ns"].to_numpy() - start_ns) / 1e9
        fy = sum(np.interp(t, (r["t_ns"].to_numpy() - start_ns) / 1e9, r["fy_n"]) for r in rings)
        t0 = max(arrival_time_s(tr.plate, spec.tank, x) for x in RING_X_M) + tr.plate.ramp_s
        sel = np.abs(np.asarray(fy)[(t >= t0) & (t <= tr.plate.t_off_s)])
        (held if tr.controller == "llff" else free).append(sel)
    assert len(held) >= 2 and len(free) >= 2
    q = force_rule()[1]
    p90 = float(np.quantile(np.concatenate(held), q))
    rule = float(np.quantile(held_force_samples(spec, TankGeometry().transfer), q))
    assert p90 == pytest.approx(rule, rel=0.10), (p90, rule)
    # a free hull moves with the water: it feels about rho V dU/dt of the held (rho V + m_a) dU/dt
    ratio = float(np.quantile(np.concatenate(free), q)) / p90
    assert 0.4 < ratio < 0.75, ratio
