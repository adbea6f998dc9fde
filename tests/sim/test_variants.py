"""Campaigns drawn from the validation priors (pipeline/sim/variants.py)."""

from __future__ import annotations

import math

from pipeline.sim.variants import TRIALS, draw, load_priors


def test_draws_lie_in_their_priors_and_a_seed_names_one_member() -> None:
    pri = load_priors()
    seen_counts = set()
    seen_kinds = set()
    for seed in range(12):
        v = draw(seed)
        assert v == draw(seed)
        p = v.params
        for ring, key in zip(
            v.spec.vehicle.rings, ("n_modules_ring1", "n_modules_ring2"), strict=True
        ):
            assert ring.n_modules == p[key]
            assert 5 <= ring.n_modules <= 10
            seen_counts.add(ring.n_modules)
            a = ring.module_angles_rad
            assert all(0 <= x < 2 * math.pi for x in a) and list(a) == sorted(a)
        for group, key in (("clock", "offset_s"), ("hysteresis", "full_scale_span_pa")):
            assert pri[group][key]["low"] <= float(p[key]) <= pri[group][key]["high"]
        assert [t.name for t in v.spec.trials] == list(TRIALS)
        assert len(v.spec.calibrations) == 1
        imp = v.spec.imperfections
        # absolute members are realistic too (the prior change of 2026-12-24)
        assert imp is not None and imp.clock_offset_s == p["offset_s"]
        assert imp.stir_m_s_per_rad_s == p["stir_m_s_per_rad_s"]
        if p["sensors"] == "absolute":
            seen_kinds.add("absolute")
            assert v.spec.sensor is not None and all(r.absolute for r in v.spec.vehicle.rings)
        else:
            assert imp.loop_width_pa == 0.01 * float(p["full_scale_span_pa"])
        fails = [f for t in v.spec.trials for f in t.failures]
        assert (p["failure"] == "none") == (not fails)
        if p["ring_format"] == "float32-pa":
            assert v.encoding == "ros2"
    assert len(seen_counts) >= 4  # the module counts do vary
    assert seen_kinds == {"absolute"}  # an absolute member among the twelve (seed 9)
