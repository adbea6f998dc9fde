"""Per-ring keys of ``[[vehicle.rings]]``: radius, ports, axial position, ADC resolution.

Each mistake gives its own one-line message naming the file and the key (docs/manifest.md).
"""

import math
from pathlib import Path

import pytest
from test_config import GOOD, write

from pipeline.config import load_campaign
from pipeline.errors import ConfigError

RING2 = 'name = "ring2"\n'


def test_defaults_keep_existing_manifests_unchanged(tmp_path: Path) -> None:
    v = load_campaign(write(tmp_path, GOOD)).vehicle
    for r in v.rings:
        assert r.radius_m == v.radius_m and r.ports == 2 and r.x_m == 0.0
        assert r.adc_bits == v.adc_bits and not r.absolute
    assert not v.tapered
    assert v.volume_m3 == pytest.approx(math.pi * 0.1**2 * 1.12)


def test_absolute_tapered_ring(tmp_path: Path) -> None:
    text = GOOD.replace(RING2, RING2 + "ports = 1\nradius_m = 0.06\nx_m = -0.3\nadc_bits = 20\n", 1)
    v = load_campaign(write(tmp_path, text)).vehicle
    r1, r2 = v.rings
    assert r2.absolute and r2.radius_m == 0.06 and r2.x_m == -0.3 and r2.adc_bits == 20
    assert r1.radius_m == 0.1 and r1.adc_bits == 12 and not r1.absolute
    # the two segments (0.56 m each) cover the 1.12 m hull: V = sum pi R_i^2 l_i
    assert v.tapered
    assert v.volume_m3 == pytest.approx(math.pi * (0.1**2 + 0.06**2) * 0.56)


def test_tapered_segments_not_covering_the_hull_keep_the_cylinder_volume(tmp_path: Path) -> None:
    text = GOOD.replace(RING2, RING2 + "radius_m = 0.06\n", 1).replace(
        "length_m = 1.12", "length_m = 2.0", 1
    )
    v = load_campaign(write(tmp_path, text)).vehicle
    assert v.volume_m3 == pytest.approx(math.pi * 0.1**2 * 2.0)


def test_absolute_ring_needs_no_port_separation(tmp_path: Path) -> None:
    text = GOOD.replace("port_separation_rad = 1.0\n", "ports = 1\n", 1)
    ring = load_campaign(write(tmp_path, text)).vehicle.rings[1]
    assert ring.absolute and 0 < ring.port_separation_rad < math.pi


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ("ports = 3", "vehicle.rings[1].ports: must be 1 (absolute) or 2 (differential), got 3"),
        ("ports = 0", "vehicle.rings[1].ports: must be 1 (absolute) or 2 (differential), got 0"),
        ('ports = "one"', "vehicle.rings[1].ports: expected an integer"),
        ("radius_m = 0", "vehicle.rings[1].radius_m: must be positive"),
        ("radius_m = -0.1", "vehicle.rings[1].radius_m: must be positive"),
        ('radius_m = "wide"', "vehicle.rings[1].radius_m: expected a number"),
        ('x_m = "aft"', "vehicle.rings[1].x_m: expected a number"),
        ("x_m = nan", "vehicle.rings[1].x_m: must be finite"),
        ("adc_bits = 40", "vehicle.rings[1].adc_bits: must be at most 32"),
        ("adc_bits = 1", "vehicle.rings[1].adc_bits: must be at least 2"),
        ("port = 1", "vehicle.rings[1].port: unknown key; did you mean 'ports'?"),
        ("radius = 0.1", "vehicle.rings[1].radius: unknown key; did you mean 'radius_m'?"),
        ("clock_offset_s = 11", "vehicle.rings[1].clock_offset_s: must lie in [-10, 10] s"),
        ('clock_offset_s = "37 ms"', "vehicle.rings[1].clock_offset_s: expected a number"),
        ("clock_offset_s = nan", "vehicle.rings[1].clock_offset_s: must be finite"),
        ("clock_offset = 0.03", "unknown key; did you mean 'clock_offset_s'?"),
        (
            "read_stagger_s = [0.0, 0.001]",
            "read_stagger_s: expected 5 values (one per module), got 2",
        ),
        ("read_stagger_s = [0, 0, 0, 0, -0.001]", "read_stagger_s: each delay must lie in"),
        ("read_stagger_s = [0, 0, 0, 0, 1.0]", "read_stagger_s: each delay must lie in [0, 1)"),
        (
            'read_stagger_s = "0.2 ms"',
            "vehicle.rings[1].read_stagger_s: expected a list of numbers",
        ),
    ],
)
def test_each_ring_key_mistake_has_its_own_message(
    tmp_path: Path, extra: str, message: str
) -> None:
    path = write(tmp_path, GOOD.replace(RING2, RING2 + extra + "\n", 1))
    with pytest.raises(ConfigError) as err:
        load_campaign(path)
    text = str(err.value)
    assert text.startswith("campaign.toml: ") and "\n" not in text
    assert message in text


def test_differential_ring_still_needs_port_separation(tmp_path: Path) -> None:
    path = write(tmp_path, GOOD.replace("port_separation_rad = 1.0\n", "", 1))
    with pytest.raises(ConfigError, match=r"vehicle.rings\[1\].port_separation_rad: missing"):
        load_campaign(path)


def test_a_clock_per_ring_and_the_mocap_offset(tmp_path: Path) -> None:
    """Issue 29: rings on their own electronics state their own clock offset; the mocap
    reference point may lie off the hull axis."""
    text = GOOD.replace(RING2, RING2 + "clock_offset_s = 0.0286\n", 1).replace(
        "length_m = 1.12", "length_m = 1.12\nmocap_offset_m = [0.05, 0.0, -0.12]", 1
    )
    text = text.replace(RING2, RING2 + "read_stagger_s = [0, 2.3e-4, 4.6e-4, 0, 2.3e-4]\n")
    v = load_campaign(write(tmp_path, text)).vehicle
    assert v.rings[0].clock_offset_s is None and v.rings[1].clock_offset_s == 0.0286
    assert v.rings[1].read_stagger_s == (0, 2.3e-4, 4.6e-4, 0, 2.3e-4)
    assert v.rings[0].read_stagger_s == ()
    assert v.mocap_offset_m == (0.05, 0.0, -0.12)
    assert load_campaign(write(tmp_path, GOOD)).vehicle.mocap_offset_m == (0.0, 0.0, 0.0)


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("[0.1, 0.2]", "vehicle.mocap_offset_m: expected 3 values, got 2"),
        ('"bow"', "vehicle.mocap_offset_m: expected a list of numbers"),
        ("[0.0, 0.0, 11.0]", "mocap_offset_m: each component must be finite and within 10 m"),
        ("[0.0, nan, 0.0]", "vehicle.mocap_offset_m: every value must be finite"),
    ],
)
def test_each_mocap_offset_mistake_has_its_own_message(
    tmp_path: Path, value: str, message: str
) -> None:
    text = GOOD.replace("length_m = 1.12", f"length_m = 1.12\nmocap_offset_m = {value}", 1)
    with pytest.raises(ConfigError) as err:
        load_campaign(write(tmp_path, text))
    assert message in str(err.value) and "\n" not in str(err.value)
