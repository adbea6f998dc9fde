"""Benchmark: the control study's batched RK4 fast path against the solve_ivp reference.

Both integrate the same cells (every controller, model form, noise level and seed of the
packaged configuration) over the same shortened run, with the same control laws; only the
plant integration between control updates differs (fixed-step RK4 over all cells at once vs
scipy RK45 at rtol 1e-10 cell by cell). The bar is 20x.

A second line prices the estimator sensing (docs/control-sim.md "Sensing"): the same cells
with ``sensing = "estimator"`` (each LLFF and adaptive-lateral-line cell's counts through its
own online estimator, in a Python loop) against ``ideal``, and the cost per estimator update.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

from pipeline.bench import Result, timed
from pipeline.sim.control_config import ControlSimConfig, load_config
from pipeline.sim.control_study import (
    ADAPTIVE_LL,
    LLFF,
    Cells,
    build_cells,
    design,
    make_draws,
    simulate,
    vehicle_sensors,
)
from pipeline.sim.sensing import ESTIMATOR, IDEAL
from pipeline.sim.vehicle_sensor import VehicleSensor

#: simulated time of the benchmark run [s]
DURATION_S = 4.0


def run(workdir: Path) -> list[Result]:
    """Time both paths on the same cells; note the agreement and the speed ratio."""
    del workdir
    packaged = load_config()
    cfg = replace(packaged, duration_s=DURATION_S)
    cfg = replace(cfg, sensing=replace(cfg.sensing, mode=IDEAL))
    est = replace(cfg, sensing=replace(cfg.sensing, mode=ESTIMATOR))
    cells = build_cells(cfg)
    d = design(cfg)
    draws = make_draws(cfg)
    t_fast, fast = timed(lambda: simulate(cfg, cells, "rk4", draws, d), repeat=3)
    t_est, _ = timed(lambda: simulate(est, cells, "rk4", draws, d))
    n_ll = int(((cells.controller == LLFF) | (cells.controller == ADAPTIVE_LL)).sum())
    pre = math.ceil(cfg.sensing.processing.quiet_min_duration_s * cfg.rate_hz) + 1
    # the pre-roll runs once per seed (vehicle_sensors), the control updates once per cell
    n_seeds = len(set(int(s) for s in cells.seed))
    per_update_us = (t_est - t_fast) / (n_ll * cfg.n_steps + n_seeds * pre) * 1e6
    full_s = per_update_us * 1e-6 * (n_ll * packaged.n_steps + n_seeds * pre)
    t_seed, t_cell = _zeroing(est, cells)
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
        ),
        Result(
            name=f"control-sim sensing, {n_ll} of {cells.n} cells through the online estimator",
            contender="sensing = estimator",
            contender_value=t_est,
            baseline="sensing = ideal",
            baseline_value=t_fast,
            note=f"{per_update_us:.0f} us per estimator update (counts + update); the packaged "
            f"{packaged.duration_s:g} s study adds about {full_s:.0f} s",
        ),
        Result(
            name=f"control-sim sensing: zeroing the {n_ll} estimator cells' sensors "
            f"({n_seeds} seeds), CPU",
            contender="once per seed, copied to its cells (vehicle_sensors)",
            contender_value=t_seed,
            baseline="a pre-roll per cell",
            baseline_value=t_cell,
            note="the same sensor state (tests/sim/test_vehicle_sensor.py)",
        ),
    ]


def _zeroing(cfg: ControlSimConfig, cells: Cells) -> tuple[float, float]:
    """Best CPU time [s] of 3 of building the zeroed sensors once per seed (the study's
    :func:`vehicle_sensors`) and of the way before it, a pre-roll for every cell."""
    k = max(r.n_modules for r in cfg.rings)
    uses = np.flatnonzero((cells.controller == LLFF) | (cells.controller == ADAPTIVE_LL))

    def per_cell() -> None:
        for i in uses:
            s = VehicleSensor(cfg.vehicle, cfg.sensing, int(cells.seed[i]), cfg.rate_hz)
            s.pre_roll(np.zeros((len(cfg.rings), k)))

    def cpu(fn: Callable[[], object]) -> float:
        best = math.inf
        for _ in range(3):
            t0 = time.process_time()
            fn()
            best = min(best, time.process_time() - t0)
        return best

    return cpu(lambda: vehicle_sensors(cfg, cells)), cpu(per_cell)
