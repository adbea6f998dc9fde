"""The pressure-driver ring format of ``llpipe synth`` (pipeline/sim/pressure_driver.py)."""

import json
from pathlib import Path

import numpy as np
import pytest

from pipeline.config import load_campaign
from pipeline.sim.campaign import default_campaign, manifest_text, write_campaign
from pipeline.sim.pressure_driver import (
    NOMINAL_COUNTS_PER_PA,
    reported_pa,
    sensor_truth_pa,
)
from pipeline.sim.sensors import TABLE2_SLOPES
from pipeline.sim.spec import SynthError


def test_counts_become_pascals_about_mid_scale() -> None:
    assert pytest.approx(np.mean(TABLE2_SLOPES)) == NOMINAL_COUNTS_PER_PA
    pa = reported_pa(np.array([[2048.0, 2048.0 + NOMINAL_COUNTS_PER_PA * 100, np.nan]]), 12)
    assert pa[0, 0] == 0.0 and pa[0, 1] == pytest.approx(100.0, rel=1e-6) and np.isnan(pa[0, 2])
    assert pa.dtype == np.float64 and np.float32(pa[0, 1]) == pa[0, 1]  # float32 values


def test_truth_gains_the_driver_gain_and_offset() -> None:
    s = {"slope_counts_per_pa": 0.7, "calibration_offset_counts": 2100.0, "ring": "r"}
    t = sensor_truth_pa(s, 12)
    assert t["unit"] == "Pa" and t["ring"] == "r"
    assert t["slope_pa_per_pa"] == pytest.approx(0.7 / NOMINAL_COUNTS_PER_PA)
    assert t["calibration_offset_pa"] == pytest.approx(52.0 / NOMINAL_COUNTS_PER_PA)
    # the driver's line: counts = o + s dP  ->  P = offset_pa + gain dP
    dp = 37.0
    assert reported_pa(np.array([2100.0 + 0.7 * dp]), 12)[0] == pytest.approx(
        t["calibration_offset_pa"] + t["slope_pa_per_pa"] * dp, abs=1e-3
    )


def test_manifest_maps_every_ring_to_data_in_pascals(tmp_path: Path) -> None:
    spec = default_campaign(duration_scale=0.1, repeats=1, clean=True)
    (tmp_path / "campaign.toml").write_text(manifest_text(spec, "float32-pa"))
    c = load_campaign(tmp_path / "campaign.toml", check_logs=False)
    for r in c.vehicle.rings:
        assert (r.fields.values, r.fields.stamp, r.unit) == ("data", "log", "Pa")
    (tmp_path / "campaign.toml").write_text(manifest_text(spec))
    c = load_campaign(tmp_path / "campaign.toml", check_logs=False)
    assert all(r.fields.is_default and r.in_counts for r in c.vehicle.rings)


def test_the_format_needs_ros2_and_a_known_name(tmp_path: Path) -> None:
    spec = default_campaign(duration_scale=0.1, repeats=1, clean=True)
    with pytest.raises(SynthError, match="float32-pa writes ROS 2 messages: add --encoding ros2"):
        write_campaign(spec, tmp_path / "a", ring_format="float32-pa")
    with pytest.raises(SynthError, match="--ring-format must be one of counts, float32-pa"):
        write_campaign(spec, tmp_path / "a", encoding="ros2", ring_format="pa")
    assert not (tmp_path / "a").exists()


def test_absolute_rings_truth_uses_their_own_adc(tmp_path: Path) -> None:
    """An absolute ring's driver has its own ADC (pipeline/data/absolute_sensor.toml), not the
    vehicle's: the truth's Pa zero must be the one its readings carry, ``reported_pa`` of the
    counts' zero at the ring's bits (a truth taken at the vehicle's bits missed by 104 kPa,
    ensemble member 21)."""
    spec = default_campaign(duration_scale=0.05, repeats=1, clean=True, sensors="absolute")
    raw = tmp_path / "raw"
    write_campaign(spec, raw, encoding="ros2", ring_format="float32-pa")
    bits = {r.name: r.adc_bits for r in load_campaign(raw / "campaign.toml").vehicle.rings}
    assert len(set(bits.values())) == 1 and spec.vehicle.adc_bits not in bits.values()
    summary = json.loads((raw / "truth" / "calibration_1" / "summary.json").read_text())
    for s in summary["sensors"]:
        want = reported_pa(np.array([s["calibration_offset_counts"]]), bits[s["ring"]])[0]
        assert s["calibration_offset_pa"] == pytest.approx(want, abs=0.05), s
