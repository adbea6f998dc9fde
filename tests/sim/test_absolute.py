"""The absolute-sensor variant of the example campaign (pipeline/sim/absolute.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.config import load_campaign
from pipeline.sim.absolute import absolute_electronics, load_absolute_sensor
from pipeline.sim.campaign import (
    ABSOLUTE_LOWPASS_HZ,
    SynthError,
    default_campaign,
    manifest_text,
)
from pipeline.sim.scenes import calibration_motion
from pipeline.sim.spec import RING_X_M


def test_sensor_data_file_is_the_ms5837_02ba() -> None:
    s = load_absolute_sensor()
    assert s.counts_per_pa == 1.0  # 0.01 mbar units
    assert 2**s.adc_bits - 1 >= 120000  # the 1200 mbar top of the compensated range
    assert 0.05 * (2**s.adc_bits - 1) < 9e4 and 0.95 * (2**s.adc_bits - 1) > 1.2e5
    assert 1.0 < s.rms_pa < 12.0  # between OSR 8192 and OSR 256
    assert max(abs(h) for h in s.hold_heights_m) < 0.6  # the holds stay under water


def test_electronics_offsets_absorb_the_reference_pressure() -> None:
    s = load_absolute_sensor()
    el = absolute_electronics(np.random.default_rng(0), 500, s, 998.0, 9.81)
    slope, off = np.array(el.slope_counts_per_pa), np.array(el.offset_counts)
    assert abs(slope.mean() - 1.0) < 4 * s.gain_sd / np.sqrt(500)
    err = off / slope - s.reference_pa(998.0, 9.81)
    assert abs(err.std() - s.offset_sd_pa) < 0.15 * s.offset_sd_pa
    assert el.noise_counts == pytest.approx(s.rms_pa)


def test_absolute_campaign_is_realistic_by_default_and_needs_a_known_kind() -> None:
    spec = default_campaign(0.1, sensors="absolute")  # the tank imperfections, no --clean
    assert spec.imperfections is not None and spec.sensor is not None
    assert all(r.absolute for r in spec.vehicle.rings)
    with pytest.raises(SynthError, match="--sensors must be one of"):
        default_campaign(0.1, clean=True, sensors="optical")


def test_absolute_manifest_loads_with_the_ring_keys(tmp_path: Path) -> None:
    spec = default_campaign(0.1, clean=True, sensors="absolute")
    for log in [c.log for c in spec.calibrations] + [t.log for t in spec.trials]:
        (tmp_path / log).write_bytes(b"")
    (tmp_path / "campaign.toml").write_text(manifest_text(spec))
    c = load_campaign(tmp_path / "campaign.toml")
    v = c.vehicle
    assert c.processing.lowpass_hz == ABSOLUTE_LOWPASS_HZ  # docs/synth.md
    assert all(r.absolute for r in v.rings)
    assert tuple(r.x_m for r in v.rings) == RING_X_M
    assert all(r.adc_bits == load_absolute_sensor().adc_bits for r in v.rings)
    # the differential campaign writes none of the new keys
    text = manifest_text(default_campaign(0.1, clean=True))
    assert "ports" not in text and "x_m =" not in text and "lowpass_hz" not in text


def test_calibration_holds_at_several_depths() -> None:
    spec = default_campaign(0.1, clean=True, sensors="absolute")
    heights = load_absolute_sensor().hold_heights_m
    motion, _ = calibration_motion(
        spec.calibrations[0], np.random.default_rng(1), 2, hold_heights_m=heights
    )
    assert motion.dz_m is not None
    for i, h in enumerate(motion.holds):
        inside = (motion.t_s >= h["t_start_s"]) & (motion.t_s <= h["t_end_s"])
        np.testing.assert_allclose(motion.dz_m[inside], heights[i % len(heights)])
    plain, _ = calibration_motion(spec.calibrations[0], np.random.default_rng(1), 2)
    assert plain.dz_m is None


def test_mean_cp_is_the_mean_of_the_measured_polyline() -> None:
    """c_0 of (A2) against brute force: the mean of the Cp polyline on a fine grid."""
    from pipeline.physics.hydro import load_tables, mean_cp

    t = load_tables()
    fine = np.linspace(0.0, 180.0, 200_001)
    brute = float(np.trapezoid(np.interp(fine, t.theta_deg, t.cp), fine) / 180.0)
    assert mean_cp() == pytest.approx(brute, abs=1e-9)
    assert -1.0 < mean_cp() < 0.0  # between potential flow's -1 and the base pressure's rise


def test_wave_pressure_follows_the_momentum_equation() -> None:
    """p_w of (A2) against an independent construction: the linearised momentum equation
    dp/ds = -rho du/dt integrated along the propagation over one wavelength of the wave the
    ring's flow model describes (u(s, t) = u(0, t - s / c), zero mean over a wavelength)."""
    from pipeline.sim.absolute import ring_mean_pressure_pa
    from pipeline.sim.wavegen import PlateRun, TankGeometry, plate_flow, wave_speeds

    rho = 998.0
    tank = TankGeometry()
    plate = PlateRun(0.3, 0.05, 1.0, 500.0)
    x = 0.28
    c, _ = wave_speeds(plate.frequency_hz, tank.depth_m)
    wave = plate_flow(plate, tank, x, np.random.default_rng(0), n_turbulence=0)
    t0 = np.array([80.0, 81.3, 95.7])  # inside the envelope's plateau
    lam = c / plate.frequency_hz
    s = np.linspace(0.0, lam, 4001)
    dt = 1e-4

    def u_h(tt: np.ndarray) -> np.ndarray:  # velocity along the propagation at s = 0
        return wave.velocity(tt)[..., 0] / np.cos(tank.incidence_rad)

    got = ring_mean_pressure_pa(plate, tank, x, t0, np.zeros((3, 2)), rho)
    for i, ti in enumerate(t0):
        tt = ti - s / c  # u(s, t) = u(0, t - s / c)
        dudt = (u_h(tt + dt) - u_h(tt - dt)) / (2 * dt)
        # p(s) = p(0) - rho int_0^s du/dt ds'; p's mean over a wavelength is 0
        integral = np.concatenate([[0.0], np.cumsum(0.5 * (dudt[1:] + dudt[:-1]) * np.diff(s))])
        shape = -rho * integral
        p0 = -float(np.trapezoid(shape, s) / lam)
        assert got[i] == pytest.approx(p0, rel=2e-3, abs=0.05)
    assert 150.0 < np.abs(got).max() < 400.0  # the 230-290 Pa rms, order of magnitude


def test_mean_pressure_has_the_dynamic_head_without_a_plate() -> None:
    from pipeline.physics.hydro import mean_cp
    from pipeline.sim.absolute import ring_mean_pressure_pa
    from pipeline.sim.wavegen import TankGeometry

    w = np.array([[0.1, 0.0], [0.0, -0.2], [0.3, 0.4]])
    got = ring_mean_pressure_pa(None, TankGeometry(), 0.0, np.zeros(3), w, 1000.0)
    np.testing.assert_allclose(got, 500.0 * np.array([0.01, 0.04, 0.25]) * mean_cp())


def test_realistic_absolute_draws_follow_the_data_file() -> None:
    from pipeline.sim.absolute import absolute_module_draws, atmospheric_tendency_pa_s

    s = load_absolute_sensor()
    assert s.zero_tc_pa_per_k > 0 and s.tendency_sd_pa_s > 0 and s.loop_width_pa == 0.0
    width, noise, tc = absolute_module_draws(s, np.random.default_rng(2), 4000)
    assert (width == s.loop_width_pa).all()
    np.testing.assert_allclose(noise, s.rms_pa * s.counts_per_pa)  # no spread in the file
    assert tc.std() == pytest.approx(s.zero_tc_pa_per_k, rel=0.05)
    rates = [atmospheric_tendency_pa_s(s, np.random.default_rng(k)) for k in range(2000)]
    assert np.std(rates) == pytest.approx(s.tendency_sd_pa_s, rel=0.06)
