"""Campaign manifest loading: every class of mistake gives its own message (docs/manifest.md)."""

import math
from pathlib import Path

import pytest

from pipeline.config import load_campaign
from pipeline.errors import ConfigError

GOOD = """
name = "test-campaign"

[vehicle]
radius_m = 0.1
length_m = 1.12
adc_bits = 12

[[vehicle.rings]]
name = "ring1"
segment_length_m = 0.56
port_separation_rad = 1.0471975511965976
module_angles_rad = [0.5235987755982988, 1.5707963267948966, 2.6179938779914944,
                     3.6651914291880923, 4.71238898038469, 5.759586531581287]

[[vehicle.rings]]
name = "ring2"
segment_length_m = 0.56
port_separation_rad = 1.0
module_angles_rad = [0.1, 1.0, 2.5, 4.0, 5.0]

[topics]
pose = "/vicon/auv"
rings = { ring2 = "/ll/aft" }

[[calibration]]
name = "cal-1"
log = "cal.mcap"

[[trial]]
name = "pid-low-1"
log = "logs/t1.mcap"
calibration = "cal-1"
controller = "pid"
disturbance = "low"
quiet_window_s = [0.5, 6.0]
"""


def write(tmp_path: Path, text: str) -> Path:
    (tmp_path / "logs").mkdir(exist_ok=True)
    (tmp_path / "cal.mcap").write_bytes(b"")
    (tmp_path / "logs" / "t1.mcap").write_bytes(b"")
    path = tmp_path / "campaign.toml"
    path.write_text(text)
    return path


def test_good_manifest_loads_frozen_with_defaults(tmp_path: Path) -> None:
    c = load_campaign(write(tmp_path, GOOD))
    assert c.name == "test-campaign"
    assert c.vehicle.ring_names == ("ring1", "ring2")
    assert c.vehicle.rings[0].topic == "/lateral_line/ring1"
    assert c.vehicle.rings[1].topic == "/ll/aft"
    assert c.vehicle.rings[1].n_modules == 5
    assert c.topics.pose == "/vicon/auv" and c.topics.plate == "/wave_generator/plate"
    assert c.vehicle.world_up == (0.0, 0.0, 1.0)
    assert c.vehicle.fluid_density_kg_m3 == 998.0
    assert c.vehicle.volume_m3 * 998 * 9.81 == pytest.approx(345, abs=1)
    assert c.trials[0].quiet_window_s == (0.5, 6.0)
    assert c.trials[0].log == (tmp_path / "logs" / "t1.mcap").resolve()
    assert c.processing.fourier_modes == 3
    with pytest.raises(AttributeError):
        c.vehicle.radius_m = 2.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("radius_m = 0.1", "radius = 0.1", "vehicle.radius: unknown key; did you mean 'radius_m'?"),
        ("radius_m = 0.1", "", "vehicle.radius_m: missing required key"),
        ("radius_m = 0.1", 'radius_m = "big"', "vehicle.radius_m: expected a number"),
        ("radius_m = 0.1", "radius_m = -0.1", "vehicle.radius_m: must be positive"),
        ("length_m = 1.12", "length_m = nan", "vehicle.length_m: must be finite"),
        ("adc_bits = 12", "adc_bits = 12.5", "vehicle.adc_bits: expected an integer"),
        (
            "port_separation_rad = 1.0\n",
            "port_separation_rad = 3.5\n",
            "vehicle.rings[1].port_separation_rad: must lie in (0, pi)",
        ),
        (
            "[0.1, 1.0, 2.5, 4.0, 5.0]",
            "[0.1, 1.0, 2.5, 4.0, 6.383185307179586]",
            "vehicle.rings[1].module_angles_rad: module 5 repeats an earlier angle",
        ),
        (
            "[0.1, 1.0, 2.5, 4.0, 5.0]",
            "[0.1, 1.0, 2.5, 4.0, inf]",
            "vehicle.rings[1].module_angles_rad: every value must be finite",
        ),
        (
            "segment_length_m = 0.56\nport_separation_rad = 1.0\n",
            "segment_length_m = 0\nport_separation_rad = 1.0\n",
            "vehicle.rings[1].segment_length_m: must be positive",
        ),
        (
            'calibration = "cal-1"',
            'calibration = "cal-2"',
            "trial[0].calibration: no calibration named 'cal-2'; did you mean 'cal-1'?",
        ),
        (
            'log = "logs/t1.mcap"',
            'log = "logs/missing.mcap"',
            "trial[0].log: log file 'logs/missing.mcap' does not exist",
        ),
        (
            'log = "logs/t1.mcap"',
            'log = "../outside.mcap"',
            "trial[0].log: '../outside.mcap' leaves the raw folder",
        ),
        (
            'log = "logs/t1.mcap"',
            'log = "/etc/passwd"',
            "trial[0].log: must be a path relative to the raw folder",
        ),
        (
            "quiet_window_s = [0.5, 6.0]",
            "quiet_window_s = [6.0, 0.5]",
            "trial[0].quiet_window_s: needs 0 <= start < end",
        ),
        (
            "quiet_window_s = [0.5, 6.0]",
            "quiet_window_s = [0.5]",
            "trial[0].quiet_window_s: expected 2 values",
        ),
        (
            'rings = { ring2 = "/ll/aft" }',
            'rings = { ring3 = "/ll/aft" }',
            "topics.rings.ring3: no ring of that name; did you mean",
        ),
        ('name = "ring2"', 'name = "ring1"', "vehicle.rings[1].name: duplicate ring name 'ring1'"),
        (
            'controller = "pid"',
            'controler = "pid"',
            "trial[0].controler: unknown key; did you mean 'controller'?",
        ),
        (
            'name = "test-campaign"',
            'name = "test-campaign"\n[processing]\nfourier_mode = 2',
            "processing.fourier_mode: unknown key; did you mean 'fourier_modes'?",
        ),
        (
            'name = "test-campaign"',
            'name = "test-campaign"\n[processing]\nr2_threshold = 1.5',
            "processing.r2_threshold: must lie in [0, 1]",
        ),
        (
            'name = "test-campaign"',
            'name = "test-campaign"\n[processing]\ndrift_correction = "quadratic"',
            "processing.drift_correction: must be 'linear' or 'none'",
        ),
        (
            'name = "test-campaign"',
            'name = "test-campaign"\n[processing]\nwidth_source = "trial"',
            "processing.width_source: must be one of calibration, calibration+trial",
        ),
        (
            'name = "test-campaign"',
            'name = "test-campaign"\n[processing]\nclock_offset_s = "37 ms"',
            "processing.clock_offset_s: expected a number",
        ),
        (
            'name = "test-campaign"',
            'name = "test-campaign"\n[processing]\nlowpass_hz = 0',
            "processing.lowpass_hz: must be positive, got 0",
        ),
        (
            'name = "test-campaign"',
            'name = "test-campaign"\n[processing]\nlowpass_hz = -10.0',
            "processing.lowpass_hz: must be positive, got -10.0",
        ),
        (
            'name = "test-campaign"',
            'name = "test-campaign"\n[processing]\nlowpass_hz = "10 Hz"',
            "processing.lowpass_hz: expected a number",
        ),
        (
            'name = "test-campaign"',
            'name = "test-campaign"\n[processing]\nflow_axial_ratio = "35 deg"',
            "processing.flow_axial_ratio: expected a number",
        ),
        (
            "adc_bits = 12",
            "adc_bits = 12\nworld_up = [0, 0]",
            "vehicle.world_up: expected 3 values",
        ),
        (
            "adc_bits = 12",
            "adc_bits = 12\nworld_up = [0, 0, 0]",
            "vehicle.world_up: must not be the zero vector",
        ),
    ],
)
def test_each_mistake_has_its_own_message(tmp_path: Path, old: str, new: str, message: str) -> None:
    assert old in GOOD
    path = write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(ConfigError) as err:
        load_campaign(path)
    assert str(err.value).startswith("campaign.toml: ")
    assert message in str(err.value)


def test_clock_offset_and_drift_keys(tmp_path: Path) -> None:
    c = load_campaign(write(tmp_path, GOOD))
    assert c.processing.clock_offset_s is None and c.processing.drift_correction == "linear"
    text = GOOD.replace(
        'name = "test-campaign"',
        'name = "test-campaign"\n[processing]\nclock_offset_s = 0.037\ndrift_correction = "none"',
        1,
    )
    c = load_campaign(write(tmp_path, text))
    assert c.processing.clock_offset_s == 0.037 and c.processing.drift_correction == "none"


def test_width_source_key(tmp_path: Path) -> None:
    assert load_campaign(write(tmp_path, GOOD)).processing.width_source == "calibration"
    text = GOOD.replace(
        'name = "test-campaign"',
        'name = "test-campaign"\n[processing]\nwidth_source = "calibration+trial"',
        1,
    )
    assert load_campaign(write(tmp_path, text)).processing.width_source == "calibration+trial"


def test_lowpass_key(tmp_path: Path) -> None:
    assert load_campaign(write(tmp_path, GOOD)).processing.lowpass_hz is None
    text = GOOD.replace(
        'name = "test-campaign"', 'name = "test-campaign"\n[processing]\nlowpass_hz = 12', 1
    )
    assert load_campaign(write(tmp_path, text)).processing.lowpass_hz == 12.0


def test_flow_axial_ratio_key(tmp_path: Path) -> None:
    assert load_campaign(write(tmp_path, GOOD)).processing.flow_axial_ratio == 0.0
    text = GOOD.replace(
        'name = "test-campaign"', 'name = "test-campaign"\n[processing]\nflow_axial_ratio = -0.7', 1
    )
    assert load_campaign(write(tmp_path, text)).processing.flow_axial_ratio == -0.7


def test_not_toml_and_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="campaign manifest not found"):
        load_campaign(tmp_path / "campaign.toml")
    path = write(tmp_path, "name = [")
    with pytest.raises(ConfigError, match="campaign.toml: not valid TOML"):
        load_campaign(path)


def test_uneven_angles_and_any_ring_count(tmp_path: Path) -> None:
    text = GOOD.replace("[0.1, 1.0, 2.5, 4.0, 5.0]", "[0.0, 0.3, 2.0, 3.0, 3.1, 4.4, 5.9, 6.1]")
    c = load_campaign(write(tmp_path, text))
    assert c.vehicle.rings[1].n_modules == 8
    assert all(math.isfinite(a) for a in c.vehicle.rings[1].module_angles_rad)


def test_raw_folder_stands_for_its_manifest(tmp_path: Path) -> None:
    write(tmp_path, GOOD)
    assert load_campaign(tmp_path).manifest_path == tmp_path / "campaign.toml"
