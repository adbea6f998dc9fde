"""The control study's estimator sensing: the example campaign's sensor model into counts, the
online estimator out (issue 26). Exact sensing gives the ideal force within the quantisation,
calibration errors make it worse, an invalid sample holds the last force, and the study's LLFF
really runs through :class:`pipeline.online.OnlineEstimator`."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from pipeline.estimation.dynamic import SensorCalibration
from pipeline.online import OnlineEstimator
from pipeline.physics import hysteresis
from pipeline.physics.sensor import counts_from_dp, quantise
from pipeline.sim import vehicle_sensor
from pipeline.sim.control_config import load_config
from pipeline.sim.control_study import (
    ADAPTIVE_LL,
    LLFF,
    PID,
    build_cells,
    design,
    lateral_line,
    make_draws,
    simulate,
    vehicle_sensors,
)
from pipeline.sim.lateral_line import held_hull_readings
from pipeline.sim.sensing import ESTIMATOR, IDEAL
from pipeline.sim.spec import Noise
from pipeline.sim.vehicle_sensor import VehicleSensor

CFG = load_config()
EXACT = replace(CFG.sensing.exact(), mode=ESTIMATOR)
SHORT = replace(CFG, duration_s=2.0, seeds=(3,), noise_levels=(0.1,))


def _zeroed(sensing: Any = EXACT, seed: int = 1) -> VehicleSensor:
    s = VehicleSensor(CFG.vehicle, sensing, seed, CFG.rate_hz)
    s.pre_roll(np.zeros((len(CFG.rings), 6)))
    return s


def _held_readings(seconds: float = 6.0) -> np.ndarray:
    return held_hull_readings(lateral_line(CFG), CFG.flow, seconds, CFG.rate_hz)


def test_the_packaged_sensor_is_the_example_campaigns() -> None:
    assert CFG.sensing.mode == ESTIMATOR
    assert CFG.sensing.adc_noise_counts == Noise().adc_counts
    assert CFG.sensing.loop_width_pa > 0 and CFG.sensing.module_noise_log_sd > 0


def test_exact_sensing_gives_the_ideal_force_within_the_quantisation() -> None:
    """Without noise, hysteresis or calibration errors only the ADC's rounding is left: at most
    half a code per module in the reading and half a code in its quiet offset, i.e.
    |dF| <= sum_k |w_k| (0.5 + 0.5) / slope_k over both rings (w the estimator's own weights)."""
    s = _zeroed()
    dp = _held_readings()
    line = lateral_line(CFG)
    got = np.array([s.force(k, dp[k]) for k in range(dp.shape[0])])
    ideal = line.force(dp)
    assert s.n_invalid == 0
    bound = 0.0
    for r, st in enumerate(s.estimator.rings):
        w = st.w_y[-1]  # every module valid
        bound += float(np.sum(np.abs(w) * 1.0 / s.slope[r]))
    err = np.abs(got - ideal)
    assert np.max(err) <= bound, (np.max(err), bound)
    assert np.std(ideal) > 20 * bound  # the bound is far below the force being measured


def test_calibration_errors_and_noise_make_the_force_worse() -> None:
    dp = _held_readings()
    ideal = lateral_line(CFG).force(dp)
    exact, real = _zeroed(), _zeroed(replace(CFG.sensing, mode=ESTIMATOR))
    e_exact = np.array([exact.force(k, dp[k]) for k in range(dp.shape[0])]) - ideal
    e_real = np.array([real.force(k, dp[k]) for k in range(dp.shape[0])]) - ideal
    rms_exact, rms_real = np.sqrt(np.mean(e_exact**2)), np.sqrt(np.mean(e_real**2))
    assert rms_real > 3 * rms_exact
    assert rms_real < 0.2 * np.sqrt(np.mean(ideal**2))  # and it is still a force estimate


def test_an_invalid_sample_holds_the_last_valid_force(monkeypatch: pytest.MonkeyPatch) -> None:
    s = _zeroed()
    dp = _held_readings(1.0)
    held = s.force(0, dp[10])
    assert held != 0.0
    real_counts = s.counts

    def silent_ring(dp_pa: np.ndarray) -> list[np.ndarray]:
        out = real_counts(dp_pa)
        out[0][:] = np.nan  # ring 1 gives no value: no vehicle force
        return out

    monkeypatch.setattr(s, "counts", silent_ring)
    assert s.force(1, dp[20]) == held
    assert s.n_invalid == 1 and not s.estimator.estimate.valid


def test_the_streaming_play_is_the_hysteresis_model() -> None:
    sensing = replace(EXACT, loop_width_pa=CFG.sensing.loop_width_pa)
    s = VehicleSensor(CFG.vehicle, sensing, 2, CFG.rate_hz)
    rng = np.random.default_rng(5)
    x = np.cumsum(rng.normal(0.0, 8.0, (400, 2, 6)), axis=0)
    got = np.array([s.counts(x[i]) for i in range(x.shape[0])])  # (T, R, K)
    for r in range(2):
        m = hysteresis.reading(x[:, r] + s.static[r], s.width[r], sensing.play_weight)
        want = quantise(counts_from_dp(m, s.slope[r], s.offset[r]), 12)
        assert np.max(np.abs(got[:, r] - want)) <= 1.0  # rounding ties only
        assert np.mean(got[:, r] == want) > 0.99
    assert np.max(np.ptp(got, axis=0)) > 50  # the history moved the readings


def test_the_study_runs_the_online_estimator(monkeypatch: pytest.MonkeyPatch) -> None:
    cells = build_cells(SHORT)
    d, dr = design(SHORT), make_draws(SHORT)
    calls = {"n": 0}
    update = OnlineEstimator.update

    def spy(self: OnlineEstimator, *args: Any, **kwargs: Any) -> Any:
        calls["n"] += 1
        return update(self, *args, **kwargs)

    monkeypatch.setattr(OnlineEstimator, "update", spy)
    est = simulate(SHORT, cells, "rk4", dr, d)
    n_ll = int(np.count_nonzero((cells.controller == LLFF) | (cells.controller == ADAPTIVE_LL)))
    pre = int(np.ceil(EXACT.processing.quiet_min_duration_s * SHORT.rate_hz)) + 1
    # the pre-roll (the hull at rest) runs once per seed; the seed's other cells copy it
    assert calls["n"] == n_ll * SHORT.n_steps + len(SHORT.seeds) * pre
    ideal = simulate(
        replace(SHORT, sensing=replace(SHORT.sensing, mode=IDEAL)), cells, "rk4", dr, d
    )
    pid = cells.controller == PID
    np.testing.assert_array_equal(est.y_m[pid], ideal.y_m[pid])  # only LL cells sense
    ll = cells.controller == LLFF
    assert np.max(np.abs(est.f_c_n[ll] - ideal.f_c_n[ll])) > 0

    # a calibration with doubled slopes halves every pressure the estimator sees
    def doubled(slope: float, offset: float, failed: bool) -> SensorCalibration:
        return SensorCalibration(2.0 * slope, offset, failed)

    monkeypatch.setattr(vehicle_sensor, "SensorCalibration", doubled)
    broken = simulate(SHORT, cells, "rk4", dr, d)
    f_ideal = np.abs(ideal.f_c_n[ll]).mean()
    assert np.abs(broken.f_c_n[ll] - est.f_c_n[ll]).mean() > 0.1 * f_ideal


def test_the_cells_of_a_seed_start_from_the_same_zeroed_sensor() -> None:
    """vehicle_sensors zeroes once per seed and copies: each cell's sensor gives the forces a
    sensor zeroed on its own gives, to the bit, and the cells do not share state."""
    cfg = replace(SHORT, seeds=(3, 5))
    cells = build_cells(cfg)
    sensors = vehicle_sensors(cfg, cells)
    assert len(sensors) == 4 and len({id(s.estimator) for s in sensors.values()}) == 4
    dp = _held_readings(1.0)
    for i, s in sensors.items():
        alone = VehicleSensor(cfg.vehicle, cfg.sensing, int(cells.seed[i]), cfg.rate_hz)
        alone.pre_roll(np.zeros((len(cfg.rings), 6)))
        scale = 1.0 + 0.1 * i  # each cell its own pressures
        got = [s.force(k, scale * dp[k]) for k in range(dp.shape[0])]
        want = [alone.force(k, scale * dp[k]) for k in range(dp.shape[0])]
        assert got == want
        assert s.n_invalid == alone.n_invalid
