"""Benchmark: the control study's batched RK4 fast path against the solve_ivp reference.

Both integrate the same cells (every controller, model form, noise level and seed of the
packaged configuration) over the same shortened run, with the same control laws; only the
plant integration between control updates differs (fixed-step RK4 over all cells at once vs
scipy RK45 at rtol 1e-10 cell by cell). The bar is 20x.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from pipeline.bench import Result, timed
from pipeline.sim.control_config import load_config
from pipeline.sim.control_study import build_cells, design, make_draws, simulate

#: simulated time of the benchmark run [s]
DURATION_S = 4.0


def run(workdir: Path) -> list[Result]:
    """Time both paths on the same cells; note the agreement and the speed ratio."""
    del workdir
    cfg = replace(load_config(), duration_s=DURATION_S)
    cells = build_cells(cfg)
    d = design(cfg)
    draws = make_draws(cfg)
    t_fast, fast = timed(lambda: simulate(cfg, cells, "rk4", draws, d), repeat=3)
    t_ref, ref = timed(lambda: simulate(cfg, cells, "ivp", draws, d))
    diff = float(np.max(np.abs(fast.y_m - ref.y_m)) / cfg.hull.diameter_m)
    ratio = t_ref / t_fast
    return [
        Result(
            name=f"control-sim {cells.n} cells x {DURATION_S:g} s at {cfg.rate_hz:g} Hz",
            contender="batched RK4 over all cells",
            contender_value=t_fast,
            baseline="solve_ivp RK45 per cell",
            baseline_value=t_ref,
            note=f"speed-up {ratio:.1f}x (bar 20x); max |dy| / D = {diff:.1e}",
        )
    ]
