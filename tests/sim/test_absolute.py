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


def test_absolute_campaign_needs_clean_and_a_known_kind() -> None:
    with pytest.raises(SynthError, match="--sensors absolute needs --clean"):
        default_campaign(0.1, sensors="absolute")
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
