"""``[topics.fields]`` in the manifest: the mapping, its defaults and each mistake's own message
(docs/manifest.md "Message layout and units")."""

from pathlib import Path

import pytest
from test_config import GOOD, write

from pipeline.config import PoseFields, RingFields, load_campaign
from pipeline.errors import ConfigError

FIELDS = """
[topics.fields.rings.ring1]
values = "readings[].value"
valid = "readings[].ok"
stamp = "header"
unit = "mbar"

[topics.fields.rings.ring2]
module_topics = ["/m/1", "/m/2", "/m/3", "/m/4", "/m/5"]
values = "fluid_pressure"
stamp = "t"
unit = "Pa"

[topics.fields.pose]
position = "pose.pose.position"
orientation = "pose.pose.orientation"
frame_id = "header.frame_id"
stamp = "log"
"""

#: GOOD without its ring2 topic (a ring with module_topics has none)
BASE = GOOD.replace('rings = { ring2 = "/ll/aft" }\n', "")


def test_without_fields_every_ring_has_the_default_layout(tmp_path: Path) -> None:
    c = load_campaign(write(tmp_path, GOOD))
    assert all(r.fields == RingFields() and r.in_counts for r in c.vehicle.rings)
    assert c.topics.pose_fields == PoseFields() and c.topics.pose_fields.is_default
    assert RingFields().is_default and RingFields().pa_per_unit is None


def test_fields_are_attached_to_their_rings(tmp_path: Path) -> None:
    c = load_campaign(write(tmp_path, BASE + FIELDS))
    r1, r2 = c.vehicle.rings
    assert r1.fields.values == "readings[].value" and r1.fields.valid == "readings[].ok"
    assert r1.fields.stamp == "header" and r1.unit == "mbar" and not r1.in_counts
    assert r1.fields.pa_per_unit == 100.0 and not r1.fields.is_default
    assert r2.fields.module_topics == ("/m/1", "/m/2", "/m/3", "/m/4", "/m/5")
    assert r2.fields.stamp == "t" and r2.fields.pa_per_unit == 1.0
    assert c.topics.pose_fields.position == "pose.pose.position"
    assert c.topics.pose_fields.stamp == "log" and not c.topics.pose_fields.is_default


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        (
            "[topics.fields.rings.ring1]",
            "[topics.fields.rings.rign1]",
            "topics.fields.rings.rign1: no ring of that name; did you mean 'ring1'?",
        ),
        (
            'unit = "mbar"',
            'unit = "psi"',
            "topics.fields.rings.ring1.unit: must be one of counts, Pa, hPa, mbar, kPa, got 'psi'",
        ),
        (
            'unit = "mbar"',
            'unit = "pa"',
            "topics.fields.rings.ring1.unit: must be one of counts, Pa, hPa, mbar, kPa, got 'pa'; "
            "did you mean 'Pa'?",
        ),
        (
            'values = "readings[].value"',
            'value = "readings[].value"',
            "topics.fields.rings.ring1.value: unknown key; did you mean 'values'?",
        ),
        (
            'values = "readings[].value"',
            'values = "readings[0].value"',
            "topics.fields.rings.ring1.values: 'readings[0].value' is not a field path",
        ),
        ('values = "readings[].value"', "values = 3", "topics.fields.rings.ring1.values: expected"),
        (
            'valid = "readings[].ok"',
            'valid = "readings..ok"',
            "topics.fields.rings.ring1.valid: 'readings..ok' is not a field path",
        ),
        (
            'stamp = "header"',
            'stamp = "header stamp"',
            "topics.fields.rings.ring1.stamp: expected 'auto', 'header', 'log' or a field path, "
            "got 'header stamp'",
        ),
        (
            '"/m/4", "/m/5"]',
            '"/m/4"]',
            "topics.fields.rings.ring2.module_topics: 4 topics, the ring has 5 modules",
        ),
        (
            '"/m/4", "/m/5"]',
            '"/m/4", "/m/4"]',
            "topics.fields.rings.ring2.module_topics: topic '/m/4' is listed twice",
        ),
        (
            'module_topics = ["/m/1", "/m/2", "/m/3", "/m/4", "/m/5"]',
            'module_topics = "/m/1"',
            "topics.fields.rings.ring2.module_topics: expected a list of topic strings",
        ),
        (
            'values = "fluid_pressure"',
            'valid = "ok"',
            "topics.fields.rings.ring2.values: missing required key (module_topics needs",
        ),
        (
            'values = "fluid_pressure"',
            'values = "readings[].value"',
            "topics.fields.rings.ring2.values: with module_topics each message holds one value",
        ),
        (
            '"/m/4", "/m/5"]',
            '"/m/4", "/vicon/auv"]',
            "topics.fields.rings.ring2.module_topics: '/vicon/auv' is already the topic of "
            "topics.pose",
        ),
        (
            '"/m/4", "/m/5"]',
            '"/m/4", "/lateral_line/ring1"]',
            "module_topics: '/lateral_line/ring1' is already the topic of ring ring1",
        ),
        (
            "[topics.fields.pose]",
            "[topics.fields.poses]",
            "topics.fields.poses: unknown key; did you mean 'pose'?",
        ),
        (
            'position = "pose.pose.position"',
            'positions = "pose.pose.position"',
            "topics.fields.pose.positions: unknown key; did you mean 'position'?",
        ),
        (
            'stamp = "log"',
            'stamp = "time-of-day"',
            "topics.fields.pose.stamp: expected 'auto', 'header', 'log' or a field path",
        ),
    ],
)
def test_each_fields_mistake_has_its_own_message(
    tmp_path: Path, old: str, new: str, message: str
) -> None:
    text = BASE + FIELDS
    assert old in text
    path = write(tmp_path, text.replace(old, new, 1))
    with pytest.raises(ConfigError) as err:
        load_campaign(path)
    assert str(err.value).startswith("campaign.toml: ")
    assert message in str(err.value)


def test_module_topics_exclude_a_ring_topic(tmp_path: Path) -> None:
    text = GOOD.replace('rings = { ring2 = "/ll/aft" }', 'rings = { ring2 = "/ll/aft" }') + FIELDS
    with pytest.raises(ConfigError) as err:
        load_campaign(write(tmp_path, text))
    assert str(err.value) == (
        "campaign.toml: topics.fields.rings.ring2.module_topics: the ring also has a topic in "
        "topics.rings.ring2 (give one)"
    )


def test_fields_must_be_tables(tmp_path: Path) -> None:
    text = BASE.replace("[topics]\n", '[topics]\nfields = "data"\n')
    with pytest.raises(ConfigError, match=r"campaign.toml: topics.fields: expected a table"):
        load_campaign(write(tmp_path, text))
    text = BASE + '\n[topics.fields]\nrings = { ring1 = "data" }\n'
    with pytest.raises(ConfigError, match=r"topics.fields.rings.ring1: expected a table"):
        load_campaign(write(tmp_path, text))
